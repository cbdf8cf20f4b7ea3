"""Mean-value engine of M8."""
import math

import pytest

from hm440.models import EngineModel
from hm440.params import RPM
from hm440.physics.engine import EnginePhysics


def test_full_throttle_torque_peak(params):
    """262 N.m +- 3 % at 2000 +- 200 rpm (thesis chapter 3: 3.8 L, peak
    262 N.m at 2000 rpm)."""
    e = EnginePhysics(params.engine)
    curve = [(e.steady_torque(90.0, rpm * RPM), rpm) for rpm in range(800, 6001, 25)]
    T_max, rpm_max = max(curve)
    assert abs(T_max - 262.0) <= 0.03 * 262.0
    assert abs(rpm_max - 2000) <= 200
    # a real curve: lower at both ends
    assert curve[0][0] < T_max - 5 and curve[-1][0] < T_max - 50


def test_torque_regression_pinned_at_one_point(params):
    """A regression pin, not a thesis value (the thesis gives no engine
    equations): the Crossley-Cook torque regression with params.Engine's
    coefficients gives 261.8 N.m at N = 209.4 rad/s, m_a = 0.735 g, AF 14.6,
    spark 15 deg (the operating point of the 262 N.m peak)."""
    e = EnginePhysics(params.engine)
    assert e.indicated_torque(0.735, 209.4, 15.0, 14.6) == pytest.approx(261.8, abs=0.1)


def test_manifold_settles_to_the_steady_state(params):
    m = EngineModel(params, speed0=2000 * RPM, throttle0=20.0, P_m0=params.engine.P_amb)
    m.initialize()
    for _ in range(1500):
        m.advance(1e-3)
    e = EnginePhysics(params.engine)
    assert m.x[0] == pytest.approx(e.steady_manifold_pressure(20.0, 2000 * RPM), rel=1e-4)
    assert m.outputs()["engine_torque"] == pytest.approx(e.steady_torque(20.0, 2000 * RPM),
                                                         rel=1e-3)


def test_torque_follows_the_induction_to_power_delay(params):
    """A throttle step changes the torque only after the 180 deg delay
    (pi / N = 15 ms at 2000 rpm)."""
    N = 2000 * RPM
    m = EngineModel(params, speed0=N, throttle0=10.0)
    m.initialize()
    for _ in range(50):
        m.advance(1e-3)
    T0 = m.outputs()["engine_torque"]
    m.set_inputs(throttle=70.0)
    delay = math.pi / N
    torques = []
    for _ in range(40):
        m.advance(1e-3)
        torques.append((m.t, m.outputs()["engine_torque"]))
    t_step = 0.05
    before = [T for t, T in torques if t - t_step < delay - 1e-3]
    after = [T for t, T in torques if t - t_step > delay + 2e-3]
    assert all(abs(T - T0) < 1e-9 for T in before)
    assert after[-1] > T0 + 20.0


def test_torque_request_is_the_ideal_actuator(params):
    m = EngineModel(params, speed0=3000 * RPM, throttle0=70.0)
    m.set_inputs(torque_request=123.4, request_active=True)
    m.initialize()
    m.advance(1e-3)
    assert m.outputs()["engine_torque"] == 123.4
    m.set_inputs(request_active=False)
    assert m.outputs()["engine_torque"] != 123.4
