"""The reference simulator on a model with events but no continuous states, against its FMU."""

import numpy as np
import pytest
from fmpy import simulate_fmu

from smarobot.fmu.build import build_fmu
from smarobot.models import Block, Diagram, Memory, Param, When
from smarobot.models.reference import ReferenceSimulator


class Ticker(Block):
    """Counts the instants start + k * period: memories only, the indicator is in time."""

    params = {"period": Param(0.3, "s", "tick period", min=1e-3)}
    outputs = {"n": "1"}
    memories = {"count": Memory(0.0, "1", "ticks so far"), "next": Memory(1.0, "s", "next tick")}

    def output(self, t, x, u, p):
        return {"n": x.count}

    def events(self, t, x, u, p):
        return [When(t - x.next, +1, {"count": x.count + 1, "next": x.next + p.period}, name="tick")]


class TickerDiagram(Diagram):
    """Ticks at 1.0, 1.3, 1.6, ..."""

    ticker = Ticker()
    outputs = {"n": "ticker.n"}


def expected(t):
    return np.where(t >= 1.0, np.floor((t - 1.0) / 0.3 + 1e-9) + 1, 0)


def test_reference_counts_ticks_without_states():
    sim = ReferenceSimulator(TickerDiagram().compile())
    r = sim.simulate(2.95, 0.05)
    off = np.abs(((r["time"] - 1.0) / 0.3) - np.round((r["time"] - 1.0) / 0.3)) > 1e-6   # not at a tick
    np.testing.assert_array_equal(r["n"][off], expected(r["time"][off]))
    assert sim.n_events == 7   # 1.0, 1.3, ..., 2.8


def test_reference_agrees_with_the_fmu(tmp_path):
    model = TickerDiagram().compile()
    fmu = build_fmu(model, tmp_path / "Ticker.fmu")
    res = simulate_fmu(str(fmu), stop_time=2.95, output_interval=0.05)
    ref = ReferenceSimulator(model).simulate(2.95, 0.05)
    np.testing.assert_allclose(res["time"], ref["time"], atol=1e-12)
    np.testing.assert_array_equal(res["n"], ref["n"])
    assert res["n"][-1] == pytest.approx(7)
