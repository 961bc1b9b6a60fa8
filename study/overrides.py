"""Overrides of a scenario's parsed data, by name: what a sweep's --param and a claims study's
unknowns change, and the budget a study is checked against before any configuration is made.

A configuration is a dict of overrides applied to the scenario's parsed TOML data, then turned
into a Scenario by `cosim.scenario.from_data`. An override's name says where it goes:

    dt | duration | seed                          top-level numbers
    plant.parameters.<variable>                   e.g. plant.parameters.flex.noise_std
    reference.<key>[i][j]                         e.g. reference.value, reference.segments[1][2]
    stiffness.<key>[i][j]                         e.g. stiffness.pulses[0][2], stiffness.initial
    controller.<block>.<parameter>                e.g. controller.tde.B, controller.estimator.stiffness_heat.a1
"""

from __future__ import annotations

import copy
import pickle
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from smarobot.cosim.scenario import from_data, read
from smarobot.models.errors import SmarobotError


class SweepError(SmarobotError, ValueError):
    """A sweep that cannot run: bad --param grammar, an override with no place, an unreachable
    scheduler. The message is one line naming the culprit."""


# -- the budget, checked before any configuration is made -------------------------------------
MAX_CONFIGURATIONS = 10_000          # configurations of a sweep or a claims run (--max-configurations)
MAX_MEMORY_GIB = 4.0                 # estimated memory of the tasks and their results (--max-memory)
TASK_OVERHEAD = 16 * 1024            # bytes per task besides its scenario data: future, overrides, summary
RUN_SIGNALS = 64                     # recorded signals assumed per run when estimating a worker's memory


@dataclass(frozen=True)
class Budget:
    """The limits of a sweep or claims run; the command line's --max-configurations and --max-memory."""
    configurations: int = MAX_CONFIGURATIONS
    memory_gib: float = MAX_MEMORY_GIB

    def count(self, n, what: str) -> None:
        """Refuse `n` configurations above the limit, naming `what` gave them (an option and its value)."""
        if n > self.configurations:
            raise SweepError(f"{what}: {_count(n)} configurations, above the limit of {self.configurations} "
                             f"(--max-configurations N raises it)")

    def memory(self, tasks: int, datas: list, workers: int, what: str) -> float:
        """The estimated memory [bytes] of `tasks` scenario runs over these scenario data: each task's
        pickled data and TASK_OVERHEAD on the client and the scheduler, and on each of `workers` the
        recorded values of one run (RUN_SIGNALS signals over the longest scenario's samples); refused above
        the limit."""

        per_task = max((len(pickle.dumps(d)) for d in datas), default=0) + TASK_OVERHEAD
        samples = max((_samples(d) for d in datas), default=0)
        estimate = 2.0 * tasks * per_task + workers * samples * RUN_SIGNALS * 8.0
        if estimate > self.memory_gib * 2 ** 30:
            raise SweepError(f"{what}: {tasks} scenario runs need an estimated {estimate / 2 ** 30:.3g} GiB "
                             f"({per_task / 1024:.0f} KiB per task, {workers} worker(s)), above the limit of "
                             f"{self.memory_gib:g} GiB (--max-memory GIB raises it)")
        return estimate


def _count(n) -> str:
    return f"{n:,}".replace(",", " ") if n < 10 ** 15 else f"{float(n):.3g}"


def _samples(data: dict) -> float:
    duration, dt = data.get("duration"), data.get("dt")
    try:
        return float(duration) / float(dt) + 1.0 if float(dt) > 0 else 0.0
    except (TypeError, ValueError, OverflowError):
        return 0.0


NAME_GRAMMAR = ("dt, duration, seed, plant.parameters.<variable>, reference.<key>[i], stiffness.<key>[i] or "
                "controller.<block>.<parameter>")

_INDEXED = re.compile(r"^([A-Za-z_][A-Za-z0-9_]*)((?:\[\d+\])*)$")


# -- override names and values ----------------------------------------------------------------

def override_path(name: str) -> tuple:
    """The key path of an override name in the scenario's TOML data, e.g.
    'plant.parameters.flex.noise_std' -> ('plant', 'parameters', 'flex.noise_std'),
    'reference.segments[1][2]' -> ('reference', 'segments', 1, 2)."""
    if name in ("dt", "duration", "seed"):
        return (name,)
    head, _, rest = name.partition(".")
    if head == "plant" and rest.startswith("parameters.") and len(rest) > len("parameters."):
        return ("plant", "parameters", rest[len("parameters."):])
    if head == "controller":
        block, _, param = rest.partition(".")
        if block and param:
            return ("controller", block, param)
    if head in ("reference", "stiffness") and rest:
        m = _INDEXED.match(rest)
        if m:
            return (head, m.group(1), *(int(i) for i in re.findall(r"\[(\d+)\]", m.group(2))))
    raise SweepError(f"override {name!r}: expected {NAME_GRAMMAR}")


def apply_overrides(data: dict, overrides: dict, where: str = "scenario") -> dict:
    """A deep copy of the scenario data with the overrides set (tables created where missing);
    an index past the end of a list is an error naming the override."""
    data = copy.deepcopy(data)
    for name, value in overrides.items():
        path = override_path(name)
        node = data
        for depth, key in enumerate(path[:-1]):
            if isinstance(key, int):
                if not isinstance(node, list) or key >= len(node):
                    size = len(node) if isinstance(node, list) else "no"
                    raise SweepError(f"override {name!r}: {where} has {size} entries at "
                                     f"{_dotted(path[:depth])}, no index {key}")
                node = node[key]
            else:
                if not isinstance(node, dict):
                    raise SweepError(f"override {name!r}: {_dotted(path[:depth])} of {where} is not a table")
                node = node.setdefault(key, {} if not isinstance(path[depth + 1], int) else [])
        last = path[-1]
        if isinstance(last, int):
            if not isinstance(node, list) or last >= len(node):
                size = len(node) if isinstance(node, list) else "no"
                raise SweepError(f"override {name!r}: {where} has {size} entries at {_dotted(path[:-1])}, "
                                 f"no index {last}")
            node[last] = typed(value)
        else:
            if not isinstance(node, dict):
                raise SweepError(f"override {name!r}: {_dotted(path[:-1])} of {where} is not a table")
            node[last] = int(round(value)) if name == "seed" and _integral(value) else typed(value)
    return data


def typed(value):
    return value.item() if isinstance(value, np.generic) else value


def _integral(value) -> bool:
    return isinstance(value, (int, float, np.number)) and not isinstance(value, bool) and float(value).is_integer()


def _dotted(path) -> str:
    out = ""
    for k in path:
        out += f"[{k}]" if isinstance(k, int) else (f".{k}" if out else str(k))
    return out or "the top level"


def check_steps(data: dict, where: str) -> None:
    """The master runs round(duration/dt) steps: refuse a dt that does not divide the duration."""
    dt, duration = data.get("dt"), data.get("duration")
    if isinstance(dt, (int, float)) and isinstance(duration, (int, float)) and dt > 0:
        n = duration / dt
        if abs(n - round(n)) > 1e-6 * max(1.0, n):
            raise SweepError(f"{where}: dt = {dt:g} s does not divide the duration {duration:g} s "
                             f"({n:.4g} steps)")


def read_data(path: str | Path) -> dict:
    """The parsed TOML of a scenario file, read as cosim.scenario.load reads it (the same size,
    encoding and syntax checks, the same one-line errors)."""
    return read(Path(path))[0]


def variant(data: dict, path, overrides: dict):
    """The Scenario of `data` with `overrides` (checked like a scenario file)."""
    where = f"{path} with {describe(overrides)}" if overrides else str(path)
    new = apply_overrides(data, overrides, str(path))
    check_steps(new, where)
    return from_data(new, path)


def describe(overrides: dict) -> str:
    return ", ".join(f"{k}={_fmt(v)}" for k, v in overrides.items())


def _fmt(v) -> str:
    return f"{v:.6g}" if isinstance(v, float) else str(v)
