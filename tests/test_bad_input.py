"""Bad input to the physics API raises ValueError naming the quantity."""
import math

import pytest

from hm440.models import DrivelineModel, EngineModel, PowertrainModel, TransmissionModel
from hm440.physics import friction as fr
from hm440.physics import torque_converter as tc
from hm440.physics.driveline import DrivelinePhysics
from hm440.physics.engine import EnginePhysics

BAD = [math.nan, math.inf, -math.inf]


@pytest.mark.parametrize("bad", BAD)
def test_converter_speeds(params, bad):
    with pytest.raises(ValueError, match="pump speed w_P"):
        tc.torques(params.converter, bad, 1.0)
    with pytest.raises(ValueError, match="turbine speed w_T"):
        tc.torques(params.converter, 1.0, bad)


@pytest.mark.parametrize("bad", BAD)
def test_transmission_inputs(params, bad):
    m = TransmissionModel(params)
    with pytest.raises(ValueError, match="engine torque"):
        m.set_inputs(T_E=bad)
    with pytest.raises(ValueError, match="wheel speed"):
        m.set_inputs(w_V=bad)
    with pytest.raises(ValueError, match="wheel acceleration"):
        m.set_inputs(dw_V=bad)
    with pytest.raises(ValueError, match="engine torque rate"):
        m.set_inputs(dT_E=bad)
    with pytest.raises(ValueError, match="p_C2"):
        m.set_inputs(pressures={"C2": bad})
    with pytest.raises(ValueError, match="w_T"):
        TransmissionModel(params, w0=[0.0, bad, 0, 0, 0, 0])


def test_negative_pressure(params):
    m = TransmissionModel(params)
    with pytest.raises(ValueError, match="p_B12 .*must not be negative"):
        m.set_inputs(pressures={"B12": -1.0})
    with pytest.raises(ValueError, match="clutch pressure must not be negative"):
        fr.element_torque(params.clutches.C1, -5.0, 1.0, params.friction)
    with pytest.raises(ValueError, match="clutch pressure"):
        fr.static_capacity(params.clutches.C1, -5.0, params.friction)
    with pytest.raises(ValueError, match="unknown friction element"):
        m.set_inputs(pressures={"C5": 1.0})
    p = PowertrainModel(params)
    with pytest.raises(ValueError, match="p_LU"):
        p.set_inputs(pressures={"LU": -2.0})


@pytest.mark.parametrize("bad", BAD)
def test_friction_slip(params, bad):
    with pytest.raises(ValueError, match="slip speed"):
        fr.mu(bad, params.friction)


@pytest.mark.parametrize("bad", BAD)
def test_driveline_inputs(params, bad):
    d = DrivelinePhysics(params.driveline)
    with pytest.raises(ValueError, match="shaft torque"):
        d.derivatives(bad, 0.0, 0.0, False)
    with pytest.raises(ValueError, match="output speed"):
        d.derivatives(0.0, 0.0, bad, False)
    with pytest.raises(ValueError, match="shaft torque"):
        DrivelineModel(params).set_inputs(T_S=bad)
    with pytest.raises(ValueError, match="shaft torque rate"):
        DrivelineModel(params).set_inputs(dT_S=bad)


@pytest.mark.parametrize("throttle", [-1.0, 90.5, math.nan, math.inf])
def test_throttle_outside_0_90(params, throttle):
    with pytest.raises(ValueError, match="throttle"):
        EngineModel(params).set_inputs(throttle=throttle)
    with pytest.raises(ValueError, match="throttle"):
        EnginePhysics(params.engine).throttle_flow(throttle)


@pytest.mark.parametrize("bad", BAD)
def test_engine_inputs(params, bad):
    m = EngineModel(params)
    with pytest.raises(ValueError, match="engine speed"):
        m.set_inputs(speed=bad)
    with pytest.raises(ValueError, match="torque request"):
        m.set_inputs(torque_request=bad)
    with pytest.raises(ValueError, match="spark advance"):
        m.set_inputs(spark=bad)


@pytest.mark.parametrize("h", [0.0, -1e-3, math.nan, math.inf])
def test_step_size(params, h):
    m = TransmissionModel(params)
    m.initialize()
    with pytest.raises(ValueError, match="step size"):
        m.advance(h)


def test_non_finite_state_is_an_error_not_a_quiet_nan(params):
    """A runaway that produces a non-finite state stops with an error."""
    from hm440.integrate import Continuous, IntegrationError, hybrid_step

    class Runaway(Continuous):
        def derivatives(self, t, x, mode):
            return [x[0] ** 2 * 1e300]

    with pytest.raises(IntegrationError, match="non-finite"):
        hybrid_step(Runaway(), 0.0, [1e10], None, 1e-3)


@pytest.mark.parametrize("values,name", [
    ({"driveline.k": -5.0}, "driveline.k"), ({"driveline.mass": 0.0}, "driveline.mass"),
    ({"inertias.I_CR": -1e-3}, "inertias.I_CR"), ({"clutches.C2.A": 0.0}, "clutches.C2.A"),
    ({"friction.mu_decay": -0.5}, "friction.mu_decay"),
    ({"engine.throttle_model": "foo"}, "engine.throttle_model")])
def test_out_of_range_parameters_are_named(params, values, name):
    from hm440.params import check, with_values

    with pytest.raises(ValueError, match=name.replace(".", r"\.") + r" = .*must"):
        check(with_values(params, values))
    assert check(params) is params


def test_a_step_beyond_physics_fails_and_keeps_the_last_good_state(params):
    """engine_torque = 1e30 N.m: the speeds leave every physical scale within
    one step; the step fails with a message and the model is as it was (no
    NaN or 1e189 rad/s left behind to be read as outputs)."""
    from hm440.integrate import IntegrationError

    m = TransmissionModel(params, w0=[100.0, 0, 0, 0, 0, 0])
    m.set_inputs(T_E=1e30, pressures={"C1": 1e6, "B12": 1e6})
    m.initialize()
    before, t = list(m.x), m.t
    with pytest.raises(IntegrationError, match="beyond the physical limit"):
        m.advance(1e-3)
    assert m.x == before and m.t == t
    assert all(math.isfinite(v) for v in m.outputs().values() if isinstance(v, float))
    m.set_inputs(T_E=100.0)
    m.advance(1e-3)  # and it goes on from there
    assert m.t == pytest.approx(1e-3)
