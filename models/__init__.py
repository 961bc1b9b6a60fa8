"""The plant as causal blocks: the block language and the models written in it.

Knows nothing of FMI or fmpy; `smarobot.fmu` turns a compiled Diagram into an FMU.
The names below are imported on first use, so `smarobot.models.errors` loads without SymPy.
"""

from importlib import import_module

_WHERE = {"Block": "block", "Memory": "block", "Param": "block", "Port": "block", "State": "block",
          "When": "block", "RISING": "block", "FALLING": "block", "EITHER": "block",
          "ModelError": "errors", "SmarobotError": "errors",
          "Diagram": "diagram", "Clock": "flat", "Event": "flat", "FlatModel": "flat", "Variable": "flat",
          "SampledBlock": "sampled", "vector": "sampled", "elements": "sampled", "assign": "sampled",
          "clip": "sampled", "sat": "sampled"}

__all__ = sorted(_WHERE)


def __getattr__(name):
    if name not in _WHERE:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(import_module(f".{_WHERE[name]}", __name__), name)
    globals()[name] = value
    return value
