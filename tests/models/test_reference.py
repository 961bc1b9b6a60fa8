"""The reference simulator against closed-form solutions: the oracle is checked first."""

import math

import numpy as np
import pytest
from support.models import ChatterDiagram

from smarobot.models.examples import BouncingBall, FirstOrderLag, Thermostat
from smarobot.models.reference import ReferenceSimulator, SimulationError


def test_first_order_lag_step_response():
    r = ReferenceSimulator(FirstOrderLag().compile()).simulate(3.0, 0.01, inputs={"u": 1.5})
    exact = 2.0 * 1.5 * (1 - np.exp(-r["time"] / 0.5))
    assert np.max(np.abs(r["y"] - exact)) < 1e-8
    assert r["gain.y"][-1] == pytest.approx(3.0)


def test_bouncing_ball_bounce_times_and_final_state():
    g, e, h0 = 9.81, 0.7, 1.0
    sim = ReferenceSimulator(BouncingBall().compile(), rtol=1e-11, atol=1e-12)
    r = sim.simulate(2.0, 0.01)
    t1 = math.sqrt(2 * h0 / g)
    v, t = g * t1, t1
    bounces = [t1]
    while True:
        v *= e
        if t + 2 * v / g > 2.0:
            break
        t += 2 * v / g
        bounces.append(t)
    assert sim.n_events == len(bounces) == 4
    dt = 2.0 - bounces[-1]
    assert r["h"][-1] == pytest.approx(v * dt - 0.5 * g * dt**2, abs=1e-9)
    assert r["v"][-1] == pytest.approx(v - g * dt, abs=1e-9)


def test_thermostat_switching_times():
    m = Thermostat().compile()
    r = ReferenceSimulator(m, rtol=1e-11, atol=1e-12).simulate(60.0, 0.01)
    T_inf_on, T_inf_off, tau = 5 + 300 / 10, 5.0, 1000 / 10
    t_off = tau * math.log((T_inf_on - 15) / (T_inf_on - 21))
    t_on = t_off + tau * math.log((21 - T_inf_off) / (19 - T_inf_off))
    heating = r["room.heating"]
    off_idx = np.argmax(heating < 0.5)
    on_idx = off_idx + np.argmax(heating[off_idx:] > 0.5)
    assert r["time"][off_idx - 1] < t_off <= r["time"][off_idx]
    assert r["time"][on_idx - 1] < t_on <= r["time"][on_idx]
    k = int(round(t_on / 0.01)) + 50     # 0.5 s after switching on, from the closed form
    ts = r["time"][k] - t_on
    assert r["T"][k] == pytest.approx(T_inf_on - (T_inf_on - 19) * math.exp(-ts / tau), abs=1e-8)


def test_input_change_is_an_event_at_the_step_start():
    """A jump of the ambient temperature changes the slope from the step it is applied in."""
    m = Thermostat().compile()
    r = ReferenceSimulator(m).simulate(1.0, 0.5, inputs={"T_amb": lambda t: 5.0 if t < 0.5 else 45.0})
    slope_before = (300 - 10 * (15 - 5)) / 1000
    assert r["T"][1] == pytest.approx(15 + slope_before * 0.5, rel=1e-4)
    assert r["T"][2] - r["T"][1] > 0.5 * (300 - 10 * (15.1 - 45)) / 1000 * 0.99


def test_chattering_events_are_reported():
    sim = ReferenceSimulator(ChatterDiagram().compile())
    with pytest.raises(SimulationError, match="event iteration did not converge at t=1.0"):
        sim.simulate(2.0, 0.1)
