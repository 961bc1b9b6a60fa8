"""The quantities the paper does not give, drawn per configuration of a claims study, and the
overrides each draw makes to a study's scenario data (docs/claims.md, "The unknowns")."""

from __future__ import annotations

import re
from dataclasses import dataclass

import numpy as np
from fmpy import read_model_description

from smarobot.cosim.cache import fmu_for

from .claims import ClaimsError

# -- the unknowns the paper does not give ----------------------------------------------------

@dataclass(frozen=True)
class Unknown:
    """A quantity the paper does not give, drawn per configuration: uniformly from [low, high] or
    among `choices`. `mode`: "set" the targets to the draw, "offset" them from their nominal
    (FMU start) value, "scale" their nominal value, or "reference" (the studies' reference levels)."""
    name: str
    unit: str
    low: float = 0.0
    high: float = 0.0
    choices: tuple = ()
    mode: str = "set"
    targets: tuple = ()
    why: str = ""

    @property
    def range_text(self) -> str:
        if self.choices:
            return ", ".join(f"{c:g}" for c in self.choices)
        return f"{self.low:g} to {self.high:g}"


_SMA2 = "Flexinol LT datasheet temperatures are given to +-3 K; M_s/M_f are calibrated (docs/model.md)"
UNKNOWNS = (
    Unknown("step height", "mm", 30.0, 60.0, mode="reference",
            why="Figs 9, 13: not given; the working range (x_max 69 mm) away from both ends"),
    Unknown("square high level", "mm", 50.0, 62.0, mode="reference", why="Fig. 7: not given"),
    Unknown("square low level", "mm", 25.0, 40.0, mode="reference", why="Fig. 7: not given"),
    Unknown("sine offset", "mm", 40.0, 48.0, mode="reference",
            why="Figs 8, 15: not given (Fig. 10's 45 mm is printed); offset + amplitude <= 64 mm"),
    Unknown("sine amplitude", "mm", 10.0, 16.0, mode="reference", why="Figs 8, 15: not given (Fig. 10's is 15 mm)"),
    Unknown("sensor noise", "V", 0.0, 2e-3, targets=("plant.parameters.flex.noise_std",),
            why="not given; up to 2 mV rms, about 0.4 mm of position at mid-range"),
    Unknown("ADC resolution", "bit", choices=(10, 11, 12, 13, 14), targets=("plant.parameters.flex.adc_bits",),
            why="the microcontroller's ADC is not named: 10 bits (Arduino) to 14"),
    Unknown("sample time", "s", choices=(0.02, 0.025, 0.04, 0.05, 0.08, 0.1), targets=("dt",),
            why="not given; each divides every study's duration and event time"),
    Unknown("ambient temperature", "degC", 18.0, 30.0, targets=("plant.parameters.ambient.T_amb",),
            why="Table 2 gives 25 degC for the model; a laboratory's range (the estimator keeps 25)"),
    Unknown("SMA-2 A_s shift", "K", -3.0, 3.0, mode="offset", targets=("plant.parameters.tendon_phase.A_s",),
            why=_SMA2),
    Unknown("SMA-2 A_f shift", "K", -3.0, 3.0, mode="offset", targets=("plant.parameters.tendon_phase.A_f",),
            why=_SMA2),
    Unknown("SMA-2 M_s shift", "K", -3.0, 3.0, mode="offset", targets=("plant.parameters.tendon_phase.M_s",),
            why=_SMA2),
    Unknown("SMA-2 M_f shift", "K", -3.0, 3.0, mode="offset", targets=("plant.parameters.tendon_phase.M_f",),
            why=_SMA2),
    Unknown("estimator convection factor", "1", 0.8, 1.2, mode="scale",
            targets=("controller.estimator.stiffness_heat.a1", "controller.estimator.stiffness_heat.a3",
                     "controller.estimator.stiffness_heat.a4"),
            why="the controller's SMA-3 model (Table 2 a1, a3, a4) against the plant's: +-20 %, a typical spread "
                "of free-convection correlations"),
    Unknown("estimator transformation shift", "K", -2.0, 2.0, mode="offset",
            targets=("controller.estimator.stiffness_phase.A_s", "controller.estimator.stiffness_phase.A_f",
                     "controller.estimator.stiffness_phase.M_s", "controller.estimator.stiffness_phase.M_f"),
            why="the controller's SMA-3 transformation temperatures against the plant's (Table 1), one common shift"),
    Unknown("noise seed", "1", 1.0, 2.0 ** 31 - 1, mode="seed", targets=("seed",),
            why="each configuration its own sensor-noise realisation"),
)


def draw(n: int, seed: int, unknowns: tuple = UNKNOWNS) -> list:
    """n configurations, drawn up front from numpy.random.default_rng(seed) in configuration order
    (the first k of a sample of n are the sample of k)."""
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n):
        config = {}
        for u in unknowns:
            if u.mode == "seed":
                config[u.name] = int(rng.integers(int(u.low), int(u.high)))
            elif u.choices:
                config[u.name] = u.choices[int(rng.integers(len(u.choices)))]
            else:
                config[u.name] = float(rng.uniform(u.low, u.high))
        out.append(config)
    return out


def nominal_values(unknowns: tuple = UNKNOWNS) -> dict:
    """The FMU start values the "offset" and "scale" unknowns move, by override name; an unknown
    whose variable the FMUs lack is an error naming it."""
    starts = {}
    for prefix, fmu in (("plant.parameters.", "SoftRobot"), ("controller.estimator.", "StiffnessModel")):
        md = read_model_description(str(fmu_for(fmu, "smarobot claims")))
        starts[prefix] = ({v.name: v.start for v in md.modelVariables}, fmu)
    out = {}
    for u in unknowns:
        for target in u.targets:
            for prefix, (names, fmu) in starts.items():
                if target.startswith(prefix):
                    var = target[len(prefix):]
                    if var not in names:
                        raise ClaimsError(f"unknown {u.name!r}: the {fmu} FMU has no variable {var!r} "
                                          f"(the unknowns are listed in docs/claims.md)")
                    if u.mode in ("offset", "scale"):
                        out[target] = float(names[var])
    return out


_SINE_EXPR = re.compile(r"^\s*[-+0-9.eE]+\s*\+\s*[-+0-9.eE]+\s*\*\s*(sin\(.*\))\s*$")


def _reference_overrides(ref: dict, config: dict) -> dict:
    kind = ref.get("kind")
    if kind == "step" and "step height" in config:
        return {"reference.value": config["step height"]}
    if kind == "square" and "square high level" in config:
        levels = [s[2] for s in ref["segments"]]
        top = max(levels)
        return {f"reference.segments[{i}][2]": config["square high level" if lv == top else "square low level"]
                for i, lv in enumerate(levels)}
    if kind == "sine" and "sine offset" in config:
        o, a = config["sine offset"], config["sine amplitude"]
        out = {"reference.initial": o}
        for i in range(len(ref["segments"])):
            out[f"reference.segments[{i}][2]"], out[f"reference.segments[{i}][3]"] = o, a
        return out
    if kind == "expr" and "sine offset" in config:
        m = _SINE_EXPR.match(ref.get("expr", ""))
        if m:       # Fig. 10's printed 45 + 15 sin(...): its offset and amplitude as the sines'
            o, a = config["sine offset"], config["sine amplitude"]
            return {"reference.expr": f"{o:.6g} + {a:.6g}*{m.group(1)}", "reference.initial": o}
    return {}


def overrides(data: dict, config: dict, nominal: dict, unknowns: tuple = UNKNOWNS) -> dict:
    """The overrides of one configuration for one study (its scenario data)."""
    out = {}
    for u in unknowns:
        if u.name not in config:
            continue
        v = config[u.name]
        if u.mode == "reference":
            continue
        for target in u.targets:
            out[target] = nominal[target] + v if u.mode == "offset" else nominal[target] * v if u.mode == "scale" else v
    out.update(_reference_overrides(data.get("reference", {}), config))
    return out
