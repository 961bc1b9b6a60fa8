"""The progress bar: redrawn in place on a terminal, a few plain lines into a redirected log."""

import io

import pytest

import smarobot.common.progress as master


class Terminal(io.StringIO):
    def isatty(self):
        return True


@pytest.fixture
def slow_clock(monkeypatch):
    """Each reading of the clock half a second after the last: every update comes after the first second."""
    ticks = iter(range(10**6))
    monkeypatch.setattr(master.time, "perf_counter", lambda: 0.5 * next(ticks))


def _run(stream, n=1000):
    bar = master.Progress(n, stream=stream)
    for k in range(n):
        bar.update(k, "fig09")
    bar.close()
    return stream.getvalue() if isinstance(stream, io.StringIO) else None


def test_into_a_file_the_progress_is_a_few_plain_lines(slow_clock, tmp_path):
    with open(tmp_path / "log", "w") as log:          # a redirected stderr: not a terminal
        _run(log)
    text = (tmp_path / "log").read_text()
    assert "\r" not in text
    lines = text.splitlines()
    shown = [float(line.split("%")[0]) for line in lines]
    assert len(shown) == 3 and all(q <= p < q + 1 for p, q in zip(shown, (25, 50, 75))), lines   # one per quarter
    assert all(line.endswith("fig09") for line in lines)


def test_on_a_terminal_the_bar_is_redrawn_in_place(slow_clock):
    text = _run(Terminal())
    assert text.count("\r") > 100 and "\n" not in text
    assert text.endswith("\r" + " " * 100 + "\r")     # and wiped at the end


def test_a_short_job_shows_nothing(tmp_path):
    assert _run(io.StringIO(), n=50) == ""             # well under a second
