"""FMU and formula errors inside a run: one line naming the instance, the FMU, the time, the
FMI call and the FMU's own log message, on every call path (the fast ones included)."""

import os
import shutil
import zipfile
from pathlib import Path

import pytest

from smarobot.cosim.plant import FmuError, FmuPlant
from smarobot.cosim.runner import run_scenario
from smarobot.cosim.scenario import ScenarioError, load
from smarobot.tools.cli import main


@pytest.fixture
def thermostat(fmu_path):
    with FmuPlant(fmu_path("Thermostat"), instance_name="room") as p:
        yield p


PREFIX = "room (Thermostat.fmu) at t=0 s: "


def test_fast_setter(thermostat):
    thermostat.reset()
    put = thermostat.setter(["T_amb"])
    put([20.0])
    with pytest.raises(FmuError) as e:
        put([1e308])
    assert str(e.value) == PREFIX + "fmi2SetReal: value 1e+308 for T_amb is outside its range [-50, 60]"
    with pytest.raises(FmuError) as e:
        put([float("nan")])
    assert str(e.value) == PREFIX + "fmi2SetReal: value nan for T_amb is not finite"


def test_fast_getter(thermostat):
    get = thermostat.getter(["T"])
    with pytest.raises(FmuError) as e:          # before initialisation
        get()
    assert str(e.value) == PREFIX + "fmi2GetReal: illegal call sequence: not allowed in state Instantiated"


def test_fast_stepper_names_the_time(thermostat):
    thermostat.reset()
    step = thermostat.stepper()
    step(0.5)
    step(0.5)
    with pytest.raises(FmuError) as e:
        step(-1.0)
    assert str(e.value) == "room (Thermostat.fmu) at t=1 s: fmi2DoStep: communicationStepSize -1 must be positive " \
                           "and finite"
    assert thermostat.time == 1.0


def test_reset_set_get_step(thermostat):
    with pytest.raises(FmuError) as e:
        thermostat.reset({"room.C": -1.0})
    assert str(e.value).startswith(PREFIX + "fmi2SetReal: value -1 for room.C is outside its range")
    thermostat.reset()
    with pytest.raises(FmuError) as e:
        thermostat.set({"room.C": 5.0})
    assert str(e.value) == PREFIX + "fmi2SetReal: room.C is a parameter; it can only be set before " \
                                    "fmi2ExitInitializationMode (state is StepComplete)"
    with pytest.raises(FmuError, match="fmi2DoStep: "):
        thermostat.step(0.0)
    with pytest.raises(FmuError, match="has no variable 'nope'"):
        thermostat.get(["nope"])


def _rewrite(src, dst, edit):
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dst, "w") as zout:
        for item in zin.infolist():
            data = edit(item.filename, zin.read(item.filename))
            if data is not None:
                zout.writestr(item, data)
    return dst


def test_instantiate_with_a_wrong_guid(fmu_path, tmp_path):
    def guid(name, data):
        if name == "modelDescription.xml":
            text = data.decode()
            start = text.index('guid="') + 6
            return (text[:start] + "{00000000-0000-0000-0000-000000000000}" + text[text.index('"', start):]).encode()
        return data
    fmu = _rewrite(fmu_path("Thermostat"), tmp_path / "Thermostat.fmu", guid)
    with pytest.raises(FmuError) as e:
        FmuPlant(fmu, "room")
    assert str(e.value).startswith(PREFIX + "fmi2Instantiate: GUID '{00000000-0000-0000-0000-000000000000}' "
                                            "does not match")
    assert not list(tmp_path.glob("smarobot-fmu-*"))


def test_archives_that_are_not_fmus(fmu_path, tmp_path):
    no_binary = _rewrite(fmu_path("Thermostat"), tmp_path / "nobin.fmu",
                         lambda name, data: None if name.startswith("binaries/") else data)
    with pytest.raises(FmuError, match=r"^nobin.fmu: cannot load its binary \("):
        FmuPlant(no_binary)
    (tmp_path / "text.fmu").write_text("hello")
    with pytest.raises(FmuError, match=r"text.fmu: not an FMU \(not a zip archive\)$"):
        FmuPlant(tmp_path / "text.fmu")
    with pytest.raises(FmuError, match="is not a file"):
        FmuPlant(tmp_path)
    with pytest.raises(FmuError, match="does not exist"):
        FmuPlant(tmp_path / "missing.fmu")


SCENARIO = """title = "t"
duration = 2.0
dt = 0.05
controllers = ["tde"]
[reference]
kind = "expr"
expr = "{expr}"
[[metrics]]
kind = "rms_error"
window = [0, 2]
"""


def test_an_fmu_error_in_a_run_is_one_line_through_the_cli(fmu_path, tmp_path, capsys):
    """A further FMU whose input range the loop's signal leaves at run time: the fast setter's error."""
    path = tmp_path / "s.toml"
    path.write_text(SCENARIO.format(expr="30 + 20*sin(3*t)") +
                    f'[[fmus]]\nname = "room"\nfmu = "{fmu_path("Thermostat")}"\ninputs = {{ T_amb = "x_ref_ddot" }}\n')
    out = tmp_path / "out"
    assert main(["run", str(path), "-o", str(out), "--quiet"]) == 1
    err = capsys.readouterr().err
    assert len(err.splitlines()) == 1, err
    # x_ref_ddot = -180 sin(3 t) first leaves [-50, 60] at t = 0.1 s (-180 sin 0.3), set before the step from 0.1 s
    assert err == f"smarobot: error: {path}: the run with tde: room (Thermostat.fmu) at t=0.1 s: " \
                  "fmi2SetReal: value -53.1936 for T_amb is outside its range [-50, 60]\n"
    assert list(out.iterdir()) == []            # the folder was prepared, nothing was written


def test_a_formula_error_at_run_time_names_the_key_and_time(tmp_path):
    """check() finds it on the time grid first; run_scenario alone still reports it in one line."""
    path = tmp_path / "s.toml"
    path.write_text(SCENARIO.format(expr="20 + 1/(t - 0.5)"))
    with pytest.raises(ScenarioError) as e:
        run_scenario(load(path), progress=False)
    # the native reference block divides by zero; the formula is evaluated again there for its message
    assert str(e.value) == f"{path}: reference.expr: '20 + 1/(t - 0.5)' is not a finite number at t = 0.5 s (inf)"


def test_no_unzipped_copy_is_left_behind(fmu_path, tmp_path):
    copy = shutil.copy(fmu_path("Thermostat"), tmp_path / "T.fmu")
    p = FmuPlant(copy)
    unzipped = p.unzipped
    p.close()
    p.close()                                   # closing twice is harmless
    assert not (tmp_path / unzipped).exists()


# --- an FMU archive's budget, read from its directory before anything is inflated -----------------------------------
def _archive(path, entries=(), big=0, description="<fmiModelDescription/>"):
    with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as z:
        z.writestr("modelDescription.xml", description)
        for name in entries:
            z.writestr(name, b"")
        if big:
            with z.open("resources/zeros.bin", "w", force_zip64=True) as f:
                chunk = b"\0" * (1 << 20)
                for _ in range(big):
                    f.write(chunk)
    return path


@pytest.mark.parametrize("case, make, env, fragment", [
    ("10001-entries", lambda d: _archive(d / "many.fmu", [f"resources/{k}" for k in range(10001)]), {},
     "the archive has 10002 entries, above the limit of 10000 for an FMU (SMAROBOT_FMU_MAX_ENTRIES raises it)"),
    ("entries-lowered", lambda d: _archive(d / "few.fmu", ["a", "b", "c"]), {"SMAROBOT_FMU_MAX_ENTRIES": "3"},
     "4 entries, above the limit of 3"),
    ("inflates-to-1100-MiB", lambda d: _archive(d / "bomb.fmu", big=1100), {},
     "the archive inflates to 1100 MiB, above the limit of 1024 MiB for an FMU (SMAROBOT_FMU_MAX_MB raises it)"),
    ("inflates-lowered", lambda d: _archive(d / "bomb.fmu", big=3), {"SMAROBOT_FMU_MAX_MB": "2"},
     "inflates to 3 MiB, above the limit of 2 MiB"),
    ("huge-description", lambda d: _archive(d / "xml.fmu", description="<a>" + " " * (65 << 20) + "</a>"), {},
     "modelDescription.xml inflates to 65 MiB, above the limit of 64 MiB"),
    ("bad-limit", lambda d: _archive(d / "x.fmu"), {"SMAROBOT_FMU_MAX_MB": "lots"},
     "SMAROBOT_FMU_MAX_MB='lots': expected a positive integer"),
])
def test_an_fmu_archive_beyond_its_budget_is_one_line(case, make, env, fragment, tmp_path, monkeypatch):
    for k, v in env.items():
        monkeypatch.setenv(k, v)
    path = make(tmp_path)
    with pytest.raises(FmuError) as e:
        FmuPlant(path)
    assert fragment in str(e.value) and "\n" not in str(e.value), str(e.value)


def test_a_full_disk_while_unpacking_is_one_line(fmu_path, monkeypatch):
    import errno

    import smarobot.cosim.plant as plant

    def full(*a, **kw):
        raise OSError(errno.ENOSPC, "No space left on device")
    monkeypatch.setattr(plant, "extract", full)
    with pytest.raises(FmuError) as e:
        FmuPlant(fmu_path("Thermostat"))
    assert str(e.value).startswith("Thermostat.fmu: cannot unpack the archive into ")
    assert str(e.value).endswith("(No space left on device)")


def test_unpacked_fmus_of_dead_processes_are_removed(tmp_path, monkeypatch):
    import subprocess
    import sys

    from smarobot.common.files import remove_stale

    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    (tmp_path / f"smarobot-fmu-{dead.pid}-abc").mkdir()
    (tmp_path / f"smarobot-fmu-{dead.pid}-abc" / "f").write_text("x")
    alive = tmp_path / f"smarobot-fmu-{os.getppid()}-def"
    alive.mkdir()
    other = tmp_path / "smarobot-fmu-oldstyle"
    other.mkdir()
    assert remove_stale(tmp_path, "smarobot-fmu-") == [tmp_path / f"smarobot-fmu-{dead.pid}-abc"]
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted([alive.name, other.name])


def test_a_build_leaves_no_folder_and_keeps_the_compiler_temporaries_inside_it(tmp_path, monkeypatch):
    from smarobot.fmu.build import build_fmu
    from smarobot.models import examples

    log = tmp_path / "tmpdir.txt"
    wrapper = tmp_path / "cc.sh"
    wrapper.write_text(f'#!/bin/sh\necho "$TMPDIR" >> {log}\nexec cc "$@"\n')
    wrapper.chmod(0o755)
    monkeypatch.setenv("CC", str(wrapper))
    out = tmp_path / "build"
    out.mkdir()
    (out / ".smarobot-build-999999999-stale").mkdir()          # a pid no process has: a killed build's folder
    (out / ".Lag.fmu.999999999.abcd.tmp").write_bytes(b"PK")     # and its half-written archive
    build_fmu(examples.FirstOrderLag(), out / "Lag.fmu")
    assert sorted(p.name for p in out.iterdir()) == ["Lag.fmu"]      # the lock is removed on release
    used = log.read_text().split()
    assert used and all(u.startswith(str(out / ".smarobot-build-")) for u in used), used


def test_a_run_killed_with_sigkill_leaves_a_folder_the_next_start_removes(fmu_path, tmp_path):
    import signal
    import subprocess
    import sys

    from smarobot.common.files import remove_stale

    child = subprocess.Popen([sys.executable, "-c", "import sys, time\nfrom smarobot.cosim.plant import FmuPlant\n"
                              f"p = FmuPlant({str(fmu_path('Thermostat'))!r})\nprint(p.unzipped, flush=True)\n"
                              "time.sleep(120)\n"], stdout=subprocess.PIPE, text=True,
                             env={**os.environ, "TMPDIR": str(tmp_path)})
    unzipped = child.stdout.readline().strip()
    assert unzipped.startswith(str(tmp_path / f"smarobot-fmu-{child.pid}-"))
    child.send_signal(signal.SIGKILL)
    child.wait()
    assert os.path.isdir(unzipped)                      # SIGKILL: the process could not remove it
    assert remove_stale(tmp_path, "smarobot-fmu-") == [Path(unzipped)]
    assert not os.path.exists(unzipped)
