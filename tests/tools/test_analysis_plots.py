"""The analysis plots: Bode and Nyquist titled, their legend beside the axes; the stability map's
legend gives Table 3's B_bar as the CLI does (one place), and names the analysed B_bar apart."""

import math

import control as ct
import numpy as np
import pytest

from smarobot.analysis import figures, loops
from smarobot.controllers import TimeDelayController

DT = 0.05


def _loops():
    """The TDE and PI laws of this project around a zero-order-hold double integrator and lag."""
    plant = ct.c2d(ct.tf([1.0], [8.0, 1.0, 0.0]), DT)
    return {c: plant * loops.controller_tf(c, DT) for c in ("tde", "pi")}


@pytest.mark.parametrize("kind", ["bode", "nyquist"])
def test_frequency_plots_have_a_title_and_the_legend_outside_the_axes(kind):
    systems = _loops()
    fig = figures.frequency_figure(kind, systems, DT, "the heating point")
    assert f"dt = {DT:g} s" in fig._suptitle.get_text() and "heating point" in fig._suptitle.get_text()
    legend, = fig.legends
    assert [t.get_text() for t in legend.get_texts()] == list(systems)
    fig.canvas.draw()
    box = legend.get_window_extent()
    for ax in fig.axes:
        assert not box.overlaps(ax.get_window_extent()), ax      # beside every axis, over none


def test_the_stability_map_names_table_3s_B_as_the_cli_does():
    B_table3 = TimeDelayController.printed_gains["B"]
    assert figures.table3_B() == B_table3
    smap = np.random.default_rng(0).integers(0, 2, (10, 3))
    B_used = TimeDelayController.params["B"].value          # the default, not Table 3's
    assert not math.isclose(B_used, B_table3)
    fig = figures.stability_map_figure(smap, np.geomspace(1e-4, 1e-1, 10), (0.02, 0.05, 0.1), B_used)
    texts = [t.get_text() for t in fig.axes[0].get_legend().get_texts()]
    assert texts == [f"Table 3: B = {B_table3:g}", f"this analysis: B = {B_used:g}"]
    lines = {ln.get_label(): ln.get_ydata()[0] for ln in fig.axes[0].get_lines()}
    assert lines == {texts[0]: B_table3, texts[1]: B_used}


def test_the_cli_prints_table_3s_B_from_the_same_place(tmp_path, monkeypatch, capsys):
    """The CLI's summary around a finished analysis (its numbers given here: the analysis itself
    is tests/analysis/test_loops.py's) cites the B_bar the stability map's legend does."""
    import smarobot.analysis.report as report
    from smarobot.tools.cli import main

    done = {"dt": DT, "eq31": {"poles": [-0.5, -0.2]}, "B_max_heating": 0.05, "B_max_heating_filtered": 0.04,
            "tde_B": TimeDelayController.params["B"].value,
            "controllers": {"tde": {"linearisable": False, "note": "given"}}}
    monkeypatch.setattr(report, "analyse", lambda *a, **k: done)
    assert main(["analyse", "-o", str(tmp_path), "--quiet"]) == 0
    out = capsys.readouterr().out
    assert f"Table 3: {figures.table3_B():g})" in out
    assert f"the scenario's B_bar: {TimeDelayController.params['B'].value:g}" in out

