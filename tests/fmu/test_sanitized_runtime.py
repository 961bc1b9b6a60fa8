"""No undefined behaviour for any value the declared ranges allow (issue 8 item 6): an FMU
that uses the seeded noise (its double -> integer reduction was a cast of an out-of-range
double, UB) is compiled with -fsanitize=undefined,float-cast-overflow -fno-sanitize-recover
and driven through the bad-value cases in a child process; any sanitizer report aborts it.
The noise it returns is also the Python twin's, far beyond the int64 range."""

import json
import math
import shutil
import subprocess
import sys
import textwrap

import pytest
import sympy as sp

from smarobot.fmu.build import build_fmu
from smarobot.models import Block, Diagram, Param, State, When
from smarobot.models.functions import gauss_noise

SANITIZE = ["-fsanitize=undefined,float-cast-overflow", "-fno-sanitize-recover=all", "-g"]


class Noisy(Block):
    """Held white noise into a lag, and an event on the lag: noise, solver and events in one."""

    params = {"rate": Param(1000.0, "Hz", "noise sample rate", min=1e-3),
              "seed": Param(1.0, "1", "noise seed", min=0.0, max=4294967295.0)}
    outputs = {"w": "1"}
    states = {"x": State(0.0, "1", "lagged noise")}

    def deriv(self, t, x, u, p):
        return {"x": gauss_noise(p.seed, sp.floor(t * p.rate)) - x.x}

    def output(self, t, x, u, p):
        return {"w": gauss_noise(p.seed, sp.floor(t * p.rate))}

    def events(self, t, x, u, p):
        return [When(x.x, 0, {}, name="sign")]


class NoisyDiagram(Diagram):
    """Seeded noise through a lag."""

    n = Noisy()
    outputs = {"w": "n.w"}


CASES = [  # start values, start time, communication step, steps, does the step succeed
    ({"n.rate": 1e300}, 0.0, 0.5, 4, True),              # t * rate far beyond 2^63
    ({"n.rate": 1e300, "n.seed": 4294967295.0}, 0.0, 0.5, 2, True),
    ({}, -1e17, 1.0, 1, False),                          # k = -1e20, beyond int64; a step below the resolution
    ({}, -1e308, 1e300, 1, False),                       # t * rate overflows to -inf
    ({"n.rate": 1e-3}, -1e308, 1e300, 1, False),         # k = -1e305: the fmod path
    ({}, 0.0, 1e308, 1, False),                          # absurd step: fails fast, no UB in the budget
    ({"solver.max_step": 1e-13}, 0.0, 0.05, 1, False),   # impossible step limit
    ({"solver.rtol": 1e-2, "solver.atol": 1e-6}, 0.0, 0.05, 20, True),
]

CHILD = textwrap.dedent("""
    import json, sys
    sys.path.insert(0, {support!r})
    from support.fmi import Instance
    from fmpy.fmi1 import FMICallException
    path, cases = sys.argv[1], json.loads(sys.argv[2])
    out = []
    for start, t0, h, n, _ in cases:
        inst = Instance(path, "cs").initialize(start=start, start_time=t0)
        ok, t, w = True, t0, [(t0, inst.get("w"))]
        for _ in range(n):
            try:
                inst.fmu.doStep(t, h)
            except FMICallException:
                ok = False
                break
            t = t + h
            w.append((t, inst.get("w")))
        out.append([ok, w, inst.last_error()])
        inst.free()
    print(json.dumps(out))
""")


@pytest.mark.skipif(not shutil.which("cc"), reason="needs a C compiler")
def test_the_runtime_is_free_of_undefined_behaviour(tmp_path):
    from pathlib import Path

    path = build_fmu(NoisyDiagram(), tmp_path / "Noisy.fmu", extra_flags=SANITIZE)
    support = str(Path(__file__).parent.parent)
    res = subprocess.run([sys.executable, "-c", CHILD.format(support=support), str(path), json.dumps(CASES)],
                         capture_output=True, text=True, timeout=300)
    assert "runtime error" not in res.stderr, res.stderr[-2000:]
    assert res.returncode == 0, res.stderr[-2000:]
    results = json.loads(res.stdout)
    assert len(results) == len(CASES)
    for (start, t0, h, n, succeeds), (ok, w, error) in zip(CASES, results):
        assert ok == succeeds, (start, t0, h, error)
        assert ok or error.startswith("fmi2DoStep: ")
        rate, seed = start.get("n.rate", 1000.0), start.get("n.seed", 1.0)
        for t, value in w:
            k = math.floor(t * rate) if math.isfinite(t * rate) else None
            if k is not None:            # the twin raises for an infinite k; the C side returns a number
                assert value == gauss_noise.python(seed, k), (t, rate)
            assert math.isfinite(value)


# --- FMU state handles under AddressSanitizer and UBSan: every hostile handle is fmi2Error, nothing read ---------
ASAN = ["-fsanitize=address,undefined", "-fno-sanitize-recover=all", "-fno-omit-frame-pointer", "-g"]

STATE_CHILD = textwrap.dedent("""
    import ctypes, json, math, struct, sys
    sys.path.insert(0, {support!r})
    from support.fmi import Instance
    from fmpy.fmi1 import FMICallException
    own_path, other_path = sys.argv[1], sys.argv[2]
    a = Instance(own_path, name="a").initialize()
    twin = Instance(own_path, name="twin").initialize()
    other = Instance(other_path, name="other").initialize()
    a.fmu.doStep(0.0, 1.0)
    mine = a.fmu.getFMUstate()
    blob = a.fmu.serializeFMUstate(mine)
    freed = twin.fmu.getFMUstate()
    stale = ctypes.c_void_p(freed.value)
    twin.fmu.freeFMUstate(freed)
    buf = ctypes.create_string_buffer(b"\\x01" * 16)
    handles = {{"other FMU": other.fmu.getFMUstate().value, "twin instance": twin.fmu.getFMUstate().value,
               "freed": stale.value, "made up": ctypes.addressof(buf), "one past": ctypes.addressof(buf) + 8}}
    f = a.fmu
    out = {{}}

    def status(name, call):
        try:
            call()
            out[name] = 0
        except FMICallException as e:
            out[name] = e.status

    for label, h in handles.items():
        status(f"set {{label}}", lambda: f.fmi2SetFMUstate(f.component, ctypes.c_void_p(h)))
        status(f"get into {{label}}", lambda: f.fmi2GetFMUstate(f.component, ctypes.byref(ctypes.c_void_p(h))))
        status(f"free {{label}}", lambda: f.fmi2FreeFMUstate(f.component, ctypes.byref(ctypes.c_void_p(h))))
        status(f"size {{label}}", lambda: f.fmi2SerializedFMUstateSize(f.component, ctypes.c_void_p(h),
                                                                       ctypes.byref(ctypes.c_size_t())))
        status(f"serialize {{label}}", lambda: f.fmi2SerializeFMUstate(f.component, ctypes.c_void_p(h),
                                                                       ctypes.create_string_buffer(1 << 16), 1 << 16))
        status(f"deserialize into {{label}}", lambda: f.fmi2DeSerializeFMUstate(
            f.component, blob, len(blob), ctypes.byref(ctypes.c_void_p(h))))
    for label, offset, value in (("time inf", 24, math.inf), ("time nan", 24, math.nan), ("value inf", 32, math.inf),
                                 ("value nan", 32, math.nan), ("time -inf", 24, -math.inf)):
        bad = blob[:offset] + struct.pack("<d", value) + blob[offset + 8:]
        status(f"deserialize {{label}}", lambda: f.deSerializeFMUstate(bad))
    for label, bad in (("truncated", blob[:-1]), ("header only", blob[:24]), ("other FMU's", other.fmu.serializeFMUstate(
            other.fmu.getFMUstate())), ("garbage", bytes(len(blob)))):
        status(f"deserialize {{label}}", lambda: f.deSerializeFMUstate(bad))
    status("own state still restores", lambda: f.setFMUstate(mine))
    status("own step after all that", lambda: f.doStep(1.0, 1.0))
    print(json.dumps(out))
""")


@pytest.mark.skipif(not shutil.which("cc") or not shutil.which("gcc"), reason="needs gcc with AddressSanitizer")
def test_fmu_state_handles_under_address_sanitizer(tmp_path):
    import os
    from pathlib import Path

    from smarobot.models import examples

    libasan = subprocess.run(["gcc", "-print-file-name=libasan.so"], capture_output=True, text=True).stdout.strip()
    if not os.path.isabs(libasan) or not os.path.exists(libasan):
        pytest.skip("no libasan.so")
    own = build_fmu(examples.Thermostat(), tmp_path / "Thermostat.fmu", extra_flags=ASAN)
    other = build_fmu(examples.VanDerPol(), tmp_path / "VanDerPol.fmu", extra_flags=ASAN)
    support = str(Path(__file__).parent.parent)
    env = {**os.environ, "LD_PRELOAD": libasan, "ASAN_OPTIONS": "detect_leaks=0:abort_on_error=1"}
    res = subprocess.run([sys.executable, "-c", STATE_CHILD.format(support=support), str(own), str(other)],
                         capture_output=True, text=True, timeout=300, env=env)
    assert "AddressSanitizer" not in res.stderr and "runtime error" not in res.stderr, res.stderr[-3000:]
    assert res.returncode == 0, res.stderr[-3000:]
    out = json.loads(res.stdout.splitlines()[-1])
    hostile = {k: v for k, v in out.items() if not k.startswith("own")}
    assert len(hostile) == 39 and set(hostile.values()) == {3}, out          # fmi2Error every time
    assert out["own state still restores"] == 0 and out["own step after all that"] == 0
