"""Drive an FMU with libcosim (libcosimpy), the second, independent FMI importer."""

import numpy as np
from libcosimpy.CosimExecution import CosimExecution
from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
from libcosimpy.CosimManipulator import CosimManipulator
from libcosimpy.CosimObserver import CosimObserver
from libcosimpy.CosimSlave import CosimLocalSlave

NS = 1_000_000_000     # libcosim's time unit is the integer nanosecond


def run_libcosim(path, stop_time: float, step: float, names, start: dict | None = None,
                 inputs: dict | None = None) -> dict:
    """Step the FMU with libcosim; record `names` at every communication point."""
    log_output_level(CosimLogLevel.ERROR)
    ex = CosimExecution.from_step_size(step_size=int(round(step * NS)))
    idx = ex.add_local_slave(CosimLocalSlave(fmu_path=str(path), instance_name="plant"))
    vr = {v.name.decode(): v.reference for v in ex.slave_variables(slave_index=idx)}
    obs = CosimObserver.create_last_value()
    ex.add_observer(observer=obs)
    man = CosimManipulator.create_override()
    ex.add_manipulator(manipulator=man)
    for name, value in (start or {}).items():
        ex.real_initial_value(slave_index=idx, variable_reference=vr[name], value=float(value))
    refs = [vr[n] for n in names]
    n = int(round(stop_time / step))
    rec = np.empty((n, len(names)))
    for k in range(n):
        for name, f in (inputs or {}).items():
            value = f(k * step) if callable(f) else f
            man.slave_real_values(slave_index=idx, variable_references=[vr[name]], values=[float(value)])
        assert ex.step(step_count=1)
        rec[k] = obs.last_real_values(slave_index=idx, variable_references=refs)
    return {"time": step * np.arange(1, n + 1), **{name: rec[:, j] for j, name in enumerate(names)}}
