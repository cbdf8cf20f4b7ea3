"""Driveline of 2.3 and the road load of M6."""
import pytest

from hm440.models import DrivelineModel


def test_vehicle_inertia(params):
    assert params.driveline.I_V == pytest.approx(1644 * 0.3214 ** 2)


def test_a_stopped_car_is_never_pushed_backwards(params):
    """Zero output speed and a small positive shaft torque: the road load is
    static friction, the car stays at rest; it never rolls backwards."""
    m = DrivelineModel(params, T_S0=20.0, w_V0=0.0)
    m.set_inputs(w_o=0.0)
    m.initialize()
    for _ in range(2000):
        m.advance(1e-3)
        assert m.x[1] == 0.0
    assert m.outputs()["load_torque"] == pytest.approx(m.x[0])


def test_a_coasting_car_comes_to_rest_and_stays(params):
    """Neutral (the output turning with the wheels, no shaft wind-up): the
    road load stops the car exactly at zero speed and it stays there."""
    m = DrivelineModel(params, T_S0=0.0, w_V0=0.5)
    m.initialize()
    for _ in range(3000):
        m.set_inputs(w_o=m.x[1])
        m.advance(1e-3)
        assert m.x[1] >= 0.0
    assert m.x[1] == 0.0 and m.mode is True
    assert any(ev for ev in m.events)  # stopped at the located zero crossing


def test_enough_shaft_torque_starts_the_car(params):
    m = DrivelineModel(params, T_S0=200.0, w_V0=0.0)
    m.set_inputs(w_o=0.0)
    m.initialize()
    assert m.mode is False
    m.advance(1e-3)
    assert m.x[1] > 0.0


def test_road_load_of_eq_2_3_2(params):
    from hm440.physics.driveline import DrivelinePhysics
    d = DrivelinePhysics(params.driveline)
    w_V = 100 / 3.6 / 0.3214  # 100 km/h
    assert d.load_magnitude(w_V) == pytest.approx((158.2 + 4.479e-2 * 100 ** 2) * 0.3214)
