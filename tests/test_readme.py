"""README.md runs as written: every fenced code block is run in order in a fresh folder set up as
the repository is after `make run`, the README's first step (a copy of scenarios/, .venv pointing at
this interpreter's environment, and the plant FMUs and calibrations `make run` leaves in build/,
copied with their times when the suite has built them; the blocks rebuild them if not), and the
command list names exactly the CLI's subcommands, options and choices.

Blocks: a block whose first line is `# NAME.ext` is saved as NAME.ext first; ```python blocks
are then run with this interpreter, ```sh / ```bash / ```console blocks with bash -e, the
environment's bin/ first on PATH (what `source .venv/bin/activate` does); ```toml and other
saved blocks are files only; ```text blocks are not run. A block the test must not run (it takes
minutes, or runs this suite) follows a line `<!-- not run: REASON -->`.
"""

from __future__ import annotations

import argparse
import os
import re
import shutil
import subprocess
import sys
import time
from pathlib import Path

import pytest

from smarobot.cosim.cache import BUILD
from smarobot.cosim.scenario import TOP_KEYS
from smarobot.tools.cli import parser

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
BIN = Path(sys.executable).parent
FENCE = re.compile(r"^```(\w*)\n(.*?)^```\s*$", re.M | re.S)
NOT_RUN = re.compile(r"<!--\s*not run:\s*(.+?)\s*-->\s*\Z")
FILE_NAME = re.compile(r"#\s*([\w.-]+\.(?:py|toml|csv))\b")
SHELL, RUN = ("sh", "bash", "console"), ("python", "sh", "bash", "console")


def blocks(text: str) -> list:
    """[(language, code, reason not run or None, line number)] in the README's order."""
    out = []
    for m in FENCE.finditer(text):
        before = text[:m.start()].rstrip()
        skip = NOT_RUN.search(before)
        out.append((m.group(1), m.group(2), skip.group(1) if skip else None, text.count("\n", 0, m.start()) + 1))
    return out


def test_the_readme_has_blocks_and_few_are_skipped():
    found = blocks(README.read_text())
    skipped = [(line, reason) for lang, _, reason, line in found if reason]
    assert sum(lang in RUN for lang, *_ in found) >= 6
    assert len(skipped) <= 2, f"README blocks not run: {skipped}"
    assert all(len(reason) > 10 for _, reason in skipped), skipped
    assert not any("..." in code and lang == "python" for lang, code, *_ in found), "a python block with '...'"


@pytest.mark.slow
def test_every_readme_block_runs(tmp_path):
    shutil.copytree(ROOT / "scenarios", tmp_path / "scenarios")
    build = BUILD                              # the suite's own build folder
    for name in ("SoftRobot.fmu", "StiffnessModel.fmu"):
        if (build / name).is_file():
            (tmp_path / "build").mkdir(exist_ok=True)
            shutil.copy2(build / name, tmp_path / "build" / name)     # its time kept: fresh if the sources are older
    if (build / "calibration").is_dir():
        shutil.copytree(build / "calibration", tmp_path / "build" / "calibration")
    (tmp_path / ".venv").symlink_to(BIN.parent, target_is_directory=True)
    env = {**os.environ, "PATH": f"{BIN}{os.pathsep}{os.environ.get('PATH', '')}", "MPLBACKEND": "Agg"}
    env.pop("PYTHONPATH", None)                # the installed package only, as a user has it
    ran = 0
    for lang, code, reason, line in blocks(README.read_text()):
        if reason or lang == "text":
            continue
        first = code.splitlines()[0] if code.strip() else ""
        name = FILE_NAME.match(first)
        if name:
            (tmp_path / name.group(1)).write_text(code)
        if lang == "python":
            path = tmp_path / (name.group(1) if name else f"block_{line}.py")
            path.write_text(code)
            command = [sys.executable, path.name]
        elif lang in SHELL:
            command = ["bash", "-e", "-o", "pipefail", "-c", code]
        else:
            assert name, f"README.md line {line}: a ```{lang} block that is neither run nor a named file"
            continue
        start = time.perf_counter()
        done = subprocess.run(command, cwd=tmp_path, env=env, capture_output=True, text=True, timeout=300)
        print(f"README.md line {line} ({lang}): {time.perf_counter() - start:.1f} s")    # pytest -s shows the costs
        assert done.returncode == 0, f"README.md line {line} ({lang}) failed:\n{done.stdout[-2000:]}\n{done.stderr[-3000:]}"
        assert "Traceback" not in done.stderr, f"README.md line {line}:\n{done.stderr[-3000:]}"
        ran += 1
    assert ran >= 6
    # what the blocks claim to write is there
    for path in ("build/Room.fmu", "build/Room_fmi3.fmu", "build/tde_fmi3.fmu", "out/short_step.png",
                 "out/filtered_estimated_force.csv", "out/loop/short_step_tde.csv", "out/analysis/analysis.md",
                 "out/pi_gains.toml", "out/claims/claims.md", "out/room/Room.png", "out/fig05_actuator.png"):
        assert (tmp_path / path).is_file(), path


def _subcommands() -> dict:
    sub = next(a for a in parser()._actions if isinstance(a, argparse._SubParsersAction))
    return dict(sub.choices)


def _synopsis(text: str) -> dict:
    """{command: its lines in the README's command list} (a line `smarobot CMD ...` and the
    indented lines after it)."""
    block = next(code for lang, code, *_ in blocks(text) if lang == "text" and "smarobot tune" in code)
    out, current = {}, None
    for line in block.splitlines():
        m = re.match(r"smarobot (\w+)", line)
        if m:
            current = m.group(1)
            out.setdefault(current, []).append(line)
        elif line.startswith(" ") and current:
            out[current].append(line)
        else:
            current = None
    return {k: "\n".join(v) for k, v in out.items()}


def _options(text: str) -> set:
    return set(re.findall(r"(?<![\w-])(--?[a-z][\w-]*)", text))


def test_the_readme_lists_every_subcommand_option_and_choice():
    text = README.read_text()
    synopsis = _synopsis(text)
    commands = _subcommands()
    assert set(synopsis) == set(commands), f"README synopsis {sorted(synopsis)}, CLI {sorted(commands)}"
    for name, sub in commands.items():
        listed = _options(synopsis[name])
        cli = set()
        for action in sub._actions:
            if isinstance(action, argparse._HelpAction):
                continue
            cli |= set(action.option_strings)
            if action.option_strings:
                assert listed & set(action.option_strings), f"README: smarobot {name} lacks {action.option_strings[-1]}"
            for choice in action.choices or ():
                assert re.search(rf"(?<![\w-]){re.escape(str(choice))}(?![\w-])", synopsis[name]), \
                    f"README: smarobot {name} lacks the choice {choice} of {action.dest}"
        assert listed <= cli, f"README: smarobot {name} lists {sorted(listed - cli)}, which the CLI does not have"
        assert re.search(rf"\*\*{name}\*\*", text), f"README: no paragraph on smarobot {name}"
    top = {o for a in parser()._actions for o in a.option_strings if not isinstance(a, argparse._HelpAction)}
    assert top <= _options(text)


def test_the_readme_names_every_scenario_key():
    text = README.read_text()
    for key in TOP_KEYS:
        assert re.search(rf"`(\[\[|\[)?{key}(\.NAME)?(\]\]|\])?`", text), f"README: scenario key {key} missing"


def test_every_example_model_imports_from_another_folder(tmp_path):
    """The example files run when copied anywhere (no relative imports): each compiles."""
    files = sorted(p for p in (ROOT / "models" / "examples").glob("*.py") if p.name != "__init__.py")
    assert len(files) >= 5
    for p in files:
        shutil.copy(p, tmp_path / p.name)
    script = ("import importlib, sys\n"
              "from smarobot.models import Diagram\n"
              "for name in sys.argv[1:]:\n"
              "    mod = importlib.import_module(name)\n"
              "    ds = [v for v in vars(mod).values() if isinstance(v, type) and issubclass(v, Diagram)\n"
              "          and v.__module__ == name]\n"
              "    assert ds, name\n"
              "    for d in ds:\n"
              "        print(name, d().compile().name)\n")
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    done = subprocess.run([sys.executable, "-c", script, *(p.stem for p in files)], cwd=tmp_path, env=env,
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr[-3000:]
    assert len(done.stdout.splitlines()) == len(files)
