"""Locked/slipping logic of 2.2.4 ("Mode logic") and lock-up at a slip zero crossing
("Integration"), on a power-on 1-2 shift of the monolithic powertrain."""
import pytest

from helpers import first_gear_powertrain, run_shift
from hm440.models.powertrain import IX_CONV, IX_E, IX_WE, IX_WL
from hm440.physics.gearbox import ELEMENTS
from hm440.physics.transmission import Mode, TransmissionPhysics


@pytest.fixture(scope="module")
def shift(params):
    return run_shift(params)


def test_sprag_overruns_then_second_clutch_locks_once(shift):
    m, history = shift
    assert history[0][1] == {"C1", "B12"}
    # C1's reaction falls to zero in the torque phase and its sprag overruns
    t_release = next(t for t, L in history if "C1" not in L)
    t_lock = next(t for t, L in history if "C2" in L)
    assert t_release < t_lock
    # C2 locks by a located zero crossing of its slip, exactly once
    c2_events = [ev for ev in m.events if "C2" in ev[1]]
    assert len(c2_events) == 1
    # and stays locked: no lock/unlock chatter with 1 ms steps
    after = [L for t, L in history if t >= t_lock]
    assert all("C2" in L and "B12" in L for L in after)
    assert history[-1][1] == {"C2", "B12"}  # 2nd gear
    assert m.outputs()["gear"] == 2


def test_locked_clutch_breaks_away_when_its_reaction_exceeds_capacity(shift, params):
    m, _ = shift
    out = m.outputs()
    rt = out["T_C2"]
    assert rt > 0
    # pressure whose static capacity is 80 % of the reaction torque
    tp = TransmissionPhysics(params)
    p_low = 0.8 * rt / tp.capacity("C2", 1.0)
    assert tp.capacity("C2", p_low) < rt
    m.set_inputs(pressures={"C2": p_low})
    m.advance(1e-3)
    assert "C2" not in m.mode[0].locked
    # it slips the way its reaction torque pushed: turbine ahead of the ring
    assert m.outputs()["slip_C2"] > 0.0


def test_several_elements_change_in_one_step(params):
    """1st gear with B12 far below its reaction and C1 slightly below: a
    simultaneous test would release both; releasing the worst first (B12)
    removes the load on C1, which then holds.  The consistent set is {C1}."""
    m = first_gear_powertrain(params)
    tp = m.trans
    w = m.x[:6]
    T_E = m.engine_torque(m.t, m.x)
    mode = m.mode[0]
    _, info = tp.evaluate(w, mode, T_E, m.x[6], m.pressures)
    rt = info["reactions"]
    p = dict(m.pressures)
    p["C1"] = 0.95 * abs(rt["C1"]) / tp.capacity("C1", 1.0)
    p["B12"] = 0.05 * abs(rt["B12"]) / tp.capacity("B12", 1.0)
    new = tp.select_mode(w, mode, T_E, m.x[6], p)
    assert new.locked == {"C1"}
    assert new.sign("B12") == (1.0 if rt["B12"] > 0 else -1.0)
    # both released when both are far below
    p["C1"] = 0.05 * abs(rt["C1"]) / tp.capacity("C1", 1.0)
    new = tp.select_mode(w, mode, T_E, m.x[6], p)
    assert new.locked == frozenset()


def test_initial_mode_from_zero_slip(params):
    """At rest, the pressurized elements lock; unpressurized ones do not."""
    tp = TransmissionPhysics(params)
    p = {n: 0.0 for n in ELEMENTS}
    p.update(C1=1e6, B12=1e6)
    mode = tp.select_mode([80.0, 0, 0, 0, 0, 0], Mode(), 100.0, 0.0, p)
    assert mode.locked == {"C1", "B12"}


def test_energy_balance_over_a_power_on_1_2_shift(shift, params):
    """Engine work = change of kinetic (and shaft spring) energy + clutch heat
    + converter loss + road-load work, within 0.5 % (ours: ~1e-7)."""
    m0 = first_gear_powertrain(params)
    x0, E0 = list(m0.x), m0.stored_energy()
    m, _ = shift
    x = m.x
    W_E = x[IX_WE] - x0[IX_WE]
    heat = sum(x[IX_E + i] - x0[IX_E + i] for i in range(len(ELEMENTS)))
    conv = x[IX_CONV] - x0[IX_CONV]
    load = x[IX_WL] - x0[IX_WL]
    dE = m.stored_energy() - E0
    assert heat > 5e3 and conv > 0 and load > 0 and W_E > 0
    residual = W_E - (dE + heat + conv + load)
    assert abs(residual) < 0.005 * W_E
    # the balance is exact up to integration error: far tighter than 0.5 %
    assert abs(residual) < 1e-5 * W_E


def test_shift_converges_with_the_step(params):
    """h = 1 ms and 0.5 ms give the same lock time and clutch energy."""

    m1, _ = run_shift(params, 1.0)
    m2, _ = run_shift(params, 1.0, h_max=0.5e-3)
    t1 = next(t for t, k in m1.events if "C2" in k)
    t2 = next(t for t, k in m2.events if "C2" in k)
    assert abs(t1 - t2) < 2e-4
    assert m1.outputs()["E_C2"] == pytest.approx(m2.outputs()["E_C2"], rel=2e-3)


def test_lockup_clutch_locks_the_converter(params):
    """p_LU ramped in 1st gear: the pump-turbine slip crosses zero, the
    lock-up clutch locks, the converter reports tc_mode 2 and engine, pump and
    turbine turn together from then on."""
    m = first_gear_powertrain(params, w_T=300.0, w_P=330.0, T_S=1500.0)
    t0 = m.t
    locked_at = None
    for _ in range(1500):
        m.set_inputs(pressures={"LU": min(8e5, 2e6 * (m.t - t0))})
        m.advance(1e-3)
        if locked_at is None and "LU" in m.mode[0].locked:
            locked_at = m.t
        if locked_at is not None:
            assert "LU" in m.mode[0].locked
            o = m.outputs()
            assert o["tc_mode"] == 2
            assert abs(o["engine_speed"] - o["turbine_speed"]) < 1e-8
    assert locked_at is not None
    assert any("LU" in keys for _, keys in m.events)
    assert m.outputs()["E_LU"] > 0.0


def test_lockup_projection_preserves_generalized_momentum(params):
    """w+ = P w satisfies the new constraint, and for every speed vector v
    admissible under it, v' M w+ = v' M w (an inelastic lock-up)."""
    import numpy as np

    from hm440.physics.gearbox import SLIP_ROWS, GearboxSolver
    from hm440.physics.planetary import constraint_rows

    s = GearboxSolver(params)
    locked = {"C2", "B12"}
    P = np.array(s.projector(locked))
    M = np.diag(s.M)
    G = np.array([SLIP_ROWS["C2"], SLIP_ROWS["B12"]] + constraint_rows(params.planetary))
    rng = np.random.default_rng(3)
    # a state satisfying only the planetary constraints and B12, C2 slipping
    w = np.array(s.kinematic_speeds({"C1", "B12"}, 300.0))
    w[0] = 350.0
    w_plus = P @ w
    assert np.allclose(G @ w_plus, 0.0, atol=1e-9)
    null = np.linalg.svd(G)[2][G.shape[0]:]
    for _ in range(5):
        v = null.T @ rng.normal(size=null.shape[0])
        assert v @ M @ w_plus == pytest.approx(v @ M @ w, rel=1e-12)
    assert s.kinetic_energy(list(w_plus)) < s.kinetic_energy(list(w))


def test_friction_elements_as_data():
    """One element list (hm440.physics.elements) for gearbox, mode logic,
    guards and kernels: C1 and C3 share the w_T = w_SI constraint and one
    slip row (eq. 2.2.3.6); their sprags carry opposite signs (section 2.2.4:
    C1 positive torque only, C3 negative only), so a locked C13 is held by
    C1 for a non-negative reaction and by C3 for a negative one; every other
    element is a constraint of its own."""
    from hm440.physics import elements as el

    assert el.ELEMENTS == ("C1", "C2", "C3", "C4", "B12", "BR", "LU")  # the contract's order
    assert el.MEMBERS["C13"] == ("C1", "C3")
    for c, members in el.MEMBERS.items():
        assert len({el.BY_NAME[n].slip_row for n in members}) == 1, c
    assert el.SPRAG == {"C1": 1.0, "C3": -1.0}
    assert el.carrier("C13", 5.0) == "C1" and el.carrier("C13", 0.0) == "C1"
    assert el.carrier("C13", -5.0) == "C3"
    assert all(el.carrier(n, -1.0) == n for n in ("C2", "C4", "B12", "BR", "LU"))
    assert el.GEARBOX == ("C1", "C2", "C3", "C4", "B12", "BR")
    with pytest.raises(ValueError, match="C1 and C3 share one constraint"):
        from hm440.physics.gearbox import GearboxSolver
        from hm440.params import DEFAULT
        GearboxSolver(DEFAULT).solve({"C1", "C3"}, [0.0] * 6)


def test_clutch_valves_rate_limit_and_quantize_the_pressures(params):
    """params.Valves (ours): each pressure follows its command at most rate h
    per step, in steps of resolution; ideal valves (the default) give the
    command itself."""
    import math

    from hm440.params import Valves
    from hm440.physics.transmission import valve_pressures

    cmd = {"C2": 1.234e6, "C1": 0.0}
    assert valve_pressures({"C2": 0.0}, cmd, 1e-3, Valves()) == cmd
    v = Valves(rate=1e7, resolution=5e4)
    p = valve_pressures({"C2": 1.0e6, "C1": 2e4}, cmd, 1e-3, v)
    assert p["C2"] == 1.0e6 + 1e4  # rate-limited: 10 kPa in 1 ms
    assert p["C1"] == 1e4  # towards 0 at the same rate
    assert valve_pressures(cmd, cmd, math.inf, v)["C2"] == 1.25e6  # quantized to 50 kPa


def test_slow_valves_spoil_the_closed_loop_shift(params):
    """A 5 MPa/s valve cannot follow the sliding-mode controller's p_C2 in the
    inertia phase: the plant's |eps1| grows from 0.012 % to 5.4 % of T_S
    (a 10 MPa/s valve changes nothing); a 50 kPa resolution costs 0.2 %."""
    from dataclasses import replace

    from hm440.analysis import Run, closed_loop_metrics
    from hm440.params import with_values
    from hm440.reference import closed_loop
    from hm440.scenarios import SAMPLED_GAINS

    base = replace(params, closed_loop=replace(params.closed_loop, **SAMPLED_GAINS))

    def eps(**v):
        c, r, st = closed_loop(with_values(base, {f"valves.{k}": x for k, x in v.items()}),
                               continuous=False)
        return closed_loop_metrics(Run(c, r), st)["max_abs_eps1_true_rel"]
    ideal = eps()
    assert ideal < 3e-4
    assert eps(rate=1e7) == pytest.approx(ideal, rel=1e-6)
    assert 0.02 < eps(rate=5e6) < 0.1
    assert 1e-3 < eps(resolution=5e4) < 5e-3
