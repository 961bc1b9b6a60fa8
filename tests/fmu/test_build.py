"""The FMU archive: its binary, its sources, and one source of truth for XML and C."""

import re
import subprocess
import zipfile

import numpy as np
import pytest
from fmpy import read_model_description, simulate_fmu

from smarobot.fmu.build import BuildError, build_fmu
from smarobot.fmu.codegen import generate
from smarobot.models.examples import Thermostat, VanDerPol


def test_archive_layout(fmu_path):
    names = set(zipfile.ZipFile(fmu_path("Thermostat")).namelist())
    assert {"modelDescription.xml", "binaries/linux64/Thermostat.so", "sources/model.c", "sources/config.h",
            "sources/fmi2_api.c", "sources/instance.c", "sources/fmu_state.c", "sources/solver.c", "sources/model.h",
            "sources/instance.h", "sources/solver.h", "sources/CMakeLists.txt", "sources/fmi2Functions.h",
            "sources/fmi2FunctionTypes.h", "sources/fmi2TypesPlatform.h"} <= names


def _extract(path, tmp_path):
    zipfile.ZipFile(path).extractall(tmp_path)
    return tmp_path


def test_only_fmi_symbols_are_exported(fmu_path, tmp_path):
    so = _extract(fmu_path("VanDerPol"), tmp_path) / "binaries/linux64/VanDerPol.so"
    out = subprocess.run(["nm", "-D", "--defined-only", str(so)], capture_output=True, text=True, check=True).stdout
    symbols = {line.split()[-1] for line in out.splitlines() if line.split()[1] in "TtDdBbRr"}
    assert symbols and all(s.startswith("fmi2") for s in symbols), sorted(symbols)
    assert len(symbols) == 44            # the whole FMI 2.0 ME + CS API


def test_binary_needs_no_new_glibc(fmu_path, tmp_path):
    """exp/log/pow are bound to their oldest versions: loadable on glibc 2.17 (manylinux2014)."""
    so, = (_extract(fmu_path("Functions"), tmp_path) / "binaries/linux64").glob("*.so")
    out = subprocess.run(["objdump", "-T", str(so)], capture_output=True, text=True, check=True).stdout
    versions = {tuple(map(int, v.split("."))) for v in re.findall(r"GLIBC_([\d.]+)", out)}
    assert versions and max(versions) <= (2, 17), sorted(versions)
    needed = subprocess.run(["readelf", "-d", str(so)], capture_output=True, text=True, check=True).stdout
    assert set(re.findall(r"Shared library: \[(.+?)\]", needed)) <= {"libm.so.6", "libc.so.6"}


def test_generated_c_compiles_without_warnings(tmp_path):
    build_fmu(Thermostat(), tmp_path / "T.fmu", extra_flags=["-Werror", "-Wpedantic", "-Wshadow"])


def test_sources_rebuild_with_plain_cc(fmu_path, tmp_path):
    root = _extract(fmu_path("VanDerPol"), tmp_path)
    so = root / "binaries/linux64/VanDerPol.so"
    so.unlink()
    src = root / "sources"
    subprocess.run(["cc", "-shared", "-fPIC", "-O2", "-o", str(so), *map(str, sorted(src.glob("*.c"))), "-lm"],
                   check=True)
    res = simulate_fmu(str(root), stop_time=5.0, output_interval=0.1)
    ref = simulate_fmu(str(fmu_path("VanDerPol")), stop_time=5.0, output_interval=0.1)
    np.testing.assert_array_equal(res["x0"], ref["x0"])


def test_sources_rebuild_with_fmpy_compile(fmu_path, tmp_path):
    """fmpy's CMake build of the <SourceFiles> listed in modelDescription.xml."""
    from fmpy.build import build_platform_binary

    root = _extract(fmu_path("Thermostat"), tmp_path / "fmu")
    (root / "binaries/linux64/Thermostat.so").unlink()
    build_platform_binary(unzipdir=str(root))
    assert (root / "binaries/linux64/Thermostat.so").is_file()
    res = simulate_fmu(str(root), stop_time=100.0, output_interval=1.0)
    ref = simulate_fmu(str(fmu_path("Thermostat")), stop_time=100.0, output_interval=1.0)
    np.testing.assert_allclose(res["T"], ref["T"], rtol=1e-12)


def test_value_references_agree_between_xml_and_c():
    gen = generate(VanDerPol().compile())
    enum = dict(re.findall(r"^\s+(vr_\w+) = (\d+),", gen.files["config.h"], re.M))
    xml = dict(re.findall(r'name="([^"]+)" valueReference="(\d+)"', gen.files["modelDescription.xml"]))
    assert len(enum) == len(xml) == 11
    for name, vr in xml.items():
        assert enum["vr_" + re.sub(r"\W", "_", name.replace("der(", "der_").rstrip(")"))] == vr
    table = re.findall(r'\{"([^"]+)", "[^"]*", VK_\w+', gen.files["model.c"])
    assert table == list(xml)            # MODEL_VARS is indexed by value reference


def test_guid_is_deterministic_and_changes_with_the_model():
    a, b = generate(VanDerPol().compile()), generate(VanDerPol().compile())
    assert a.guid == b.guid and re.fullmatch(r"\{[0-9a-f-]{36}\}", a.guid)
    from smarobot.models.examples.van_der_pol import VanDerPolOscillator
    from smarobot.models import Diagram

    other = Diagram(name="VanDerPol", blocks={"osc": VanDerPolOscillator(mu=2.0)}, inputs={"u": "osc.u"},
                    outputs={"x0": "osc.x0", "x1": "osc.x1"})
    assert generate(other.compile()).guid != a.guid


def test_model_structure_dependencies(fmu_path):
    md = read_model_description(str(fmu_path("FirstOrderLag")))
    deps = {u.variable.name: sorted(d.name for d in u.dependencies) for u in md.derivatives + md.outputs}
    assert deps == {"der(lag.y)": ["lag.y", "u"], "y": ["lag.y"]}
    initial = {u.variable.name: sorted(d.name for d in u.dependencies) for u in md.initialUnknowns}
    assert initial == {"der(lag.y)": ["gain.k", "lag.T", "lag.y", "u"], "y": ["lag.y"]}


def test_units_are_declared_with_base_units(fmu_path):
    md = read_model_description(str(fmu_path("Thermostat")))
    units = {u.name: u.baseUnit for u in md.unitDefinitions}
    assert units["degC"].K == 1 and units["degC"].offset == 273.15
    assert (units["W/K"].kg, units["W/K"].m, units["W/K"].s, units["W/K"].K) == (1, 2, -3, -1)


def test_compiler_failure_is_reported(tmp_path, monkeypatch):
    monkeypatch.setenv("CC", "cc -DSMAROBOT_MODEL_H -DALLOC_SIZE=")
    with pytest.raises(BuildError, match="C compiler failed"):
        build_fmu(VanDerPol(), tmp_path / "x.fmu")


def test_output_must_be_an_fmu(tmp_path):
    with pytest.raises(BuildError, match="must end in .fmu"):
        build_fmu(VanDerPol(), tmp_path / "x.zip")
