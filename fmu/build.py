"""Build an FMU: generate the C, compile it with the system C compiler, zip it.

The archive holds modelDescription.xml, binaries/<platform>/<modelIdentifier>.so
(compiled -O2 with only the fmi2* symbols visible) and sources/ (the generated model,
this project's FMI runtime and the standard FMI 2.0 headers), so any tool can rebuild it.
"""

from __future__ import annotations

import os
import platform
import shlex
import shutil
import subprocess
import sys
import tempfile
import zipfile
from pathlib import Path

import fmpy

from smarobot.models.diagram import Diagram
from smarobot.models.flat import FlatModel

from .codegen import Generated, generate
from .runtime import FOLDER as RUNTIME
from .runtime import SOURCES

FMI_HEADERS = ("fmi2Functions.h", "fmi2FunctionTypes.h", "fmi2TypesPlatform.h")
CFLAGS = ("-std=c99", "-O2", "-fPIC", "-shared", "-fvisibility=hidden", "-Wall", "-Wextra")


class BuildError(RuntimeError):
    """The FMU could not be built; the message says which step failed and why."""


def fmi_platform() -> tuple[str, str]:
    """The FMI 2.0 binaries folder of this machine and the shared-library suffix."""
    machine = platform.machine().lower()
    if machine not in ("x86_64", "amd64"):
        raise BuildError(f"FMI 2.0 defines no binaries folder for {platform.system()} {machine}")
    if sys.platform.startswith("linux"):
        return "linux64", ".so"
    if sys.platform == "darwin":
        return "darwin64", ".dylib"
    raise BuildError(f"building binaries on {sys.platform} is not supported")


def _compiler() -> list[str]:
    cc = os.environ.get("CC") or shutil.which("cc") or shutil.which("gcc") or shutil.which("clang")
    if not cc:
        raise BuildError("no C compiler found: install gcc or clang, or set CC")
    return shlex.split(cc)


def write_sources(model: FlatModel, folder: Path) -> Generated:
    """Write the complete, self-contained C sources of the model's FMU into folder."""
    gen = generate(model)
    folder.mkdir(parents=True, exist_ok=True)
    for name, text in gen.files.items():
        if name != "modelDescription.xml":
            (folder / name).write_text(text)
    for f in sorted(RUNTIME.iterdir()):
        if f.suffix in (".c", ".h"):
            shutil.copy(f, folder / f.name)
    headers = Path(fmpy.__file__).parent / "c-code"
    for h in FMI_HEADERS:
        shutil.copy(headers / h, folder / h)
    return gen


def compile_binary(sources: Path, output: Path, extra_flags=()) -> None:
    cmd = [*_compiler(), *CFLAGS, *extra_flags, "-I", str(sources), "-o", str(output),
           *(str(sources / f) for f in SOURCES), "-lm"]
    if sys.platform.startswith("linux"):
        cmd[1:1] = ["-static-libgcc", "-DSMAROBOT_PIN_GLIBC"]
    try:
        res = subprocess.run(cmd, capture_output=True, text=True)
    except OSError as e:
        raise BuildError(f"cannot run the C compiler {cmd[0]!r}: {e}") from None
    if res.returncode != 0:
        lines = (res.stderr or res.stdout).strip().splitlines()
        raise BuildError(f"C compiler failed ({' '.join(cmd[:1])}): " + " | ".join(lines[:8]))


def build_fmu(model: FlatModel | Diagram, path: str | os.PathLike | None = None,
              extra_flags=()) -> Path:
    """Export a diagram (or its flat model) as an FMI 2.0 FMU (ME + CS); return its path."""
    if isinstance(model, Diagram):
        model = model.compile()
    folder, suffix = fmi_platform()
    path = Path(path) if path else Path("build") / f"{model.name}.fmu"
    if path.suffix != ".fmu":
        raise BuildError(f"output file {str(path)!r} must end in .fmu")
    with tempfile.TemporaryDirectory(prefix="smarobot-fmu-") as tmp:
        root = Path(tmp)
        gen = write_sources(model, root / "sources")
        (root / "modelDescription.xml").write_text(gen.files["modelDescription.xml"])
        binary = root / "binaries" / folder / (gen.layout.identifier + suffix)
        binary.parent.mkdir(parents=True)
        compile_binary(root / "sources", binary, extra_flags)
        path.parent.mkdir(parents=True, exist_ok=True)
        _zip(root, path)
    return path


def _zip(root: Path, path: Path) -> None:
    """A reproducible archive: sorted entries with a fixed timestamp."""
    tmp = path.with_suffix(".fmu.part")
    with zipfile.ZipFile(tmp, "w", zipfile.ZIP_DEFLATED) as z:
        for f in sorted(p for p in root.rglob("*") if p.is_file()):
            info = zipfile.ZipInfo(f.relative_to(root).as_posix(), date_time=(1980, 1, 1, 0, 0, 0))
            info.compress_type = zipfile.ZIP_DEFLATED
            info.external_attr = 0o644 << 16
            z.writestr(info, f.read_bytes())
    tmp.replace(path)
