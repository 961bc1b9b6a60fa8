"""The Python reference simulator of a FlatModel: the oracle the FMU is tested against.

It integrates with SciPy's DOP853 (an 8th-order method, independent of the FMU's
Dormand-Prince 5(4)) and applies the same event semantics as the generated FMU:

* every event indicator z has a stored relation z > 0 that changes only at events;
* after each accepted step the relations are compared with the indicators at the
  quarter points and the end of the step (the FMU checks the end and, where a bounce is
  predicted, inside the step; an oracle can afford more checks); the earliest crossing is
  located on the dense output, the state is taken just past it,
  and the updates of the indicators that crossed in their direction fire with pre()
  values; indicators are evaluated again until no relation changes (event iteration);
* there is no hysteresis band after an event: the FMU's band is a numerical device of the
  size of its tolerance (docs/fmu.md), and the oracle runs at tight tolerances;
* inputs are held constant over a step (zero-order hold), and an input change is
  handled as an event at the start of the next step;
* sampled blocks tick at offset + k period: the integration stops exactly there, pending
  state events are handled, then every clock due at that instant takes its sample (all
  updates from pre() values, assigned at once), then the event iteration runs again.
  A sample instant within 1e-9 (relative) of the end of a step is taken at the end of
  that step, so a recorded point shows the values just after its samples.

The interface mirrors a co-simulation slave (`set`, `get`, `step`) so the benchmark
and the tests can drive the reference and the FMU the same way.
"""

from __future__ import annotations

import math

import numpy as np
import sympy as sp
from scipy.integrate import DOP853

from .flat import FlatModel
from .functions import python_namespace
from .errors import SmarobotError

MAX_EVENT_ITERATIONS = 100
MAX_STEPS_PER_CALL = 100_000
SAMPLES = 4          # relations are checked at the quarter points of every step
SAMPLE_TOL = 1e-9    # relative: a sample instant this close to a stop is taken there, as in the FMU


class SimulationError(SmarobotError, RuntimeError):
    """The reference simulation cannot continue; the message says where and why."""


def _lambdify(args, exprs):
    return sp.lambdify(args, list(exprs), modules=[python_namespace(), "math"], cse=True)


def locate_crossing(g, a, b, ga, gb, crossed, tol):
    """Smallest t in (a, b] where crossed(g(t)) holds, by the Illinois method.

    crossed(ga) is false and crossed(gb) true; returns the right end of the final bracket,
    so the indicator has already changed side at the returned time.
    """
    side = 0
    for _ in range(200):
        if b - a <= tol:
            break
        tm = a - ga * (b - a) / (gb - ga) if gb != ga else 0.5 * (a + b)
        if not (a < tm < b):
            tm = 0.5 * (a + b)
        gm = g(tm)
        if crossed(gm):
            b, gb = tm, gm
            if side == +1:
                ga *= 0.5
            side = +1
        else:
            a, ga = tm, gm
            if side == -1:
                gb *= 0.5
            side = -1
    return b


def _sample_tol(t: float) -> float:
    return SAMPLE_TOL * max(1.0, abs(t))


class ReferenceSimulator:
    """Simulate a FlatModel in Python with FMU-equivalent semantics."""

    def __init__(self, model: FlatModel, rtol: float = 1e-9, atol: float = 1e-12, max_step: float = math.inf):
        self.model, self.rtol, self.atol, self.max_step = model, rtol, atol, max_step
        t = model.time
        syms = [[v.symbol for v in g] for g in (model.states, model.inputs, model.params, model.memories)]
        args = [t, *syms]
        self._f = _lambdify(args, model.derivatives())
        self._z = _lambdify(args, [e.indicator for e in model.events])
        computed = model.outputs + model.locals
        self._y = _lambdify(args, [v.expr for v in computed])
        self._updates = [(list(e.updates), _lambdify(args, e.updates.values())) for e in model.events]
        self._computed = {v.name: k for k, v in enumerate(computed)}
        self._clock_timing = _lambdify(args, [e for c in model.clocks for e in (c.period, c.offset)])
        self._samples = [(list(c.updates), _lambdify(args, c.updates.values())) for c in model.clocks]
        self._slot = {}
        for group, vars_ in zip(("x", "u", "p", "m"), (model.states, model.inputs, model.params, model.memories)):
            for k, v in enumerate(vars_):
                self._slot[v.name] = (group, k)
        self.reset()

    # -- values ---------------------------------------------------------------------
    def reset(self, start_time: float = 0.0):
        m = self.model
        self.t = float(start_time)
        self.x = np.array([v.start for v in m.states], dtype=float)
        self.u = [float(v.start) for v in m.inputs]
        self.p = [float(v.start) for v in m.params]
        self.m = [float(v.start) for v in m.memories]
        self.cond = None
        self.n_events = 0
        self.n_sample_instants = 0

    def set(self, name: str, value: float):
        group, k = self._where(name)
        value = float(value)
        if group == "x":
            self.x[k] = value
        else:
            getattr(self, group)[k] = value

    def get(self, name: str) -> float:
        if name == "time":
            return self.t
        if name in self._computed:
            return self._y(*self._args())[self._computed[name]]
        group, k = self._where(name)
        return float(getattr(self, group)[k])

    def _where(self, name):
        try:
            return self._slot[name]
        except KeyError:
            raise KeyError(f"model {self.model.name!r} has no settable variable {name!r}") from None

    def _args(self, t=None, x=None):
        return (self.t if t is None else t, self.x if x is None else x, self.u, self.p, self.m)

    # -- events ---------------------------------------------------------------------
    def initialize(self):
        """Fix the relations of all indicators at the start values (no state event fires),
        then take the samples due at the start time and handle the events they cause."""
        self.cond = [z > 0 for z in self._z(*self._args())]
        if self.model.clocks:
            self._start_clocks()
            self._instant()

    # -- sampled blocks (time events) --------------------------------------------------------
    def _start_clocks(self):
        """Check the periods and set each counter to the first sample at or after the start."""
        timing = self._clock_timing(*self._args())
        self._periods, self._offsets = timing[0::2], timing[1::2]
        for c, period, offset in zip(self.model.clocks, self._periods, self._offsets):
            if not (math.isfinite(period) and period > 0) or not math.isfinite(offset):
                raise SimulationError(f"{self.model.name}: sampled block {c.name!r}: period {period} and offset "
                                      f"{offset} must be finite and the period positive")
            first = math.ceil((self.t - _sample_tol(self.t) - offset) / period)
            self.set(c.counter, max(0, first))

    def _sample_time(self, j) -> float:
        """The instant of clock j's next sample, from its counter: offset + k period."""
        return self._offsets[j] + self.get(self.model.clocks[j].counter) * self._periods[j]

    def next_sample_time(self) -> float:
        """The earliest next sample instant of all clocks (inf without sampled blocks)."""
        return min((self._sample_time(j) for j in range(len(self.model.clocks))), default=math.inf)

    def _instant(self):
        """At the current time: pending state events, then the samples due now, all at
        once from pre() values, then the state events the samples cause."""
        self._event_iteration()
        due = [j for j in range(len(self.model.clocks)) if self._sample_time(j) <= self.t + _sample_tol(self.t)]
        if not due:
            return
        pre = self._args()
        results = [(self._samples[j][0], self._samples[j][1](*pre)) for j in due]
        for names, values in results:
            for name, value in zip(names, values):
                self.set(name, value)
        self.n_sample_instants += 1
        self._event_iteration()

    def _event_iteration(self):
        for _ in range(MAX_EVENT_ITERATIONS):
            fired = []
            for i, z in enumerate(self._z(*self._args())):
                new = z > 0
                if new != self.cond[i]:
                    if self.model.events[i].direction in (0, 1 if new else -1):
                        fired.append(i)
                    self.cond[i] = new
            if not fired:
                return
            self.n_events += 1
            pre = self._args()
            results = [(self._updates[i][0], self._updates[i][1](*pre)) for i in fired]
            for names, values in results:
                for name, value in zip(names, values):
                    self.set(name, value)
        raise SimulationError(f"{self.model.name}: event iteration did not converge at t={self.t}")

    # -- integration --------------------------------------------------------------------
    def step(self, h: float):
        """Advance by h with inputs held; events inside the step are located and handled."""
        if self.cond is None:
            self.initialize()
        if not h > 0:
            raise SimulationError(f"step size must be positive, got {h}")
        t_end = self.t + h
        self._instant()
        while True:       # one stretch per sample instant inside the step
            t_stop = min(self.next_sample_time() if self.model.clocks else math.inf, t_end)
            if t_stop > t_end - _sample_tol(t_end):
                t_stop = t_end
            while self.t < t_stop:
                if not self._integrate_until_event(t_stop):
                    break
            self.t = t_stop
            if self.model.clocks:
                self._instant()
            if t_stop == t_end:
                break

    def _integrate_until_event(self, t_end) -> bool:
        """Integrate towards t_end; return True if stopped at an event before t_end."""
        u, p, m = self.u, self.p, self.m
        nx = len(self.x)
        solver = None        # a model without continuous states only has events in time
        if nx:
            solver = DOP853(lambda t, x: self._f(t, x, u, p, m), self.t, self.x, t_end,
                            rtol=self.rtol, atol=self.atol, max_step=self.max_step)
        for _ in range(MAX_STEPS_PER_CALL):
            if nx:
                t0 = solver.t
                msg = solver.step()
                if solver.status == "failed":
                    raise SimulationError(f"{self.model.name}: integration failed at t={solver.t}: {msg}")
                t1, x1 = solver.t, solver.y
            else:
                t0, t1, x1 = self.t, t_end, self.x
            window = self._changed_window(t0, t1, x1, solver) if self.model.events else None
            if window:
                ta, tb, changed, dense = window
                te = min(self._crossing(i, ta, tb, dense) for i in changed)
                self.t, self.x = te, np.array(dense(te), dtype=float)
                self._event_iteration()
                return te < t_end
            self.t, self.x = t1, np.array(x1, dtype=float)
            if t1 >= t_end:
                return False
        raise SimulationError(f"{self.model.name}: more than {MAX_STEPS_PER_CALL} steps in one step at "
                              f"t={self.t} (a discontinuous right-hand side without an event?)")

    def _changed_window(self, t0, t1, x1, solver):
        """The first quarter of the step in which a relation changed."""
        u, p, m = self.u, self.p, self.m
        dense = solver.dense_output() if solver is not None else (lambda t: self.x)
        ta = t0
        for j in range(1, SAMPLES + 1):
            tb = t1 if j == SAMPLES else t0 + (t1 - t0) * j / SAMPLES
            z = self._z(tb, x1 if j == SAMPLES else dense(tb), u, p, m)
            changed = [i for i, zi in enumerate(z) if (zi > 0) != self.cond[i]]
            if changed:
                return ta, tb, changed, dense
            ta = tb
        return None

    def _crossing(self, i, t0, t1, dense):
        u, p, m = self.u, self.p, self.m
        cond = self.cond[i]

        def g(t):
            return self._z(t, dense(t), u, p, m)[i]

        return locate_crossing(g, t0, t1, g(t0), g(t1), lambda z: (z > 0) != cond,
                               1e-13 * max(1.0, abs(t1)))

    def simulate(self, stop_time: float, step: float, inputs: dict | None = None,
                 start_time: float = 0.0) -> dict:
        """Run from start_time to stop_time; inputs maps names to constants or f(t).

        Returns {"time": array, name: array} for every variable of the model.
        """
        self.reset(start_time)
        inputs = inputs or {}
        n = int(round((stop_time - start_time) / step))
        names = [v.name for v in self.model.variables() if v.kind != "parameter"]
        rec = {k: np.empty(n + 1) for k in ["time", *names]}

        def apply(t):
            for name, f in inputs.items():
                self.set(name, f(t) if callable(f) else f)

        def record(k):
            rec["time"][k] = self.t
            y = self._y(*self._args())
            for name in names:
                j = self._computed.get(name)
                rec[name][k] = y[j] if j is not None else self.get(name)

        apply(start_time)
        self.initialize()
        record(0)
        for k in range(1, n + 1):       # as in co-simulation: u(t_k) is held over [t_k, t_k+1]
            self.step(start_time + k * step - self.t)
            record(k)
            apply(self.t)
        return rec
