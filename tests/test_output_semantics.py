"""What a read of an FMU's outputs gives, on both builds: the outputs
evaluated at this communication point with the inputs as set, never values
of before an input changed or of a state left by fmi2SetFMUstate or
fmi2Reset.  Each test compares an instance that read its outputs (so
evaluated them) before a set, a restore or a reset with one, stepped
identically, that did not."""
import math

import pytest
from fmpy.fmi1 import FMICallException
from helpers import Fmu


@pytest.fixture
def fmus(any_build):
    """The plant FMUs of each build."""
    return {n: str(any_build["fmus"] / f"{n}.fmu") for n in ("Engine", "Transmission",
                                                               "Driveline")}


def _engine(fmus, name="a"):
    return Fmu(fmus["Engine"], instance=name).init(throttle=70.0, engine_speed=300.0)


def test_an_input_set_is_what_the_next_read_sees(fmus):
    f = _engine(fmus)
    f.f.doStep(0.0, 1e-3)
    f.set(throttle=33.5, engine_speed=312.25)
    assert f.get("throttle", "engine_speed") == [33.5, 312.25]
    f.set(torque_request_active=True, torque_request=120.0)
    assert f.get("torque_request_active") == 1
    assert f.get("torque_request") == 120.0


def test_outputs_are_not_served_stale_after_an_input_changes(fmus):
    """The air charge and the engine torque depend on the engine speed (an
    input): read, change the speed, read again; the second read (of values
    the first read evaluated) must be the new ones, equal
    to a second instance given the new speed before any read."""
    a, b = _engine(fmus, "a"), _engine(fmus, "b")
    for f in (a, b):
        for k in range(20):
            f.f.doStep(k * 1e-3, 1e-3)
    before = a.get("engine_torque", "air_charge", "idle_air")  # evaluated now
    for f in (a, b):
        f.set(engine_speed=350.0)
    after = b.get("air_charge", "engine_torque", "idle_air")
    assert a.get("air_charge", "engine_torque", "idle_air") == after
    assert after[0] != before[1]  # (the speed does change them)
    # a Boolean output the same way
    a.get("engine_torque")
    for f in (a, b):
        f.set(torque_request_active=True, torque_request=5.0)
    assert a.get("request_limited") == b.get("request_limited")
    assert a.get("engine_torque") == b.get("engine_torque")


@pytest.mark.parametrize("value", [math.nan, math.inf, 95.0, -1.0])
def test_a_bad_value_in_step_complete_is_refused_and_not_stored(fmus, value, capfd):
    f = _engine(fmus)
    f.f.doStep(0.0, 1e-3)
    f.set(throttle=40.0)
    with pytest.raises(FMICallException):
        f.set(throttle=value)
    assert "throttle" in capfd.readouterr().out
    assert f.get("throttle") == 40.0
    f.f.doStep(1e-3, 1e-3)  # the instance goes on (the bad value was not stored)
    assert math.isfinite(f.get("engine_torque"))


def test_inputs_follow_a_restored_state(fmus):
    """fmi2SetFMUstate brings back the inputs of the saved state; later sets
    are compared with those, not with the values set since."""
    a, b = _engine(fmus, "a"), _engine(fmus, "b")
    for f in (a, b):
        for k in range(10):
            f.f.doStep(k * 1e-3, 1e-3)
    st = a.f.getFMUstate()
    a.set(engine_speed=350.0)
    a.f.doStep(10e-3, 1e-3)
    a.f.setFMUstate(st)
    assert a.get("engine_speed") == 300.0
    a.get("engine_torque")  # evaluated at the restored speed
    for f in (a, b):
        f.set(engine_speed=350.0)  # a change for the restored state: the held outputs are stale
    assert a.get("air_charge", "engine_torque") == b.get("air_charge", "engine_torque")
    for f in (a, b):
        f.f.doStep(10e-3, 1e-3)
    assert a.outputs() == b.outputs()
    a.f.freeFMUstate(st)


def test_reset_starts_from_the_default_inputs(fmus):
    f = _engine(fmus)
    f.f.doStep(0.0, 1e-3)
    f.set(throttle=12.0)
    f.f.reset()
    f.init(engine_speed=300.0)
    default = Fmu(fmus["Engine"], instance="fresh").init(engine_speed=300.0)
    assert f.get("throttle") == default.get("throttle")
    f.f.doStep(0.0, 1e-3)
    default.f.doStep(0.0, 1e-3)
    assert f.outputs() == default.outputs()


def _transmission(fmus, name):
    return Fmu(fmus["Transmission"], instance=name).init(
        engine_torque=180.0, p_C1=900e3, p_LU=0.0)


def test_outputs_follow_a_restored_state(fmus):
    """After fmi2SetFMUstate the outputs are the restored state's (not those
    of the step taken since), equal to an instance that never took that
    step."""
    a, b = _transmission(fmus, "a"), _transmission(fmus, "b")
    names = ("w_SI", "engine_speed", "shaft_torque", "E_C1", "gear", "locked_C1")
    for f in (a, b):
        for k in range(10):
            f.f.doStep(k * 1e-3, 1e-3)
    st = a.f.getFMUstate()
    at10 = b.get(*names)
    a.f.doStep(10e-3, 1e-3)
    at11 = a.get(*names)
    assert at11[:3] != at10[:3]  # (the step does change them)
    a.f.setFMUstate(st)
    assert a.get(*names) == at10
    for f in (a, b):
        f.f.doStep(10e-3, 1e-3)
    assert a.get(*names) == at11 == b.get(*names)
    assert a.outputs() == b.outputs()
    a.f.freeFMUstate(st)


def test_state_outputs_do_not_see_inputs_set_after_the_step(fmus):
    """The Driveline's speeds and works depend on no input: an input set
    after the step leaves them as they were, while its accelerations follow
    the new shaft torque; both as an instance that read nothing before the
    set."""
    a, b = (Fmu(fmus["Driveline"], instance=n).init(shaft_torque=800.0) for n in "ab")
    names = ("wheel_speed", "vehicle_speed", "load_work", "shaft_work")
    for f in (a, b):
        for k in range(20):
            f.f.doStep(k * 1e-3, 1e-3)
    before = a.get(*names, "vehicle_acceleration")
    for f in (a, b):
        f.set(shaft_torque=1500.0)
    after = b.get(*names, "vehicle_acceleration")
    assert a.get(*names, "vehicle_acceleration") == after
    assert after[:4] == before[:4] and after[4] != before[4]


def test_outputs_evaluated_with_the_limits_follow_the_inputs(fmus):
    """A Gauss-Seidel master reads the Engine's limits, the Controller
    decides, the master sets the request and reads the other outputs: with
    the engine speed set before the limits' read, the request set after it
    unchanged and then changed, the outputs are those of an instance that
    never read the limits."""
    a, b = _engine(fmus, "a"), _engine(fmus, "b")
    names = ("engine_torque", "engine_torque_rate", "air_charge", "request_limited")
    for f in (a, b):
        for k in range(20):
            f.f.doStep(k * 1e-3, 1e-3)
    seen = []
    for speed, request in [(320.0, 0.0), (330.0, 0.0), (330.0, 40.0)]:
        for f in (a, b):
            f.set(engine_speed=speed)
        limits = a.get("torque_max", "torque_min")
        for f in (a, b):
            f.set(torque_request=request, torque_request_active=request > 0.0)
        out = b.get(*names)
        assert a.get(*names) == out
        assert limits == b.get("torque_max", "torque_min")
        seen.append(out)
    assert seen[0] != seen[1] != seen[2]  # (speed and request do change them)
