"""The sweep engine: the override grammar, configurations, and runs on Dask that do not depend on
the number of workers (real FMUs, real local clusters; kept tiny: a 24 s scenario)."""

import copy
import subprocess
import sys

import pytest

from smarobot.cosim.scenario import ScenarioError
from smarobot.study.engine import Task, run_task
from smarobot.study.overrides import SweepError, apply_overrides, override_path, read_data
from smarobot.study.sweep import Param, configurations, parse_param, sweep

TINY = """
title = "tiny step"
duration = 24.0
dt = 0.05
seed = 3
controllers = ["estimated_force", "tde"]

[plant]
parameters = { "flex.adc_bits" = 12 }

[reference]
kind = "step"
at = 2.0
value = 40.0

[[metrics]]
kind = "rms_error"
window = [12, 24]
name = "e_RMS 12-24 s"

[[metrics]]
kind = "max_min_error"
window = [2, 24]
name = "max/min 2-24 s"
"""

PARAMS = ["plant.parameters.flex.noise_std=0,0.001", "controller.tde.B=0.01:0.02:2"]


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    path = tmp_path_factory.mktemp("sweep") / "tiny.toml"
    path.write_text(TINY)
    return path


# -- grammar ------------------------------------------------------------------------------------

@pytest.mark.parametrize("name, path", [
    ("dt", ("dt",)),
    ("plant.parameters.flex.noise_std", ("plant", "parameters", "flex.noise_std")),
    ("controller.tde.B", ("controller", "tde", "B")),
    ("controller.estimator.stiffness_heat.a1", ("controller", "estimator", "stiffness_heat.a1")),
    ("reference.value", ("reference", "value")),
    ("reference.segments[1][2]", ("reference", "segments", 1, 2)),
    ("stiffness.pulses[0][2]", ("stiffness", "pulses", 0, 2)),
])
def test_override_names_map_to_toml_key_paths(name, path):
    assert override_path(name) == path


@pytest.mark.parametrize("spec, values", [
    ("dt=0.02:0.1:5", [0.02, 0.04, 0.06, 0.08, 0.1]),
    ("plant.parameters.flex.adc_bits=10:14:5", [10, 11, 12, 13, 14]),
    ("controller.tde.B=0.01,0.02", [0.01, 0.02]),
    ("reference.value=45", [45]),
])
def test_param_grids_and_lists(spec, values):
    p = parse_param(spec)
    assert p.values == pytest.approx(values)
    assert [type(v) for v in p.values] == [type(v) for v in values]


def test_a_range_is_drawn_uniformly_with_samples():
    p = parse_param("plant.parameters.ambient.T_amb=18:30")
    assert (p.lo, p.hi, p.values) == (18.0, 30.0, None)
    draws = [c[p.name] for c in configurations([p], samples=50, seed=4)]
    assert all(18 <= v <= 30 for v in draws) and len(set(draws)) == 50


@pytest.mark.parametrize("spec, message", [
    ("dt", "--param 'dt': expected NAME=LO:HI:N"),
    ("foo=1:2:3", "--param 'foo=1:2:3': unknown override 'foo': expected dt, duration, seed"),
    ("plant.parameters=1:2:3", "unknown override 'plant.parameters'"),
    ("dt=0.1:x:3", "--param 'dt=0.1:x:3': 'x' is not a number"),
    ("dt=0.1:0.2:2.5", "N = '2.5' is not an integer >= 1"),
    ("dt=0.1:0.2:0", "N = '0' is not an integer >= 1"),
    ("dt=0.2:0.1:3", "LO 0.2 is above HI 0.1"),
    ("dt=0.1:0.2:3:4", "expected NAME=LO:HI:N"),
    ("dt=0.1:0.2:1", "one value (N = 1) needs LO = HI"),
    ("dt=nan", "'nan' is not a finite number"),
])
def test_bad_param_grammar_is_a_one_line_error(spec, message):
    with pytest.raises(SweepError) as e:
        parse_param(spec)
    assert message in str(e.value) and "\n" not in str(e.value)


def test_bad_param_on_the_command_line_is_one_line(tiny):
    p = subprocess.run([sys.executable, "-m", "smarobot.tools.cli", "sweep", str(tiny), "--param", "dt=0.1:0.2:x"],
                       capture_output=True, text=True)
    assert p.returncode == 1
    assert p.stderr.strip().splitlines() == [
        "smarobot: error: --param 'dt=0.1:0.2:x': N = 'x' is not an integer >= 1; expected NAME=LO:HI:N "
        "(N an integer >= 1), NAME=LO:HI (with --samples) or NAME=V1,V2,..."]


def test_grid_is_the_product_first_parameter_slowest():
    ps = [Param("a", values=[1, 2]), Param("b", values=[10, 20, 30])]
    assert configurations(ps) == [{"a": 1, "b": 10}, {"a": 1, "b": 20}, {"a": 1, "b": 30},
                                  {"a": 2, "b": 10}, {"a": 2, "b": 20}, {"a": 2, "b": 30}]


def test_random_configurations_are_drawn_up_front_from_the_seed():
    ps = [Param("a", lo=0.0, hi=1.0), Param("b", values=[10, 20, 30])]
    ten = configurations(ps, samples=10, seed=7)
    assert configurations(ps, samples=10, seed=7) == ten
    assert configurations(ps, samples=4, seed=7) == ten[:4]         # a prefix of a larger sample
    assert configurations(ps, samples=10, seed=8) != ten
    assert {c["b"] for c in ten} <= {10, 20, 30}


def test_grid_errors():
    with pytest.raises(SweepError, match="a range without N is drawn from, so it needs --samples"):
        configurations([Param("dt", lo=0.1, hi=0.2)])
    with pytest.raises(SweepError, match="--param dt: given twice"):
        configurations([Param("dt", values=[0.1]), Param("dt", values=[0.2])])


# -- overrides on the TOML data -----------------------------------------------------------------

def test_overrides_apply_to_a_copy_of_the_data():
    data = {"dt": 0.05, "seed": 1, "reference": {"kind": "square", "segments": [[10, 80, 60], [80, 150, 30]]},
            "plant": {"parameters": {"flex.adc_bits": 12}}}
    before = copy.deepcopy(data)
    new = apply_overrides(data, {"reference.segments[1][2]": 35.0, "plant.parameters.flex.noise_std": 1e-3,
                                 "controller.estimator.stiffness_heat.a1": 300.0, "seed": 5.0, "dt": 0.1})
    assert data == before
    assert new["reference"]["segments"] == [[10, 80, 60], [80, 150, 35.0]]
    assert new["plant"]["parameters"] == {"flex.adc_bits": 12, "flex.noise_std": 1e-3}
    assert new["controller"] == {"estimator": {"stiffness_heat.a1": 300.0}}
    assert new["seed"] == 5 and isinstance(new["seed"], int) and new["dt"] == 0.1


def test_an_index_past_the_end_names_the_override():
    data = {"reference": {"kind": "square", "segments": [[10, 80, 60]]}}
    with pytest.raises(SweepError, match=r"override 'reference.segments\[3\]\[2\]': scenario has 1 entries at "
                                         r"reference.segments, no index 3"):
        apply_overrides(data, {"reference.segments[3][2]": 1.0})


def test_variants_are_checked_like_scenario_files(tiny):
    data = read_data(tiny)
    with pytest.raises(SweepError, match=r"tiny.toml with dt=0.07: dt = 0.07 s does not divide the duration 24 s"):
        Task(str(tiny), data, {"dt": 0.07}).scenario()
    with pytest.raises(ScenarioError, match=r"tiny.toml: reference"):          # the scenario loader's own check
        Task(str(tiny), data, {"reference.segments": 3.0}).scenario()
    sc = Task(str(tiny), data, {"reference.value": 30.0, "controller.tde.B": 0.01}).scenario()
    assert sc.reference.value == 30.0 and sc.controller_parameters == {"tde": {"B": 0.01}}


def test_a_failing_configuration_is_recorded_not_raised(tiny):
    out = run_task(Task(str(tiny), read_data(tiny), {"plant.parameters.flex.adc_bits": -5.0}))
    assert set(out) == {"error"} and "flex.adc_bits" in out["error"]


# -- on Dask --------------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def sweeps(tiny):
    from distributed import LocalCluster

    params = [parse_param(p) for p in PARAMS]      # on the master: the engine, not the loop FMUs (test_fast_runs.py)
    one = sweep(tiny, params, workers=1, progress=False, fast=False)
    two = sweep(tiny, params, workers=2, progress=False, fast=False)
    with LocalCluster(n_workers=1, threads_per_worker=1, processes=True, dashboard_address=None) as cluster:
        remote = sweep(tiny, params, scheduler=cluster.scheduler_address, progress=False, fast=False)
    return one, two, remote


@pytest.mark.slow
def test_results_do_not_depend_on_the_number_of_workers(sweeps):
    one, two, _ = sweeps
    assert len(one.results) == 4 and all("runs" in r for r in one.results), one.results
    assert one.configs == two.configs
    assert one.results == two.results                      # exactly: each task is fully determined
    # and the configurations really differ: noise and B change the metrics
    rms = [r["runs"]["tde"]["metrics"]["e_RMS 12-24 s"] for r in one.results]
    assert len(set(rms)) == 4


@pytest.mark.slow
def test_an_existing_scheduler_by_address(sweeps):
    one, _, remote = sweeps
    assert remote.results == one.results


def test_an_unreachable_scheduler_is_a_one_line_error(tiny):
    with pytest.raises(SweepError, match="--scheduler nonsense: cannot reach a Dask scheduler there"):
        sweep(tiny, [parse_param("controller.tde.B=0.01")], scheduler="nonsense", progress=False)


@pytest.mark.slow
def test_sweep_files(sweeps, tmp_path):
    import csv
    import json

    from smarobot.study.sweep import write_sweep

    one = sweeps[0]
    csv_path, json_path = write_sweep(one, tmp_path, "tiny_sweep")
    rows = list(csv.reader(open(csv_path)))
    assert rows[0] == ["config", "plant.parameters.flex.noise_std", "controller.tde.B", "controller", "healthy",
                       "e_RMS 12-24 s", "e_RMS 12-24 s (x_meas)", "max/min 2-24 s max", "max/min 2-24 s min",
                       "max/min 2-24 s (x_meas) max", "max/min 2-24 s (x_meas) min", "note"]
    assert len(rows) == 1 + 4 * 2
    assert [r[3] for r in rows[1:3]] == ["estimated_force", "tde"]
    doc = json.loads(json_path.read_text(), parse_constant=lambda c: pytest.fail(f"non-strict JSON {c}"))
    assert [c["overrides"] for c in doc["configurations"]] == one.configs
    assert doc["configurations"][3]["runs"]["tde"]["metrics"]["e_RMS 12-24 s"] == \
        one.results[3]["runs"]["tde"]["metrics"]["e_RMS 12-24 s"]
    # every number reads back as the same double, as in every result CSV; the units in the JSON
    column = rows[0].index("e_RMS 12-24 s")
    assert rows[8][3] == "tde" and float(rows[8][column]) == one.results[3]["runs"]["tde"]["metrics"]["e_RMS 12-24 s"]
    assert doc["units"] == {"healthy": "1", "e_RMS 12-24 s": "mm", "e_RMS 12-24 s (x_meas)": "mm",
                            "max/min 2-24 s max": "mm", "max/min 2-24 s min": "mm",
                            "max/min 2-24 s (x_meas) max": "mm", "max/min 2-24 s (x_meas) min": "mm"}


def test_the_sweep_figure_names_units_and_keeps_its_title_above_the_axes(sweeps, tmp_path):
    from smarobot.cosim.results import pyplot
    from smarobot.tools.study import plot_sweep

    plt = pyplot()
    captured = []
    real = plt.close
    plt.close = lambda fig=None: captured.append(fig)
    try:
        plot_sweep(sweeps[0], tmp_path / "s.png")
    finally:
        plt.close = real
    fig = captured[0]
    labels = [ax.get_ylabel() for ax in fig.axes if ax.get_visible()]
    assert labels and all(label.endswith("[mm]") for label in labels)
    fig.canvas.draw()
    top = max(ax.get_tightbbox().y1 for ax in fig.axes)
    assert fig._suptitle.get_window_extent().y0 >= top - 1.0       # the title does not sit on the first row
    real(fig)


# -- the budget: refused at once, before any configuration is made ---------------------------------------------------
BUDGET_CASES = [
    ("grid-of-1e8", ["--param", "controller.tde.B=0.004:0.006:100000000"], "N = 100000000: 100 000 000 configurations"),
    ("grid-of-1e23", ["--param", "controller.tde.B=0.004:0.006:" + "1" + "0" * 23], "1e+23 configurations"),
    ("grid-product", ["--param", "controller.tde.B=0.004:0.006:1000", "--param", "seed=1:100:100"],
     "the grid of controller.tde.B, seed (1000 x 100): 100 000 configurations"),
    ("grid-product-of-three", ["--param", "controller.tde.B=0.004:0.006:30", "--param", "seed=1:30:30",
                               "--param", "dt=0.05,0.1,0.2,0.25,0.5,1.0,2.0,4.0,8.0,12.0,24.0,3.0"],
     "(30 x 30 x 12): 10 800 configurations"),
    ("value-list", ["--param", "seed=" + ",".join(map(str, range(10001)))], "its list of values: 10 001 configurations"),
    ("samples", ["--param", "controller.tde.B=0.004:0.006", "--samples", "100000"], "--samples 100000: 100 000"),
    ("samples-huge", ["--param", "controller.tde.B=0.004:0.006", "--samples", "9" * 30], "configurations, above"),
    ("lowered-limit", ["--param", "controller.tde.B=0.004:0.006:11", "--max-configurations", "10"],
     "11 configurations, above the limit of 10"),
    ("memory", ["--param", "controller.tde.B=0.004:0.006:10", "--max-memory", "0.00001"],
     "above the limit of 1e-05 GiB (--max-memory GIB raises it)"),
    ("max-configurations-zero", ["--param", "seed=1,2", "--max-configurations", "0"], "--max-configurations 0"),
]


@pytest.mark.parametrize("case, args, fragment", BUDGET_CASES, ids=[c[0] for c in BUDGET_CASES])
def test_a_sweep_beyond_its_budget_is_refused_at_once(case, args, fragment, tiny, tmp_path, capsys):
    import time

    from smarobot.tools.cli import main

    start = time.perf_counter()
    status = main(["sweep", str(tiny), *args, "-o", str(tmp_path / "out"), "--quiet"])
    err = capsys.readouterr().err
    assert status == 1 and len(err.splitlines()) == 1 and fragment in err, err
    assert "raises it" in err or "expected an integer" in err, err
    assert time.perf_counter() - start < 10 and not (tmp_path / "out").exists()


def test_claims_beyond_the_budget_are_refused_at_once(tmp_path, capsys):
    from smarobot.tools.cli import main

    assert main(["claims", "--samples", "100000", "-o", str(tmp_path / "c")]) == 1
    err = capsys.readouterr().err
    assert err == "smarobot: error: --samples 100000: 100 000 configurations, above the limit of 10000 " \
                  "(--max-configurations N raises it)\n"
    assert not (tmp_path / "c").exists()
    assert main(["claims", "--samples", "5", "--max-memory", "1e-6", "-o", str(tmp_path / "c")]) == 1
    err = capsys.readouterr().err
    assert "--samples 5: 36 scenario runs need an estimated" in err and "above the limit of 1e-06 GiB" in err
    assert len(err.splitlines()) == 1
