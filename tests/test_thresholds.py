"""Every threshold of the physics and the mode logic tested from both sides
(just below and just above it), so that a threshold moved by a few per cent
or by orders of magnitude fails: the break-away capacity of a locked clutch,
the zero-slip band in which an element counts as stuck (friction and
locking), the sprags' directions, the engine's combustion guard at and below
standstill and its firing speed, the speed limit of a model step."""
import math

import pytest

from hm440.models.powertrain import IX_TS
from hm440.physics import friction as fr
from hm440.physics.elements import SPRAG, carrier
from hm440.physics.engine import EnginePhysics
from hm440.physics.transmission import Mode


def _second_gear(params):
    """A powertrain after a 1-2 shift: C2 and B12 locked (as in test_mode_logic)."""
    from helpers import run_shift

    m, _ = run_shift(params)
    assert m.mode[0].locked == {"C2", "B12"}
    return m


@pytest.fixture(scope="module")
def second(params):
    return _second_gear(params)


@pytest.mark.parametrize("factor,stays", [(1.01, True), (0.99, False)])
def test_break_away_at_the_static_capacity(second, params, factor, stays):
    """C2 locked, its pressure set so that its static capacity -- eq. 2.2.3.1
    with N, written out here: N P mu_static A R -- is 1 % above (below) its
    reaction torque: the mode at the next step start keeps it locked
    (releases it, slipping the way its reaction pushed)."""
    m = second
    t, x = m.t, list(m.x)
    tp = m.trans
    rt = tp.evaluate(x[:6], m.mode[0], m.engine_torque(t, x), x[IX_TS], m.pressures)[1][
        "reactions"]["C2"]
    assert rt > 10.0
    c2 = params.clutches.C2
    per_pa = c2.N * params.friction.mu_static * c2.A * c2.R
    p = dict(m.pressures, C2=factor * abs(rt) / per_pa)
    mode = tp.select_mode(x[:6], m.mode[0], m.engine_torque(t, x), x[IX_TS], p)
    assert ("C2" in mode.locked) is stays
    if not stays:
        assert dict(mode.signs)["C2"] == 1.0  # the reaction's sign


@pytest.mark.parametrize("factor,stuck", [(0.5, True), (2.0, False)])
def test_the_zero_slip_band_of_the_friction_law(params, factor, stuck):
    """|slip| <= friction.slip_zero: the static coefficient; beyond: the
    dynamic law (0.1135 near zero)."""
    eps = params.friction.slip_zero
    for s in (factor * eps, -factor * eps):
        mu = fr.mu(s, params.friction)
        if stuck:
            assert mu == params.friction.mu_static
        else:
            assert mu == pytest.approx(params.friction.mu_0 + params.friction.mu_1, rel=1e-6)


@pytest.mark.parametrize("factor,locks", [(0.5, True), (2.0, False)])
def test_an_element_locks_only_inside_the_zero_slip_band(second, params, factor, locks):
    """From 2nd gear with C2 marked slipping: at a C2 slip of half (twice)
    slip_zero the mode logic tries it locked and it holds (it stays
    slipping: its slip has not reached zero)."""
    m = second
    eps = params.friction.slip_zero
    x = list(m.x)
    w = x[:6]
    w[1] += factor * eps  # w_T ahead of w_RR: slip_C2 = factor * eps
    w[2] += factor * eps  # (C1/C3's constraint w_T = w_SI kept)
    slipping = Mode(frozenset({"B12"}), m.mode[0].signs)
    mode = m.trans.select_mode(w, slipping, m.engine_torque(m.t, x), x[IX_TS], m.pressures)
    assert ("C2" in mode.locked) is locks


@pytest.mark.parametrize("name", sorted(SPRAG))
def test_each_sprag_carries_one_direction_only(name):
    """C1's sprag transmits positive torque only, C3's negative only: the
    torque of the other sign is zeroed, and of the parallel pair the element
    holding w_T = w_SI is the one whose sprag carries the reaction's sign."""
    s = SPRAG[name]
    assert fr.apply_sprag(name, 5.0 * s) == 5.0 * s
    assert fr.apply_sprag(name, -5.0 * s) == 0.0
    assert fr.apply_sprag(name, 1e-12 * s) == 1e-12 * s
    assert fr.apply_sprag(name, -1e-12 * s) == 0.0
    from hm440.physics.elements import CONSTRAINT

    assert carrier(CONSTRAINT[name], 3.0 * s) == name
    assert carrier(CONSTRAINT[name], -3.0 * s) != name


def test_no_combustion_at_or_below_standstill(params):
    """The air part of the engine torque is zero at N = 0 and for N < 0
    (no combustion backwards), whatever the charge; the friction part
    opposes rotation (negative for N > 0, positive for N < 0, zero at 0)."""
    e = EnginePhysics(params.engine)
    spark, afr = params.engine.spark_advance, params.engine.air_fuel_ratio
    for N in (0.0, -1e-9, -1.0, -50.0):
        assert e.combustion_factor(N, 70.0) == 0.0
        assert e.brake_torque(0.7, N, spark, afr, 70.0) == e.motoring_torque(N, spark, afr)
    assert e.brake_torque(0.7, 0.0, spark, afr, 70.0) == 0.0
    assert e.brake_torque(0.7, -20.0, spark, afr, 70.0) > 0.0  # friction opposes backwards rotation
    # above standstill combustion acts (at half the firing speed, half of it)
    N = 0.5 * params.engine.fire_speed
    assert e.brake_torque(0.7, N, spark, afr, 70.0) > e.motoring_torque(N, spark, afr) + 10.0
    assert e.brake_torque(0.0, 20.0, spark, afr, 70.0) < 0.0


@pytest.mark.parametrize("factor,full", [(0.99, False), (1.01, True), (1.0, True)])
def test_combustion_is_full_from_the_firing_speed(params, factor, full):
    e = EnginePhysics(params.engine)
    c = e.combustion_factor(factor * params.engine.fire_speed, 70.0)
    if full:
        assert c == 1.0
    else:
        assert 0.99 < c < 1.0  # smoothstep: 3x^2 - 2x^3 at x = 0.99


@pytest.mark.parametrize("factor,fails", [(0.99, False), (1.01, True)])
def test_a_step_fails_just_beyond_the_speed_limit(params, factor, fails):
    """A state speed at 0.99 (1.01) times SPEED_LIMIT: the step is taken
    (fails, keeping the last good state)."""
    from hm440.integrate import IntegrationError
    from hm440.models import DrivelineModel

    lim = DrivelineModel.SPEED_LIMIT
    m = DrivelineModel(params, w_V0=factor * lim / (1 + 1e-6))
    m.set_inputs(T_S=0.0)
    m.initialize()
    x0 = list(m.x)
    if fails:
        with pytest.raises(IntegrationError, match="physical limit"):
            m.advance(1e-3)
        assert list(m.x) == x0
    else:
        m.advance(1e-3)
        assert math.isfinite(m.x[0])


def test_the_rev_limiter_cuts_fuel_and_combustion_between_its_two_speeds(params):
    """Full combustion and fuel up to rev_limit (6200 rpm), linearly less to
    none at rev_cut (6500 rpm): each side of each speed; above the cut the
    engine gives only its drag (negative torque) and burns no fuel."""
    from hm440.physics.engine import EnginePhysics

    en = params.engine
    e = EnginePhysics(en)
    assert e.fuel_factor(0.99 * en.rev_limit, 70.0) == 1.0 == e.combustion_factor(en.rev_limit, 70.0)
    mid = 0.5 * (en.rev_limit + en.rev_cut)
    assert e.combustion_factor(mid, 70.0) == pytest.approx(0.5, rel=1e-12)
    assert 0.0 < e.fuel_factor(1.01 * en.rev_limit, 70.0) < 1.0
    # linear between 6200 and 6500 rpm: at 0.99 x 6500 rpm, 65 of the 300 rpm left
    assert e.fuel_factor(0.99 * en.rev_cut, 70.0) == pytest.approx(65.0 / 300.0, rel=1e-9)
    assert e.fuel_factor(en.rev_cut, 70.0) == 0.0 == e.fuel_factor(1.01 * en.rev_cut, 70.0)
    m_a, P_m = 0.6, 9.0e4
    below, above = 0.99 * en.rev_limit, 1.01 * en.rev_cut
    assert e.brake_torque(m_a, below, 20.0, 14.7, 70.0) > 100.0
    assert e.brake_torque(m_a, above, 20.0, 14.7, 70.0) == e.brake_torque(0.0, above, 20.0, 14.7, 70.0) < 0.0
    assert e.fuel_rate(P_m, above, 14.7, 70.0) == 0.0 < e.fuel_rate(P_m, below, 14.7, 70.0)
    assert e.fuel_rate(P_m, mid, 14.7, 70.0) == pytest.approx(
        0.5 * e.port_flow(P_m, mid) / 14.7, rel=1e-12)


def test_the_deceleration_fuel_cut_off_and_the_throttle_follower(params):
    """With the throttle closed (at or below idle_throttle): all fuel up to
    fuel_resume_speed (1200 rpm), linearly less to none at fuel_cut_speed
    (1600 rpm), each side of each; none of it with the throttle open a hair
    above the switch.  The follower holds the bypass from none at idle to
    idle_decel_opening from idle_decel_speed, only with the throttle closed;
    the idle PI does not wind down while the follower holds the valve.  The
    throttle passes at least its leakage; at 12 deg (the thesis's warm-up)
    the characteristic is above it, unchanged."""
    from hm440.physics.engine import EnginePhysics

    en = params.engine
    e = EnginePhysics(en)
    closed, switch, open_ = 0.0, en.idle_throttle, 1.01 * en.idle_throttle
    lo, hi = en.fuel_resume_speed, en.fuel_cut_speed
    for th in (closed, switch):
        assert e.fuel_factor(0.99 * lo, th) == 1.0 == e.fuel_factor(lo, th)
        assert 0.0 < e.fuel_factor(1.01 * lo, th) < 1.0
        assert e.fuel_factor(0.5 * (lo + hi), th) == pytest.approx(0.5, rel=1e-12)
        assert 0.0 < e.fuel_factor(0.99 * hi, th) < 1.0
        assert e.fuel_factor(hi, th) == 0.0 == e.fuel_factor(1.01 * hi, th)
        assert e.brake_torque(0.3, 1.01 * hi, 20.0, 14.7, th) == e.motoring_torque(1.01 * hi, 20.0, 14.7)
    assert e.fuel_factor(1.01 * hi, open_) == 1.0
    assert e.brake_torque(0.3, 1.01 * hi, 20.0, 14.7, open_) > e.motoring_torque(1.01 * hi, 20.0, 14.7)
    full, N_idle = en.idle_decel_speed, en.idle_speed
    assert e.decel_opening(N_idle, closed) == 0.0 < e.decel_opening(1.01 * N_idle, closed)
    assert e.decel_opening(0.99 * full, closed) < en.idle_decel_opening
    assert e.decel_opening(full, closed) == en.idle_decel_opening == e.decel_opening(2 * full, closed)
    assert e.decel_opening(2 * full, open_) == 0.0
    assert e.idle_opening(0.0, 2 * full, closed) == en.idle_decel_opening
    assert e.idle_rate(0.0, 2 * full, closed) == 0.0  # held by the follower: no wind-down
    assert e.idle_rate(0.0, 2 * full, open_) == 0.0  # (the PI saturated at 0 there)
    assert e.idle_rate(0.0, 0.9 * N_idle, closed) > 0.0
    assert e.throttle_flow(0.0) == en.throttle_leak_flow
    assert e.throttle_flow(12.0) > en.throttle_leak_flow
    assert e.throttle_flow(12.0) == pytest.approx(
        en.throttle_max_flow * (1.0 - math.cos(math.radians(1.14459 * 12.0 - 1.06))), rel=1e-15)
