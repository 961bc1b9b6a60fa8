"""The figures: Fig. 9's error panel scaled to the errors in the metric windows, not the first step's."""

import numpy as np
import pytest

from smarobot.cosim.metrics import error
from smarobot.cosim.runner import run_scenario
from smarobot.cosim.scenario import load
from smarobot.tools.plots import ERROR_MARGIN, error_range, runs_figure

STEP = """title = "a step, then small errors"
duration = 30.0
dt = 0.05
controllers = ["tde"]
[reference]
kind = "step"
at = 1.0
value = 20.0
[[metrics]]
kind = "max_min_error"
window = [20, 30]
"""


def test_error_range_covers_the_windows_and_counts_what_it_clips():
    t = np.arange(0.0, 10.0, 0.5)                       # 20 samples
    e = np.where(t < 2.0, -40.0, 0.3 * np.sin(t))       # a transient of 4 samples, then small errors
    half, clipped = error_range(t, [e, 2 * e], [(5.0, 10.0)])
    inside = t >= 5.0
    assert half == pytest.approx(ERROR_MARGIN * np.max(np.abs(2 * e[inside])))
    assert clipped == pytest.approx((4 + 4) / 40)
    assert error_range(t, [e], []) == (None, 0.0)        # no window: the full range
    assert error_range(t, [np.sin(t)], [(0.0, 10.0)]) == (None, 0.0)    # nothing to hide: the full range


def test_the_scenario_figure_scales_its_error_panel_to_the_metric_windows(tmp_path):
    path = tmp_path / "step.toml"
    path.write_text(STEP)
    sc = load(path)
    runs = run_scenario(sc, progress=False)
    fig = runs_figure(sc, runs)
    panel = next(a for a in fig.axes if a.get_ylabel() == "x - x_d [mm]")
    e, t = error(runs[0].result), runs[0].result.time
    window = np.max(np.abs(e[(t >= 20) & (t <= 30)]))
    assert panel.get_ylim() == pytest.approx((-ERROR_MARGIN * window, ERROR_MARGIN * window))
    assert np.max(np.abs(e)) > 10 * window                # the step's transient, clipped
    assert any("beyond +-" in text.get_text() for text in panel.texts)
