"""fmi2GetFMUstate / fmi2SetFMUstate / fmi2FreeFMUstate and (de)serialization on the real
compiled FMUs: a restored state reproduces the continuation bit for bit, also across state
events and in a second, freshly instantiated instance; foreign or garbage bytes are refused."""

import ctypes
import math

import pytest
from fmpy.fmi2 import fmi2LastSuccessfulTime

from support.fmi import Instance, rejected

# name: (step size, steps before the snapshot, steps after it, observed variables)
CASES = {
    "VanDerPol": (0.1, 10, 30, ("x0", "x1", "der(osc.x1)")),
    "FirstOrderLag": (0.05, 5, 20, ("y", "der(lag.y)")),
    "Functions": (0.1, 7, 20, ("y", "clipped", "f.r")),
    "BouncingBall": (0.01, 30, 150, ("h", "v")),        # bounces at 0.45 s, 1.08 s, 1.53 s
    "Thermostat": (1.0, 30, 70, ("T", "P_heat")),         # switches at 35.7, 49.0, 62.4, 75.7, 89.1 s
}


def run(inst, t, h, n, names):
    """n steps of h from t; the observed values after every step, and the end time."""
    out = []
    for _ in range(n):
        inst.fmu.doStep(t, h)
        t += h
        out.append(tuple(inst.get(*names)))
    return out, t


def switches(values):
    return sum(a != b for a, b in zip(values, values[1:]))


def started(path, n, h, name="instance"):
    inst = Instance(path, name=name).initialize()
    _, t = run(inst, 0.0, h, n, ())
    return inst, t


@pytest.mark.parametrize("model", list(CASES))
def test_restore_reproduces_continuation_exactly(fmu_path, model):
    h, n1, n2, names = CASES[model]
    inst, t1 = started(fmu_path(model), n1, h)
    at_t1 = inst.get(*names)
    state = inst.fmu.getFMUstate()
    first, t2 = run(inst, t1, h, n2, names)
    inst.fmu.setFMUstate(state)
    assert inst.fmu.getRealStatus(fmi2LastSuccessfulTime) == t1
    assert inst.get(*names) == at_t1
    second, _ = run(inst, t1, h, n2, names)
    assert second == first
    assert inst.fmu.getRealStatus(fmi2LastSuccessfulTime) == t2
    inst.fmu.freeFMUstate(state)


def test_restore_across_bounces(fmu_path):
    h, n1, n2, names = CASES["BouncingBall"]
    inst, t1 = started(fmu_path("BouncingBall"), n1, h)
    assert inst.get("v") < 0                                               # falling, before the first bounce
    state = inst.fmu.getFMUstate()
    first, _ = run(inst, t1, h, n2, names)
    rising = [i for i in range(1, n2) if first[i][1] > 0 >= first[i - 1][1]]
    assert rising == [15, 78, 122]                                        # bounces at 0.45, 1.08, 1.53 s
    g, e = 9.81, 0.7
    t_bounce = math.sqrt(2 / g)                                           # dropped from 1 m
    assert first[rising[0]][1] == pytest.approx(e * g * t_bounce - g * (t1 + 16 * h - t_bounce), rel=1e-6)
    inst.fmu.setFMUstate(state)
    second, _ = run(inst, t1, h, n2, names)
    assert second == first


def test_restore_across_thermostat_switching(fmu_path):
    h, n1, n2, names = CASES["Thermostat"]
    inst, t1 = started(fmu_path("Thermostat"), n1, h)
    state = inst.fmu.getFMUstate()
    first, _ = run(inst, t1, h, n2, names)
    powers = [p for _, p in first]
    assert switches(powers) == 5 and powers[0] == 300.0 and powers[-1] == 0.0
    assert inst.get("room.heating") == 0.0
    inst.fmu.setFMUstate(state)
    assert inst.get("P_heat") == 300.0                                    # the memory came back with the state
    second, _ = run(inst, t1, h, n2, names)
    assert second == first


def test_snapshot_taken_after_an_event(fmu_path):
    h, _, _, names = CASES["Thermostat"]
    inst, t1 = started(fmu_path("Thermostat"), 40, h)                    # just after switch_off
    assert inst.get("P_heat") == 0.0
    state = inst.fmu.getFMUstate()
    first, _ = run(inst, t1, h, 30, names)
    inst.fmu.setFMUstate(state)
    second, _ = run(inst, t1, h, 30, names)
    assert second == first
    assert switches([p for _, p in first]) == 2                           # on at 49 s, off at 62.4 s


def test_one_snapshot_restored_many_times(fmu_path):
    h, n1, _, names = CASES["VanDerPol"]
    inst, t1 = started(fmu_path("VanDerPol"), n1, h)
    state = inst.fmu.getFMUstate()
    runs = []
    for _ in range(3):
        inst.fmu.setFMUstate(state)
        runs.append(run(inst, t1, h, 10, names)[0])
    assert runs[0] == runs[1] == runs[2]


def test_get_fmu_state_overwrites_given_state(fmu_path):
    h, n1, _, names = CASES["VanDerPol"]
    inst, t1 = started(fmu_path("VanDerPol"), n1, h)
    state = inst.fmu.getFMUstate()
    address = state.value
    _, t2 = run(inst, t1, h, 5, names)
    at_t2 = inst.get(*names)
    inst.fmu.fmi2GetFMUstate(inst.fmu.component, ctypes.byref(state))     # reuse the allocated snapshot
    assert state.value == address
    run(inst, t2, h, 5, names)
    inst.fmu.setFMUstate(state)
    assert inst.fmu.getRealStatus(fmi2LastSuccessfulTime) == t2
    assert inst.get(*names) == at_t2


def test_restore_brings_back_the_input(fmu_path):
    """The input value belongs to the state: restoring brings the old input back."""
    inst = Instance(fmu_path("VanDerPol")).initialize(start={"u": 0.5})
    inst.fmu.doStep(0.0, 0.1)
    state = inst.fmu.getFMUstate()
    inst.set({"u": -2.0})
    inst.fmu.setFMUstate(state)
    assert inst.get("u") == 0.5


# --- serialization -------------------------------------------------------------------------------
@pytest.mark.parametrize("model", ["VanDerPol", "BouncingBall", "Thermostat"])
def test_serialized_state_continues_in_fresh_instance(fmu_path, model):
    h, n1, n2, names = CASES[model]
    path = fmu_path(model)
    inst, t1 = started(path, n1, h, name="original")
    blob = inst.fmu.serializeFMUstate(inst.fmu.getFMUstate())
    assert isinstance(blob, bytes) and blob[:8] == b"SMROBOT1"
    expected, _ = run(inst, t1, h, n2, names)

    fresh = Instance(path, name="fresh").initialize()
    fresh.fmu.setFMUstate(fresh.fmu.deSerializeFMUstate(blob))
    assert fresh.fmu.getRealStatus(fmi2LastSuccessfulTime) == t1
    got, _ = run(fresh, t1, h, n2, names)
    assert got == expected
    assert fresh.errors() == []


def test_deserialized_state_carries_the_parameters(fmu_path):
    path = fmu_path("VanDerPol")
    inst = Instance(path, name="original").initialize(start={"osc.mu": 2.5, "u": 0.1})
    run(inst, 0.0, 0.1, 5, ())
    blob = inst.fmu.serializeFMUstate(inst.fmu.getFMUstate())
    expected, _ = run(inst, 0.5, 0.1, 10, ("x0", "x1"))

    fresh = Instance(path, name="fresh").initialize(start={"osc.mu": 0.3})
    fresh.fmu.setFMUstate(fresh.fmu.deSerializeFMUstate(blob))
    assert fresh.get("osc.mu", "u") == [2.5, 0.1]
    assert run(fresh, 0.5, 0.1, 10, ("x0", "x1"))[0] == expected


def test_serialization_round_trip_is_byte_identical(fmu_path):
    inst, _ = started(fmu_path("Thermostat"), 40, 1.0)
    blob = inst.fmu.serializeFMUstate(inst.fmu.getFMUstate())
    size = ctypes.c_size_t()
    inst.fmu.fmi2SerializedFMUstateSize(inst.fmu.component, inst.fmu.getFMUstate(), ctypes.byref(size))
    assert size.value == len(blob)
    other = Instance(fmu_path("Thermostat"), name="other")                # not even initialized
    again = other.fmu.serializeFMUstate(other.fmu.deSerializeFMUstate(blob))
    assert again == blob


def test_deserialize_into_existing_state(fmu_path):
    h, n1, _, names = CASES["VanDerPol"]
    inst, t1 = started(fmu_path("VanDerPol"), n1, h)
    blob = inst.fmu.serializeFMUstate(inst.fmu.getFMUstate())
    at_t1 = inst.get(*names)
    _, t2 = run(inst, t1, h, 5, names)
    state = inst.fmu.getFMUstate()                                        # a snapshot at t2 ...
    address = state.value
    inst.fmu.deSerializeFMUstate(blob, state)                              # ... overwritten with t1
    assert state.value == address
    inst.fmu.setFMUstate(state)
    assert inst.fmu.getRealStatus(fmi2LastSuccessfulTime) == t1 != t2
    assert inst.get(*names) == at_t1


def _blob(fmu_path, model):
    inst = Instance(fmu_path(model), name="source").initialize()
    inst.fmu.doStep(0.0, 0.1)
    return inst.fmu.serializeFMUstate(inst.fmu.getFMUstate())


def _unaffected(inst, path, model):
    """The instance still steps exactly like a fresh one."""
    h, _, _, names = CASES[model]
    ref = Instance(path, name="ref").initialize()
    assert run(inst, 0.0, h, 5, names)[0] == run(ref, 0.0, h, 5, names)[0]


def test_deserialize_garbage(fmu_path):
    inst = Instance(fmu_path("VanDerPol")).initialize()
    n = len(_blob(fmu_path, "VanDerPol"))
    assert rejected(inst, inst.fmu.deSerializeFMUstate, bytes(range(256))[:n]) == \
        "fmi2DeSerializeFMUstate: not a serialized smarobot FMU state"
    assert rejected(inst, inst.fmu.deSerializeFMUstate, b"\0" * n) == \
        "fmi2DeSerializeFMUstate: not a serialized smarobot FMU state"
    assert rejected(inst, inst.fmu.deSerializeFMUstate, b"garbage") == \
        "fmi2DeSerializeFMUstate: 7 bytes are not a serialized smarobot FMU state"
    _unaffected(inst, fmu_path("VanDerPol"), "VanDerPol")


def test_deserialize_truncated_or_extended_state(fmu_path):
    blob = _blob(fmu_path, "VanDerPol")
    inst = Instance(fmu_path("VanDerPol")).initialize()
    for bad in (blob[:-1], blob + b"\0"):
        assert rejected(inst, inst.fmu.deSerializeFMUstate, bad) == \
            f"fmi2DeSerializeFMUstate: {len(bad)} bytes given, a state of this FMU has {len(blob)}"
    _unaffected(inst, fmu_path("VanDerPol"), "VanDerPol")


def test_deserialize_state_of_other_fmu_same_size(fmu_path):
    """VanDerPol and BouncingBall states have the same size: only the model token tells them apart."""
    blob = _blob(fmu_path, "VanDerPol")
    inst = Instance(fmu_path("BouncingBall")).initialize()
    assert len(blob) == len(inst.fmu.serializeFMUstate(inst.fmu.getFMUstate()))
    assert rejected(inst, inst.fmu.deSerializeFMUstate, blob) == \
        "fmi2DeSerializeFMUstate: the state was serialized by a different FMU (model token mismatch)"
    _unaffected(inst, fmu_path("BouncingBall"), "BouncingBall")


def test_deserialize_state_of_other_fmu_other_size(fmu_path):
    blob = _blob(fmu_path, "VanDerPol")
    inst = Instance(fmu_path("Thermostat")).initialize()
    own = len(inst.fmu.serializeFMUstate(inst.fmu.getFMUstate()))
    assert own != len(blob)
    assert rejected(inst, inst.fmu.deSerializeFMUstate, blob) == \
        "fmi2DeSerializeFMUstate: the state was serialized by a different FMU (model token mismatch)"
    _unaffected(inst, fmu_path("Thermostat"), "Thermostat")


def test_deserialize_state_with_corrupted_token(fmu_path):
    blob = bytearray(_blob(fmu_path, "VanDerPol"))
    blob[8] ^= 0xFF                                                       # first byte of the model token
    inst = Instance(fmu_path("VanDerPol")).initialize()
    assert rejected(inst, inst.fmu.deSerializeFMUstate, bytes(blob)) == \
        "fmi2DeSerializeFMUstate: the state was serialized by a different FMU (model token mismatch)"


def test_serialize_into_too_small_buffer(fmu_path):
    inst = Instance(fmu_path("VanDerPol")).initialize()
    state = inst.fmu.getFMUstate()
    n = len(inst.fmu.serializeFMUstate(state))
    buf = ctypes.create_string_buffer(10)
    assert rejected(inst, inst.fmu.fmi2SerializeFMUstate, inst.fmu.component, state, buf, 10) == \
        f"fmi2SerializeFMUstate: buffer of 10 bytes is too small ({n} needed)"
    assert buf.raw == b"\0" * 10


# --- free and NULL states --------------------------------------------------------------------------
def test_free_fmu_state(fmu_path):
    inst, _ = started(fmu_path("VanDerPol"), 3, 0.1)
    state = inst.fmu.getFMUstate()
    assert state.value is not None
    inst.fmu.freeFMUstate(state)
    assert state.value is None                                            # fmi2FreeFMUstate NULLs the pointer
    inst.fmu.freeFMUstate(state)                                          # freeing NULL is a no-op
    assert rejected(inst, inst.fmu.setFMUstate, state) == "fmi2SetFMUstate: FMUstate is NULL"
    size = ctypes.c_size_t(0)
    assert rejected(inst, inst.fmu.fmi2SerializedFMUstateSize, inst.fmu.component, state, ctypes.byref(size)) == \
        "fmi2SerializedFMUstateSize: FMUstate or size is NULL"
    for _ in range(100):                                                  # allocation and release balance
        inst.fmu.freeFMUstate(inst.fmu.getFMUstate())
    inst.fmu.doStep(0.30000000000000004, 0.1)
    assert inst.errors() == ["fmi2SetFMUstate: FMUstate is NULL",
                             "fmi2SerializedFMUstateSize: FMUstate or size is NULL"]


def test_a_snapshot_moves_to_another_instance_only_serialized(fmu_path):
    """An in-memory state belongs to the instance that made it (it carries that instance's token and is
    looked up in its list by address): another instance refuses it, and takes its serialized form."""
    path = fmu_path("VanDerPol")
    a, t1 = started(path, 5, 0.1, name="a")
    state = a.fmu.getFMUstate()
    expected, _ = run(a, t1, 0.1, 5, ("x0", "x1"))
    b = Instance(path, name="b").initialize()
    message = rejected(b, b.fmu.setFMUstate, state)                       # a snapshot of another instance
    assert message.startswith("fmi2SetFMUstate: FMUstate 0x") and "was not made by this instance (b)" in message
    _unaffected(b, path, "VanDerPol")
    b.fmu.setFMUstate(b.fmu.deSerializeFMUstate(a.fmu.serializeFMUstate(state)))
    assert run(b, t1, 0.1, 5, ("x0", "x1"))[0] == expected
    assert b.fmu.serializeFMUstate(b.fmu.getFMUstate()) == a.fmu.serializeFMUstate(a.fmu.getFMUstate())


def _foreign(fmu_path, other="BouncingBall"):
    src = Instance(fmu_path(other), name="other").initialize()
    return src, src.fmu.getFMUstate()


def _made_up(_fmu_path):
    buf = ctypes.create_string_buffer(b"\x01" * 64)
    return buf, ctypes.c_void_p(ctypes.addressof(buf))


def _freed(fmu_path):
    inst = Instance(fmu_path("VanDerPol"), name="self").initialize()
    state = inst.fmu.getFMUstate()
    stale = ctypes.c_void_p(state.value)
    inst.fmu.freeFMUstate(state)
    return inst, stale


# (id, how the handle is made, the FMI call) -> fmi2Error with a log message, nothing read through the handle
HANDLES = {"another FMU's state": _foreign, "another instance's state": lambda p: _foreign(p, "VanDerPol"),
           "a made-up pointer": _made_up, "a freed state": _freed}
CALLS = {
    "fmi2SetFMUstate": lambda f, h: f.fmi2SetFMUstate(f.component, h),
    "fmi2GetFMUstate into it": lambda f, h: f.fmi2GetFMUstate(f.component, ctypes.byref(h)),
    "fmi2FreeFMUstate": lambda f, h: f.fmi2FreeFMUstate(f.component, ctypes.byref(h)),
    "fmi2SerializedFMUstateSize": lambda f, h: f.fmi2SerializedFMUstateSize(f.component, h,
                                                                            ctypes.byref(ctypes.c_size_t())),
    "fmi2SerializeFMUstate": lambda f, h: f.fmi2SerializeFMUstate(f.component, h, ctypes.create_string_buffer(1 << 16),
                                                                  1 << 16),
}


@pytest.mark.parametrize("call", list(CALLS))
@pytest.mark.parametrize("handle", list(HANDLES))
def test_a_state_handle_not_made_by_the_instance_is_refused(handle, call, fmu_path):
    owner, h = HANDLES[handle](fmu_path)
    inst = owner if handle == "a freed state" else Instance(fmu_path("VanDerPol"), name="self").initialize()
    h = ctypes.c_void_p(h.value)
    message = rejected(inst, CALLS[call], inst.fmu, h)
    assert "was not made by this instance (self)" in message and call.split()[0] in message, message
    _unaffected(inst, fmu_path("VanDerPol"), "VanDerPol")
    if handle.startswith("another"):                  # the owner's state is untouched: it still restores
        owner.fmu.setFMUstate(ctypes.c_void_p(h.value))


def test_deserializing_into_a_foreign_handle_is_refused(fmu_path):
    blob = _blob(fmu_path, "VanDerPol")
    _, h = _foreign(fmu_path, "VanDerPol")
    inst = Instance(fmu_path("VanDerPol"), name="self").initialize()
    handle = ctypes.c_void_p(h.value)
    assert "was not made by this instance" in rejected(
        inst, inst.fmu.fmi2DeSerializeFMUstate, inst.fmu.component, blob, len(blob), ctypes.byref(handle))


def _patched(blob: bytes, offset: int, value: float) -> bytes:
    import struct
    return blob[:offset] + struct.pack("<d", value) + blob[offset + 8:]


HEADER = 24                                            # magic, token, size; then time, then r[0..]


@pytest.mark.parametrize("what, offset, value, fragment", [
    ("time inf", 0, math.inf, "the state's time inf is not finite"),
    ("time -inf", 0, -math.inf, "the state's time -inf is not finite"),
    ("time nan", 0, math.nan, "the state's time nan is not finite"),
    ("a parameter nan", 8, math.nan, "the state's value nan for osc.mu is not finite"),
    ("a parameter inf", 8, math.inf, "is not finite"),
    ("a parameter below its range", 8, -1.0, "the state's value -1 for osc.mu is outside its range"),
])
def test_a_deserialized_state_with_bad_values_is_refused(what, offset, value, fragment, fmu_path):
    inst = Instance(fmu_path("VanDerPol")).initialize()
    names = [v.name for v in inst.md.modelVariables] if hasattr(inst, "md") else []
    blob = _patched(_blob(fmu_path, "VanDerPol"), HEADER + offset, value)
    message = rejected(inst, inst.fmu.deSerializeFMUstate, blob)
    assert message.startswith("fmi2DeSerializeFMUstate: ") and fragment.split(" for ")[0] in message, (message, names)
    _unaffected(inst, fmu_path("VanDerPol"), "VanDerPol")


# --- ModelExchange ---------------------------------------------------------------------------------
class Euler:
    """A minimal ModelExchange importer: explicit Euler with event handling through
    fmi2CompletedIntegratorStep."""

    def __init__(self, inst, nx):
        self.inst, self.nx = inst, nx
        self.x = (ctypes.c_double * nx)()
        self.dx = (ctypes.c_double * nx)()
        self.events = 0

    def step(self, t, h):
        f = self.inst.fmu
        f.getContinuousStates(self.x, self.nx)
        f.getDerivatives(self.dx, self.nx)
        for i in range(self.nx):
            self.x[i] += h * self.dx[i]
        t += h
        f.setTime(t)
        f.setContinuousStates(self.x, self.nx)
        enter_event, _ = f.completedIntegratorStep()
        if enter_event:
            self.events += 1
            f.enterEventMode()
            while f.newDiscreteStates()[0]:
                pass
            f.enterContinuousTimeMode()
        return t

    def run(self, t, h, n, names):
        out = []
        for _ in range(n):
            t = self.step(t, h)
            f = self.inst.fmu
            f.getContinuousStates(self.x, self.nx)
            f.getDerivatives(self.dx, self.nx)
            out.append((t, *self.x, *self.dx, *self.inst.get(*names)))
        return out, t


def me_started(path, nx, n, h):
    inst = Instance(path, kind="me").initialize()
    inst.fmu.enterEventMode()
    inst.fmu.newDiscreteStates()
    inst.fmu.enterContinuousTimeMode()
    driver = Euler(inst, nx)
    _, t = driver.run(0.0, h, n, ())
    return inst, driver, t


def test_me_state_round_trip(fmu_path):
    inst, driver, t1 = me_started(fmu_path("VanDerPol"), 2, 50, 0.01)
    first_x0, first_x1 = inst.get("osc.x0", "osc.x1")
    state = inst.fmu.getFMUstate()
    first, _ = driver.run(t1, 0.01, 100, ("x0", "x1"))
    inst.fmu.setFMUstate(state)
    x = (ctypes.c_double * 2)()
    inst.fmu.getContinuousStates(x, 2)
    assert list(x) == [first_x0, first_x1]
    second, _ = driver.run(t1, 0.01, 100, ("x0", "x1"))
    assert second == first
    assert first[-1][0] == pytest.approx(1.5)


def test_me_state_restores_continuous_states(fmu_path):
    inst, driver, t1 = me_started(fmu_path("VanDerPol"), 2, 20, 0.01)
    x_saved = (ctypes.c_double * 2)()
    inst.fmu.getContinuousStates(x_saved, 2)
    state = inst.fmu.getFMUstate()
    inst.fmu.setTime(7.0)
    inst.fmu.setContinuousStates((ctypes.c_double * 2)(-1.0, 3.0), 2)
    inst.fmu.setFMUstate(state)
    x = (ctypes.c_double * 2)()
    inst.fmu.getContinuousStates(x, 2)
    assert list(x) == list(x_saved) and list(x) != [-1.0, 3.0]
    dx = (ctypes.c_double * 2)()
    inst.fmu.getDerivatives(dx, 2)
    mu = 1.0
    assert dx[1] == mu * x[1] * (1 - x[0] ** 2) - x[0]
    assert inst.get("x0") == x[0]


def test_me_state_across_a_bounce(fmu_path):
    inst, driver, t1 = me_started(fmu_path("BouncingBall"), 2, 30, 0.01)
    state = inst.fmu.getFMUstate()
    first, _ = driver.run(t1, 0.01, 40, ("h", "v"))
    velocities = [row[-1] for row in first]
    assert switches([v > 0 for v in velocities]) == 1                     # one bounce ...
    # ... at t = 0.46: the Euler step gives v14 - 0.01 g, then the event v := -e pre(v)
    assert velocities[15] == pytest.approx(-0.7 * (velocities[14] - 0.01 * 9.81), rel=1e-14)
    events = driver.events
    inst.fmu.setFMUstate(state)
    second, _ = driver.run(t1, 0.01, 40, ("h", "v"))
    assert driver.events == 2 * events                                    # the same event handling again
    assert second == first


def test_me_serialized_state_into_fresh_instance(fmu_path):
    path = fmu_path("BouncingBall")
    inst, driver, t1 = me_started(path, 2, 30, 0.01)
    blob = inst.fmu.serializeFMUstate(inst.fmu.getFMUstate())
    expected, _ = driver.run(t1, 0.01, 40, ("h", "v"))
    fresh, fresh_driver, _ = me_started(path, 2, 0, 0.01)
    fresh.fmu.setFMUstate(fresh.fmu.deSerializeFMUstate(blob))
    got, _ = fresh_driver.run(t1, 0.01, 40, ("h", "v"))
    assert got == expected
    assert fresh_driver.events == driver.events > 0
