"""Ablations: first-class runs that take one piece of information or imperfection away, so that
the mechanism a claim credits is measured, not assumed (issue 11; docs/controllers.md).

A scenario lists them by name (`ablations = ["frozen_stiffness", "ideal_sensor"]`); the runner
then runs every controller the ablation applies to once more, on a variant of the scenario, under
the name `controller+ablation` (its CSV, JSON and plot line carry that name; the paper has no
number for it).

  frozen_stiffness  the estimated-force controller's stiffness estimate held at its value at rest:
                    the controller-side SMA-3 model never sees the commanded current (its input
                    is wired to a signal nothing produces, so it keeps its start value 0 A), so
                    S_b_est stays at S_b,min. Applies where an open-loop estimator feeds S_b_est.
  ideal_sensor      the flex sensor without noise, drift or ADC quantisation (the driver's PWM
                    steps stay: they are the actuator's, not the sensor's).
  no_mismatch       the estimators as twins of the plant: the controller-side SMA-3 model with
                    the plant's own parameters (controller.estimator.mismatch = 0) and R3 measured
                    without noise, so self-sensing is fitted and run on the exact R3.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

FROZEN_SIGNAL = "i_sma3_frozen"       # produced by nothing: an FMU input wired to it keeps its start value


@dataclass(frozen=True)
class Ablation:
    name: str
    plant: dict = field(default_factory=dict)          # plant start values
    estimator: dict = field(default_factory=dict)      # [controller.estimator] values
    wiring: dict = field(default_factory=dict)         # block -> {port: signal}
    needs_estimator: bool = False                      # only where an open-loop estimator feeds the controller
    needs_stiffness: bool = False                      # only where an estimator or self-sensing exists


ABLATIONS = {a.name: a for a in (
    Ablation("frozen_stiffness", wiring={"estimator": {"i_sma3": FROZEN_SIGNAL}}, needs_estimator=True),
    Ablation("ideal_sensor", plant={"flex.noise_std": 0.0, "flex.drift_std": 0.0, "flex.adc_bits": 0.0}),
    Ablation("no_mismatch", plant={"r3_meter.noise_std": 0.0}, estimator={"mismatch": 0.0}, needs_stiffness=True),
)}


def applies(ablation: Ablation, reads_estimate: bool, closed_loop: bool) -> bool:
    """Whether the ablation changes anything for a controller (reads_estimate: it reads S_b_est)."""
    if ablation.needs_estimator:
        return reads_estimate and not closed_loop
    if ablation.needs_stiffness:
        return reads_estimate
    return True


def variant(sc, controller: str, ablation: Ablation):
    """The scenario `sc` for `controller` alone with `ablation` applied."""
    wiring = {block: dict(ports) for block, ports in sc.wiring.items()}
    for block, ports in ablation.wiring.items():
        wiring.setdefault(block, {}).update(ports)
    params = {k: dict(v) for k, v in sc.controller_parameters.items()}
    if ablation.estimator:
        params["estimator"] = {**params.get("estimator", {}), **ablation.estimator}
    plant = dataclasses.replace(sc.plant, parameters={**sc.plant.parameters, **ablation.plant})
    return sc.replace(controllers=(controller,), plant=plant, controller_parameters=params, wiring=wiring,
                      ablations=())
