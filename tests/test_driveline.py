"""Driveline of 2.3 and the road load (docs/modelling.md, "Driveline and road load")."""
import pytest

from hm440.models import DrivelineModel


def test_vehicle_inertia(params):
    assert params.driveline.I_V == pytest.approx(1644 * 0.3214 ** 2)


def test_a_stopped_car_is_never_pushed_backwards(params):
    """Zero output speed and a small positive shaft torque: the road load is
    static friction, the car stays at rest; it never rolls backwards."""
    m = DrivelineModel(params, w_V0=0.0)
    m.set_inputs(T_S=20.0)
    m.initialize()
    for _ in range(2000):
        m.advance(1e-3)
        assert m.x[0] == 0.0
    assert m.outputs()["load_torque"] == pytest.approx(20.0)


def test_a_coasting_car_comes_to_rest_and_stays(params):
    """Neutral (no shaft torque): the road load stops the car exactly at zero
    speed and it stays there."""
    m = DrivelineModel(params, w_V0=0.5)
    m.set_inputs(T_S=0.0)
    m.initialize()
    for _ in range(3000):
        m.advance(1e-3)
        assert m.x[0] >= 0.0
    assert m.x[0] == 0.0 and m.mode is True
    assert any(ev for ev in m.events)  # stopped at the located zero crossing


def test_enough_shaft_torque_starts_the_car(params):
    m = DrivelineModel(params, w_V0=0.0)
    m.set_inputs(T_S=200.0)
    m.initialize()
    assert m.mode is False
    m.advance(1e-3)
    assert m.x[0] > 0.0


def test_shaft_torque_ramped_with_its_rate(params):
    """With a shaft-torque rate the vehicle is driven by T_S + rate (t - t_in)
    over the step: the speed gained over a step is the mean torque's (trapezoid
    is exact for a linear torque), and the received work int T_S w_V dt."""
    T0, rate, h = 1000.0, 2.0e5, 1e-3
    m = DrivelineModel(params, w_V0=30.0)
    m.set_inputs(T_S=T0, dT_S=rate)
    m.initialize()
    m.advance(h)
    held = DrivelineModel(params, w_V0=30.0)
    held.set_inputs(T_S=T0 + 0.5 * rate * h)  # the mean torque over the step
    held.initialize()
    held.advance(h)
    I_V = params.driveline.I_V
    assert m.x[0] == pytest.approx(held.x[0], rel=1e-9)
    assert m.x[0] - 30.0 == pytest.approx((T0 + 0.5 * rate * h - held.outputs()["load_torque"])
                                          * h / I_V, rel=1e-3)
    assert m.outputs()["shaft_work"] == pytest.approx((T0 + 0.5 * rate * h) * 30.0 * h, rel=1e-3)


def test_road_load_of_eq_2_3_2(params):
    from hm440.physics.driveline import DrivelinePhysics
    d = DrivelinePhysics(params.driveline)
    w_V = 100 / 3.6 / 0.3214  # 100 km/h
    assert d.load_magnitude(w_V) == pytest.approx((158.2 + 4.479e-2 * 100 ** 2) * 0.3214)


def test_brake_holds_up_to_its_torque_plus_the_static_road_load(params):
    T_L0 = params.driveline.load_c0 * params.driveline.tire_radius
    for brake, moves in ((300.0 - T_L0 + 1.0, False), (300.0 - T_L0 - 1.0, True)):
        m = DrivelineModel(params, w_V0=0.0)
        m.set_inputs(T_S=300.0, brake=brake)
        m.initialize()
        m.advance(1e-3)
        assert (m.x[0] > 0.0) is moves
    # moving: the brake decelerates like a Coulomb load, I_V dw = T_S - T_L - brake
    m = DrivelineModel(params, w_V0=20.0)
    m.set_inputs(T_S=0.0, brake=500.0)
    m.initialize()
    a = m.outputs()["wheel_acceleration"]
    from hm440.physics.driveline import DrivelinePhysics
    T_L = DrivelinePhysics(params.driveline).load_magnitude(20.0)
    assert a == pytest.approx(-(T_L + 500.0) / params.driveline.I_V, rel=1e-12)
    with pytest.raises(ValueError, match="brake torque"):
        m.set_inputs(brake=-1.0)
