"""Parameter overrides of a block, checked: what a scenario's [controller.NAME] table, a sweep
and the analysis set on a block before it runs, compiles or is linearised."""

from __future__ import annotations

from .errors import ModelError, SmarobotError, finite, shown


class BlockError(SmarobotError, ValueError):
    """A block that cannot be made with the values given, or cannot run in the co-simulation master
    (states, events, a period off the master's grid); the message names the block and the value."""


def with_params(block, values: dict):
    """A copy of `block` (an instance or a class) with parameters overridden, each value checked:
    a finite number; true/false for a 0/1 flag (a Param with min 0 and max 1); a list of numbers
    for a vector parameter (name_0, name_1, ... declared with vector()). Errors name the block,
    the parameter and what was expected."""
    cls = block if isinstance(block, type) else type(block)
    kind = cls.__name__
    merged = {} if isinstance(block, type) else dict(block.param_values)
    for name, value in values.items():
        decl = cls.params.get(name)
        if decl is None and isinstance(value, (list, tuple)) and f"{name}_0" in cls.params:
            size = 0
            while f"{name}_{size}" in cls.params:
                size += 1
            if len(value) != size:
                raise BlockError(f"{kind}.{name}: expected a list of {size} numbers, got {shown(value)}")
            for i, v in enumerate(value):
                merged[f"{name}_{i}"] = _number(kind, f"{name}[{i}]", v, cls.params[f"{name}_{i}"])
            continue
        if decl is None:
            raise BlockError(f"{kind} has no parameter {name!r} (parameters: {_listing(cls.params)})")
        merged[name] = _number(kind, name, value, decl)
    start = {} if isinstance(block, type) else dict(block.start_values)
    try:
        return cls(start=start, **merged)
    except ModelError as e:                 # a bound of the declaration
        raise BlockError(str(e)) from None


def _number(kind, name, value, decl) -> float:
    flag = decl.min == 0 and decl.max == 1
    if isinstance(value, bool):
        if flag:
            return float(value)
        raise BlockError(f"{kind}.{name}: expected a finite number, got {shown(value)}")
    if not isinstance(value, (int, float)) or not finite(value):
        expected = "true, false, 0 or 1" if flag else "a finite number"
        raise BlockError(f"{kind}.{name}: expected {expected}, got {shown(value)}")
    return float(value)


def _listing(params) -> str:
    """Parameter names with vectors shown once: period, D_e[9], sigma, ..."""
    out, seen = [], set()
    for name in params:
        base, _, index = name.rpartition("_")
        if base and index.isdigit() and f"{base}_0" in params:
            if base not in seen:
                seen.add(base)
                out.append(f"{base}[{sum(1 for n in params if n.rpartition('_')[0] == base)}]")
            continue
        out.append(name)
    return ", ".join(out)
