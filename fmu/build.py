"""Build an FMU: generate the C, compile it with the system C compiler, zip it.

The archive holds modelDescription.xml, binaries/<platform>/<modelIdentifier>.so
(compiled -O2 with only the fmi2* symbols visible) and sources/ (the generated model,
this project's FMI runtime and the standard FMI 2.0 headers), so any tool can rebuild it.
With fmi_version=3 it is an FMI 3.0 archive of the same model: fmi3_api.c in place of
fmi2_api.c (only fmi3* symbols visible), binaries/x86_64-linux/, and
sources/buildDescription.xml in place of <SourceFiles>.

Concurrent builds are safe: a build holds `locked(path)` and writes the archive with
`replace_atomically(path)`, so a reader sees the old FMU or the new one, never a part.
Both helpers (common/files.py) are for any file that several processes may write (result caches too).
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

from smarobot.common.files import atomic_write, locked, remove_stale
from smarobot.models.diagram import Diagram
from smarobot.models.errors import SmarobotError
from smarobot.models.flat import FlatModel

from .codegen import FMI_VERSIONS, Generated, check_model, generate
from .runtime import FMI_HEADERS as HEADERS
from .runtime import FOLDER as RUNTIME
from .runtime import sources as runtime_sources

FMI_HEADERS = HEADERS[2]
CFLAGS = ("-std=c99", "-O2", "-fPIC", "-shared", "-fvisibility=hidden", "-Wall", "-Wextra")


class BuildError(SmarobotError, RuntimeError):
    """The FMU could not be built; the message says which step failed and why."""


# the helpers for files that several processes write live in .files (standard library only); kept
# importable from here for the callers that know them by this module


def fmi_platform(fmi_version: int = 2) -> tuple[str, str]:
    """The binaries folder of this machine (FMI 2.0: linux64; FMI 3.0: x86_64-linux) and the
    shared-library suffix."""
    machine = platform.machine().lower()
    if machine not in ("x86_64", "amd64"):
        raise BuildError(f"FMI 2.0 defines no binaries folder for {platform.system()} {machine}")
    if sys.platform.startswith("linux"):
        return ("linux64" if fmi_version == 2 else "x86_64-linux"), ".so"
    if sys.platform == "darwin":
        return ("darwin64" if fmi_version == 2 else "x86_64-darwin"), ".dylib"
    raise BuildError(f"building binaries on {sys.platform} is not supported")


def _compiler() -> list[str]:
    cc = os.environ.get("CC") or shutil.which("cc") or shutil.which("gcc") or shutil.which("clang")
    if not cc:
        raise BuildError("no C compiler found: install gcc or clang, or set CC")
    return shlex.split(cc)


def write_sources(model: FlatModel, folder: Path, fmi_version: int = 2) -> Generated:
    """Write the complete, self-contained C sources of the model's FMU into folder: the runtime's
    files of that FMI version (the other version's API and headers left out)."""
    gen = generate(model, fmi_version)
    folder.mkdir(parents=True, exist_ok=True)
    for name, text in gen.files.items():
        if name != "modelDescription.xml":
            (folder / name).write_text(text, encoding="utf-8")
    other = "fmi3" if fmi_version == 2 else "fmi2_api"
    for f in sorted(RUNTIME.iterdir()):
        if f.suffix in (".c", ".h") and not f.name.startswith(other):
            shutil.copy(f, folder / f.name)
    headers = Path(fmpy.__file__).parent / "c-code"
    for h in HEADERS[2]:   # FMI 3 too: the instance speaks FMI 2 types (runtime/__init__.py)
        shutil.copy(headers / h, folder / h)
    return gen


def compile_binary(sources: Path, output: Path, extra_flags=(), tmpdir: Path | None = None,
                   fmi_version: int = 2) -> None:
    cmd = [*_compiler(), *CFLAGS, *extra_flags, "-I", str(sources), "-o", str(output),
           *(str(sources / f) for f in runtime_sources(fmi_version)), "-lm"]
    if sys.platform.startswith("linux"):
        cmd[1:1] = ["-static-libgcc", "-DSMAROBOT_PIN_GLIBC"]
    try:
        env = None if tmpdir is None else {**os.environ, "TMPDIR": str(tmpdir)}
        res = subprocess.run(cmd, capture_output=True, text=True, env=env)
    except OSError as e:
        raise BuildError(f"cannot run the C compiler {cmd[0]!r}: {e}") from None
    if res.returncode != 0:   # the compiler's own lines, line breaks kept
        lines = (res.stderr or res.stdout).strip().splitlines()
        more = f"\n... ({len(lines) - 40} more lines)" if len(lines) > 40 else ""
        raise BuildError(f"C compiler failed ({cmd[0]}):\n" + "\n".join(lines[:40]) + more)


def build_fmu(model: FlatModel | Diagram, path: str | os.PathLike | None = None,
              extra_flags=(), fmi_version: int = 2) -> Path:
    """Export a diagram (or its flat model) as an FMI 2.0 FMU (ME + CS), or with fmi_version=3 as an
    FMI 3.0 FMU of the same model; return its path."""
    if fmi_version not in FMI_VERSIONS or isinstance(fmi_version, bool):
        raise BuildError(f"fmi_version: expected 2 or 3, got {fmi_version!r}")
    if isinstance(model, Diagram):
        model = model.compile()
    check_model(model)          # the name is used in a path below: the rules first
    folder, suffix = fmi_platform(fmi_version)
    path = Path(path) if path else Path("build") / f"{model.name}.fmu"
    if path.suffix != ".fmu":
        raise BuildError(f"output file {str(path)!r} must end in .fmu")
    try:
        return _build(model, path, folder, suffix, extra_flags, fmi_version)
    except OSError as e:
        raise BuildError(f"cannot write the FMU {str(path)!r}: {e.strerror or e}") from None


BUILD_PREFIX = ".smarobot-build-"     # + pid + "-" + random: a build's sources, objects and compiler temporaries


def _build(model: FlatModel, path: Path, folder: str, suffix: str, extra_flags, fmi_version: int = 2) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    remove_stale(path.parent, BUILD_PREFIX)
    remove_stale(path.parent, f".{path.name}.", sep=".")      # a killed build's half-written archive
    # the build folder sits beside the FMU (build/), and the compiler's own temporaries inside it
    # (TMPDIR): a build killed with SIGKILL leaves one hidden folder there, removed at the next build
    with locked(path), tempfile.TemporaryDirectory(prefix=f"{BUILD_PREFIX}{os.getpid()}-", dir=path.parent) as tmp:
        root = Path(tmp)
        gen = write_sources(model, root / "sources", fmi_version)
        (root / "modelDescription.xml").write_text(gen.files["modelDescription.xml"], encoding="utf-8")
        binary = root / "binaries" / folder / (gen.layout.identifier + suffix)
        binary.parent.mkdir(parents=True)
        (root / "tmp").mkdir()
        compile_binary(root / "sources", binary, extra_flags, tmpdir=root / "tmp", fmi_version=fmi_version)
        shutil.rmtree(root / "tmp")
        _zip(root, path)
    return path


def _zip(root: Path, path: Path) -> None:
    """A reproducible archive (sorted entries, a fixed timestamp), written under a
    per-process temporary name and renamed into place."""
    with atomic_write(path, "wb") as out, zipfile.ZipFile(out, "w", zipfile.ZIP_DEFLATED) as z:
        for f in sorted(p for p in root.rglob("*") if p.is_file()):
            info = zipfile.ZipInfo(f.relative_to(root).as_posix(), date_time=(1980, 1, 1, 0, 0, 0))
            info.compress_type = zipfile.ZIP_DEFLATED
            info.external_attr = 0o644 << 16
            z.writestr(info, f.read_bytes())
