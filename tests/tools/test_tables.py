"""The run table: columns in line whatever the length of a metric's name or value."""

import math
from types import SimpleNamespace

import pytest

from smarobot.cosim.metrics import MEAS
from smarobot.tools.tables import format_table


def _metric(name, kind, paper):
    return SimpleNamespace(name=name, kind=kind, paper=paper)


@pytest.mark.parametrize("long_name", ["S", "a_very_long_metric_name_for_the_stiffness_of_the_finger_" * 2])
def test_the_columns_stay_in_line_with_a_long_metric_name(long_name):
    metrics = [_metric("rms", "rms_error", {"tde": 0.5}), _metric(long_name, "stiffness_error", {"pi": 12.25}),
               _metric("settle", "settling_time", {"tde": 4.0, "pi": 6.5})]
    values = {"rms": 0.1234, "rms" + MEAS: 0.2, long_name: 1234567.891, "settle": math.inf, "settle" + MEAS: 3.0}
    runs = [SimpleNamespace(controller="tde", metrics=values),
            SimpleNamespace(controller="estimated_force_smc", metrics={**values, "rms": [0.25, 10.5]})]
    sc = SimpleNamespace(name="fig09", title="a title", metrics=metrics)
    lines = format_table(sc, runs)
    table = lines[1:]
    assert len(table) == 1 + 2 + 1 + 2                    # header, rms (x, x_meas), the long one, settle (x, x_meas)
    assert len({len(line) for line in table}) == 1, table     # every row as wide as the header
    bars = {tuple(k for k, c in enumerate(line) if c == "|") for line in table[1:]}
    assert len(bars) == 1 and len(next(iter(bars))) == 2, table    # each controller's "|" in one place
    for head in ("tde (ours | paper)", "estimated_force_smc (ours | paper)"):   # a header ends where its column does
        end = table[0].index(head) + len(head)
        assert all(len(line) >= end for line in table)
    assert any(line.startswith(long_name + " [1e-6 N m2]") for line in table)
    assert "0.25/10.50 | -" in table[1] and "never | 4.00" in table[-2]
