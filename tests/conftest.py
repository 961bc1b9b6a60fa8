"""Shared fixtures: the example FMUs are generated and compiled once per test session."""

import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).parent))   # tests/support is importable as `support`

from smarobot.fmu.build import build_fmu  # noqa: E402
from smarobot.models import examples  # noqa: E402
from support.models import Functions  # noqa: E402

EXAMPLES = {
    "FirstOrderLag": examples.FirstOrderLag,
    "VanDerPol": examples.VanDerPol,
    "BouncingBall": examples.BouncingBall,
    "Thermostat": examples.Thermostat,
    "Functions": Functions,
}


@pytest.fixture(scope="session")
def fmu_dir(tmp_path_factory):
    return tmp_path_factory.mktemp("fmus")


@pytest.fixture(scope="session")
def example_fmus(fmu_dir):
    """{name: (diagram instance, flat model, path of the built .fmu)} for every example."""
    built = {}
    for name, cls in EXAMPLES.items():
        diagram = cls()
        model = diagram.compile()
        built[name] = (diagram, model, build_fmu(model, fmu_dir / f"{name}.fmu"))
    return built


@pytest.fixture(scope="session")
def fmu_path(example_fmus):
    return lambda name: example_fmus[name][2]


@pytest.fixture(scope="session", autouse=True)
def _cleanup_unzipped():
    yield
    from support.fmi import cleanup
    cleanup()
