"""The shipped sources/ rebuild anywhere (issue 8 item 7): with a plain cc, with the CMake
project they carry and with fmpy compile, each into a binary that exports exactly the 44
fmi2 functions, depends on libm, and runs from a C host that itself links no libm."""

import re
import subprocess
import zipfile
from pathlib import Path

import fmpy
import numpy as np
import pytest
from fmpy import read_model_description

HEADERS = Path(fmpy.__file__).parent / "c-code"
FMI2_FUNCTIONS = set(re.findall(r"FMI2_Export\s+\w+TYPE\s+(fmi2\w+);", (HEADERS / "fmi2Functions.h").read_text()))

HOST = r"""
#include <dlfcn.h>
#include <stdio.h>
#include <stdlib.h>
#include "fmi2Functions.h"

static void logger(fmi2ComponentEnvironment e, fmi2String name, fmi2Status s, fmi2String cat, fmi2String msg, ...) {
    (void)e; (void)cat;
    fprintf(stderr, "%s [%d]: %s\n", name, (int)s, msg);
}

#define LOAD(f) f##TYPE *f = (f##TYPE *)dlsym(lib, #f); if (!f) { printf("missing %s\n", #f); return 1; }

int main(int argc, char **argv) {
    void *lib = dlopen(argv[1], RTLD_NOW | RTLD_LOCAL);
    if (!lib) { printf("dlopen: %s\n", dlerror()); return 1; }
    LOAD(fmi2GetVersion) LOAD(fmi2Instantiate) LOAD(fmi2SetupExperiment) LOAD(fmi2EnterInitializationMode)
    LOAD(fmi2ExitInitializationMode) LOAD(fmi2DoStep) LOAD(fmi2GetReal) LOAD(fmi2FreeInstance)
    fmi2CallbackFunctions cb = {logger, calloc, free, NULL, NULL};
    fmi2Component c = fmi2Instantiate("host", fmi2CoSimulation, argv[2], "", &cb, fmi2False, fmi2False);
    if (!c) { printf("instantiate failed\n"); return 1; }
    fmi2ValueReference vr = (fmi2ValueReference)atoi(argv[3]);
    if (fmi2SetupExperiment(c, fmi2False, 0, 0, fmi2False, 0) || fmi2EnterInitializationMode(c) ||
        fmi2ExitInitializationMode(c)) { printf("initialization failed\n"); return 1; }
    printf("%s\n", fmi2GetVersion());
    for (int k = 0; k < 100; k++) {
        double y;
        if (fmi2DoStep(c, k * 0.05, 0.05, fmi2True)) { printf("doStep failed\n"); return 1; }
        fmi2GetReal(c, &vr, 1, &y);
        printf("%.17g\n", y);
    }
    fmi2FreeInstance(c);
    return 0;
}
"""


def needed(so: Path) -> set:
    out = subprocess.run(["readelf", "-d", str(so)], capture_output=True, text=True, check=True).stdout
    return set(re.findall(r"Shared library: \[(.+?)\]", out))


def exported(so: Path) -> set:
    out = subprocess.run(["nm", "-D", "--defined-only", str(so)], capture_output=True, text=True, check=True).stdout
    return {line.split()[-1] for line in out.splitlines() if line.split()[1] in "TtDdBbRrVvWi"}


@pytest.fixture(scope="module")
def host(tmp_path_factory):
    """A C importer linked without libm (so a binary that forgets libm cannot borrow it)."""
    folder = tmp_path_factory.mktemp("host")
    (folder / "host.c").write_text(HOST)
    exe = folder / "host"
    subprocess.run(["cc", "-std=c99", "-D_POSIX_C_SOURCE=200809L", "-I", str(HEADERS), "-o", str(exe),
                    str(folder / "host.c"), "-ldl"], check=True)
    assert not any(lib.startswith("libm.") for lib in needed(exe))
    return exe


@pytest.fixture(scope="module")
def fmu(fmu_path):
    """Functions: erf, sin, cos, exp, sqrt, Min, Max... the libm calls an FMU makes."""
    path = fmu_path("Functions")
    md = read_model_description(str(path))
    return path, md.guid, next(v.valueReference for v in md.modelVariables if v.name == "y")


def run_host(host, so, guid, vr) -> np.ndarray:
    res = subprocess.run([str(host), str(so), guid, str(vr)], capture_output=True, text=True)
    assert res.returncode == 0, res.stdout + res.stderr
    lines = res.stdout.split()
    assert lines[0] == "2.0"
    return np.array([float(v) for v in lines[1:]])


def unpack(path, folder: Path) -> Path:
    zipfile.ZipFile(path).extractall(folder)
    (folder / "binaries/linux64/FunctionsDiagram.so").unlink()
    return folder


def build_cc(root: Path) -> Path:
    so = root / "cc.so"
    subprocess.run(["cc", "-shared", "-fPIC", "-O2", "-o", str(so), *map(str, sorted((root / "sources").glob("*.c"))),
                    "-lm"], check=True)
    return so


def build_cmake(root: Path) -> Path:
    build = root / "cmake-build"
    subprocess.run(["cmake", "-S", str(root / "sources"), "-B", str(build), "-DCMAKE_BUILD_TYPE=Release"],
                   check=True, capture_output=True)
    subprocess.run(["cmake", "--build", str(build)], check=True, capture_output=True)
    return build / "FunctionsDiagram.so"


def build_fmpy(root: Path) -> Path:
    from fmpy.build import build_platform_binary

    build_platform_binary(unzipdir=str(root))
    return root / "binaries/linux64/FunctionsDiagram.so"


@pytest.mark.parametrize("how", ["cc", "cmake", "fmpy"])
def test_sources_rebuild_into_a_binary_a_c_host_loads(how, fmu, host, tmp_path, monkeypatch):
    path, guid, vr = fmu
    if how == "fmpy":
        # fmpy's own CMakeLists.txt links no libm, and an FMI 2.0 source FMU cannot carry link
        # options: CMake takes them from LDFLAGS (docs/fmu.md)
        monkeypatch.setenv("LDFLAGS", "-Wl,--no-as-needed -lm")
    root = unpack(path, tmp_path / "fmu")
    so = {"cc": build_cc, "cmake": build_cmake, "fmpy": build_fmpy}[how](root)
    assert exported(so) == FMI2_FUNCTIONS and len(FMI2_FUNCTIONS) == 44
    assert "libm.so.6" in needed(so)
    shipped = tmp_path / "shipped"
    zipfile.ZipFile(path).extractall(shipped)
    expected = run_host(host, shipped / "binaries/linux64/FunctionsDiagram.so", guid, vr)
    np.testing.assert_allclose(run_host(host, so, guid, vr), expected, rtol=1e-9, atol=1e-12)


def test_fmpy_compile_hides_the_runtime_without_any_flag(fmu, tmp_path, monkeypatch):
    """The visibility is in the sources: fmpy's build (no -fvisibility=hidden) exports the 44 too."""
    monkeypatch.delenv("LDFLAGS", raising=False)
    path, _, _ = fmu
    so = build_fmpy(unpack(path, tmp_path / "fmu"))
    assert exported(so) == FMI2_FUNCTIONS
