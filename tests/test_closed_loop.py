"""Chapter 4: the sliding-mode 1-2 shift against Tables 4.2.1-4.2.2, in the
reference run (continuous control law, lambda = eta = 0 as in the thesis)
and co-simulated (sampled at 1 ms, with robustness terms), and a robustness
sweep beyond the thesis."""
import itertools
import math
from dataclasses import replace

import numpy as np
import pytest

from hm440.analysis import Run, closed_loop_metrics
from hm440.control.plant_model import shift_model_12
from hm440.control.sliding_mode import ClosedLoop12Controller, sat
from hm440.scenarios import SAMPLED_GAINS
from hm440.cosim.master import simulate
from hm440.params import DEFAULT, with_values
from hm440.reference import closed_loop, closed_loop_start, open_loop
from hm440.thesis import TABLE_4_2_2, describe, within



@pytest.fixture(scope="module")
def reference():
    cols, rows, st = closed_loop()
    run = Run(cols, rows)
    return run, closed_loop_metrics(run, st)


@pytest.fixture(scope="module")
def cosim(built):
    cols, rows = simulate(built["HM440.ssp"], ssd="ClosedLoop12")
    run = Run(cols, rows)
    return run, closed_loop_metrics(run)


def test_start_state_honours_table_4_2_1():
    """w_CR, T_S and dT_S as in the table; w_V = R_D w_CR - dT_S/k = 44.5953
    (table 44.596); w_T from the 1st-gear kinematics (0.03 % above 369.71)."""
    st = closed_loop_start(DEFAULT)
    assert st["T_S"] == 1569.8
    k, R_D = DEFAULT.driveline.k, DEFAULT.planetary.R_D
    assert k * (R_D * st["w"][5] - st["w_V"]) == pytest.approx(-121.4, abs=1e-9)
    assert st["w_V"] == pytest.approx(44.596, rel=2e-5)
    assert st["w"][1] == pytest.approx(369.71, rel=4e-4)
    assert st["w"][0] == st["w"][1]  # converter locked


def _check_shift(m, eps2_max=0.01, after_max=None):
    """The claims of hm440.thesis (2.5-3x what the runs achieve): t1 and the
    shift end within 3 ms, Table 4.2.2 per quantity (w_T, w_CR, w_V within
    0.045 %, T_S 0.003 %, dT_S 0.2 %; achieved 0.018, 0.017, 0.016, 0.0011,
    0.077 %), T_S flat after the shift (peak-to-peak within 0.6 N.m, achieved
    0.21 N.m; ``after_max`` instead where a run is known to hold more, with
    the reason at the caller); and ours: |eps1| within 0.25 % of T_S
    (achieved 0.09 %), |eps2| within eps2_max (the reference achieves 0.003
    rad/s, the sampled co-simulation 0.019 rad/s)."""
    checks = [("closed_loop.t1", m["t1"]), ("closed_loop.t_end", m["t_end"])]
    checks += [(f"closed_loop.table_4_2_2.{k}", m["state_t1"][k]) for k in TABLE_4_2_2]
    for key, ours in checks:
        assert within(key, ours), describe(key, ours)
    assert m["max_abs_eps1_rel"] <= 0.0025, f"|eps1|/T_S {m['max_abs_eps1_rel']:.3%}"
    assert m["max_abs_eps2_rad_s"] <= eps2_max, f"|eps2| {m['max_abs_eps2_rad_s']:.4g} rad/s"
    # engine torque continuous: no step above 1 % of its ~300 N.m in one ms
    # through the shift (achieved 2.07 N.m, the ramp at the end) ...
    assert m["max_engine_torque_step_Nm"] < 3.0
    # ... and into the torque held after it (2nd gear's holding torque at the
    # measured T_S, where the ramp's next sample would have been about 353.6:
    # achieved 3.19 N.m co-simulated, 0.001 in the continuous reference)
    assert m["engine_torque_step_at_end_Nm"] < 0.01 * 355.0
    # after the shift T_S is flat (Figure 4.2.3)
    pp = m["T_S_peak_to_peak_after_Nm"]
    if after_max is None:
        key = "closed_loop.T_S_peak_to_peak_after"
        assert within(key, pp), describe(key, pp)
    else:
        assert pp <= after_max, f"T_S peak-to-peak after the shift {pp:.3f} N.m"


def test_reference_reproduces_tables_4_2_1_and_4_2_2(reference):
    """Thesis: t1 = 7.248 s, Table 4.2.2 (w_T 394.72, w_CR 135.18, T_S
    1544.4, dT_S -24.5, w_V 47.600) within 0.5 %, phi = -0.0341 rad,
    Delta = 0.2968 s, shift end 7.548 s; |eps1| <= 0.25 % of T_S, |eps2| <=
    0.01 rad/s with lambda = eta = 0 (see _check_shift); phi within 2e-4 rad
    and Delta within 1e-4 s (achieved -0.03405, 0.29678: the print rounds to
    5e-5)."""
    _, m = reference
    _check_shift(m)
    for key, ours in (("closed_loop.phi", m["phi_rad"]), ("closed_loop.Delta", m["Delta_s"])):
        assert within(key, ours), describe(key, ours)


def test_cosimulation_reproduces_the_shift(cosim):
    """The same through the four FMUs and our master (ClosedLoop12.ssd),
    sampled at 1 ms with the robustness terms of SAMPLED_GAINS, from the
    same start as the reference (ClosedLoop12's .ssv files come from
    closed_loop_start)."""
    run, m = cosim
    # after the shift the sampled co-simulated loop holds a limit cycle of
    # 14.0 N.m peak-to-peak (the monolithic reference: 0.21 N.m), a known
    # limit of the co-simulated closed loop; bounded at 1.3x so that it cannot
    # grow unnoticed
    _check_shift(m, eps2_max=0.05, after_max=18.0)
    assert run["transmission.locked_LU"].min() == 1.0  # converter locked throughout
    assert run["transmission.gear"][-1] == 2


def test_the_controller_fmu_says_its_trajectory(cosim, reference):
    """Section 4.2's phi and Delta are Controller outputs (with t1), so that a
    run in any master can be checked against the thesis's (-0.0341 rad,
    0.2968 s): the co-simulation's are within the thesis's rounding and
    equal to the reference's to 2-3x what is achieved; 0 before t1."""
    run, m = cosim
    _, mr = reference
    # the co-simulated shift starts its inertia phase at the same sample; the
    # trajectory differs from the reference's by what the sampled loop
    # measures at t1 (achieved 4.3e-6 rad and 4.0e-7 s)
    LIMIT = {"phi_rad": 1e-5, "Delta_s": 1e-6}
    for key, name in (("closed_loop.phi", "phi_rad"), ("closed_loop.Delta", "Delta_s")):
        assert within(key, m[name]), describe(key, m[name])
        assert abs(m[name] - mr[name]) <= LIMIT[name], (name, m[name], mr[name])
    before = run.t < m["t1"] - 1e-9
    assert (run["controller.phi"][before] == 0.0).all() and (run["controller.t1"][before] == 0.0).all()
    assert abs(run["controller.t1"][-1] - m["t1"]) <= 1e-9  # (m["t1"]: the row of phase 2)


def test_open_loop_swings_where_the_closed_loop_is_flat(reference):
    """The open-loop 1-2 shift's T_S swings by more than 1000 N.m after its
    end; the closed loop's by 2 % of T_S at most (test above)."""
    cols, rows, _ = open_loop(stop_time=8.0)
    run = Run(cols, rows)
    from hm440.analysis import shift_metrics

    s = shift_metrics(run)[0]
    t = run.t
    after = (t >= s["end_time"]) & (t <= s["end_time"] + 0.5)
    assert np.ptp(run["transmission.shaft_torque"][after]) > 1000.0
    assert reference[1]["T_S_peak_to_peak_after_Nm"] < 50.0


def test_controller_coefficients_come_from_the_solver():
    """The controller's model is the solver's: a 5 % heavier turbine in the
    controller's model changes its coefficients accordingly."""
    heavy = with_values(DEFAULT, {"inertias.I_T": DEFAULT.inertias.I_T * 1.05})
    c = ClosedLoop12Controller(DEFAULT, model_params=heavy)
    assert c.model == shift_model_12(heavy)
    assert c.model.b_E < shift_model_12(DEFAULT).b_E


def test_phi_and_Delta_identified_from_the_simulated_slip(reference):
    """phi and Delta of eq. 4.2.4 found from the simulation, not from the
    controller's formula: the reference run's turbine slip above its 2nd-gear
    value, dw_t = w_T - G_2 w_CR, over the inertia phase [t1, t1 + 0.3 s], is
    fitted (least squares, scipy) with (A/2)(1 + cos(pi (t - t1)/Delta + phi)).
    The fit meets the thesis (phi -0.0341, Delta 0.2968; achieved -0.03402,
    0.29679), agrees with the phi and Delta the controller solved at t1
    (achieved within 3e-5 rad and 1e-5 s), fits to the tracking error
    (achieved 0.0034 rad/s), meets 4.1.2.13 at the run's own state at t1
    ((A/2)(1 + cos phi) = dw_t(t1)) and reaches zero with zero slope at
    t1 + 0.3 s (4.1.2.14, 4.1.2.19)."""
    from scipy.optimize import curve_fit

    run, m = reference
    G_2 = shift_model_12(DEFAULT).G_2
    T = DEFAULT.closed_loop.shift_time
    t = run.t
    dw_t = run["transmission.turbine_speed"] - G_2 * run["transmission.w_CR"]
    ip = (t >= m["t1"] - 1e-9) & (t <= m["t1"] + T + 1e-9)
    x = t[ip] - m["t1"]

    def f(x, A, phi, Delta):
        return 0.5 * A * (1.0 + np.cos(np.pi * x / Delta + phi))

    (A, phi, Delta), _ = curve_fit(f, x, dw_t[ip], p0=[dw_t[ip][0], 0.0, T], xtol=1e-14,
                                   ftol=1e-14)
    for key, ours in (("closed_loop.phi", phi), ("closed_loop.Delta", Delta)):
        assert within(key, ours), describe(key, ours)
    assert abs(phi - m["phi_rad"]) < 1e-4 and abs(Delta - m["Delta_s"]) < 3e-5, (
        phi, m["phi_rad"], Delta, m["Delta_s"])
    assert np.max(np.abs(f(x, A, phi, Delta) - dw_t[ip])) < 0.01
    assert 0.5 * A * (1 + np.cos(phi)) == pytest.approx(dw_t[ip][0], abs=0.02)
    assert Delta * (1 - phi / np.pi) == pytest.approx(T, abs=1e-4)  # theta = pi at t1 + T


def test_sat_of_eq_4_1_1_8():
    """Sat(S) = S/phi inside the boundary layer, Sgn(S) outside."""
    assert sat(0.5, 1.0) == 0.5 and sat(-3.0, 1.0) == -1.0 and sat(-0.2, 2.0) == -0.1
    assert sat(1.0, 1.0) == 1.0 and sat(7.0, 2.0) == 1.0


CORNERS = list(itertools.product((0.95, 1.05), (0.9, 1.1)))  # inertias x friction


def _plant(nominal, fi, ff, fc=1.0):
    inr, fr, cv = DEFAULT.inertias, DEFAULT.friction, DEFAULT.converter
    vals = {f"inertias.{n}": getattr(inr, n) * fi
            for n in ("I_E", "I_P", "I_T", "I_SI", "I_RR", "I_SR", "I_CR")}
    vals.update({"friction.mu_static": fr.mu_static * ff, "friction.mu_0": fr.mu_0 * ff,
                 "friction.mu_1": fr.mu_1 * ff})
    vals.update({f"converter.{k}": tuple(x * fc for x in getattr(cv, k))
                 for k in ("pump", "turbine", "coupling")})
    return with_values(nominal, vals)


def _mismatch_run(fi, ff, fc=1.0, estimator=None, p_LU=None, **kw):
    gains = dict(SAMPLED_GAINS)
    if estimator is not None:
        gains["mu_adaptation"] = estimator
    if p_LU is not None:
        gains["p_LU"] = p_LU
    nominal = replace(DEFAULT, closed_loop=replace(DEFAULT.closed_loop, **gains))
    cols, rows, st = closed_loop(_plant(nominal, fi, ff, fc), continuous=False,
                                 model_params=nominal, **kw)
    run = Run(cols, rows)
    return dict(closed_loop_metrics(run, st), locked_LU=float(run["transmission.locked_LU"].mean()))


@pytest.mark.parametrize("fi,ff", CORNERS)
def test_robust_to_plant_model_mismatch(fi, ff):
    """Beyond the thesis: the plant's inertias off by +-5 % and its friction
    coefficients by +-10 % from the controller's model; sampled at 1 ms with
    lambda, eta > 0 and the on-line friction estimate (the shipped gains):
    |eps1| within 0.05 % of T_S (achieved 0.010 % with lighter, 0.014 % with
    heavier inertias; the estimate cancels the friction error) and the shift
    ends at t_f = 7.549 s, or at the first decision that sees C2 locked
    before it (heavier inertias: 7.545 s, the slip closing faster than the
    lighter model expects)."""
    m = _mismatch_run(fi, ff)
    assert m["max_abs_eps1_rel"] <= 5e-4, f"|eps1|/T_S {m['max_abs_eps1_rel']:.4%}"
    first_locked = math.ceil(m["t_lock_C2"] * 1e3 - 1e-6) / 1e3
    assert m["t_end"] == pytest.approx(min(7.549, first_locked), abs=1e-9), m
    assert m["t_end"] > m["t1"] > m["t0"]


def test_the_friction_estimate_is_what_removes_a_friction_error():
    """With the estimator off, lambda and eta alone leave a 10 % friction
    error at 2.6 % (mu high) and 3.2 % (mu low) of T_S (so each corner changes
    the answer); the estimator takes both below 0.05 %."""
    off = {ff: _mismatch_run(1.0, ff, estimator=0.0)["max_abs_eps1_rel"] for ff in (0.9, 1.1)}
    for ff, e in off.items():
        assert 0.01 < e < 0.06, f"friction x{ff}, estimator off: |eps1|/T_S {e:.3%}"
    assert abs(off[0.9] - off[1.1]) > 2e-3, off  # the sign of the error matters
    on = _mismatch_run(1.0, 0.9)["max_abs_eps1_rel"]
    assert on <= 5e-4 and on < off[0.9] / 50, (on, off)


def test_converter_coefficients_are_inert_in_the_closed_loop_shift():
    """The converter is locked through section 4.2's shift (p_LU), so a
    +-10 % converter error changes nothing: the sweep leaves it out."""
    a = _mismatch_run(1.0, 1.0, fc=0.9)
    b = _mismatch_run(1.0, 1.0, fc=1.0)
    assert a["max_abs_eps1_rel"] == b["max_abs_eps1_rel"] and a["t_end"] == b["t_end"]


@pytest.mark.parametrize("term,metric", [("lambda1", "max_abs_eps1_rel"),
                                         ("eta1", "max_abs_eps1_rel"),
                                         ("lambda2", "max_abs_eps2_rad_s"),
                                         ("eta2", "max_abs_eps2_rad_s")])
def test_the_signs_of_the_robust_terms(term, metric):
    """The robust terms of eqs. 4.1.1.1-7 (lambda1, eta1) and 4.1.2.7-10
    (lambda2, eta2) tested without FMI: the sampled reference with the
    shipped gains against a 10 % friction error, estimator off (|eps1|
    2.6-3.2 % of T_S, |eps2| 19-23 rad/s); the same term with its sign
    flipped does worse in its own loop under both friction corners (achieved:
    lambda1, lambda2 flipped: the run leaves the physical range; eta1: |eps1|
    140-380 %; eta2: |eps2| +8 rad/s)."""
    from hm440.integrate import IntegrationError

    for ff in (0.9, 1.1):
        good = _mismatch_run(1.0, ff, estimator=0.0)[metric]
        flipped = dict(SAMPLED_GAINS, mu_adaptation=0.0)
        flipped[term] = -flipped[term]
        nominal = replace(DEFAULT, closed_loop=replace(DEFAULT.closed_loop, **flipped))
        try:
            cols, rows, st = closed_loop(_plant(nominal, 1.0, ff), continuous=False,
                                         model_params=nominal)
        except IntegrationError:
            continue  # unstable: worse
        bad = closed_loop_metrics(Run(cols, rows), st)[metric]
        assert bad > 1.2 * good, (term, ff, good, bad)


def test_a_slipping_lock_up_makes_the_converter_coefficients_matter():
    """Beyond the thesis: with the lock-up clutch at 0.3 MPa instead of 1.5 it
    slips through part of the shift (locked 93 % of the run) and the
    converter's coefficients reach the shaft: a +-10 % converter error moves
    |eps1| (achieved 3.33, 3.00, 2.72 % of T_S for x0.9, x1, x1.1), the shift
    still ends (7.542 s).  The controller's model assumes the converter
    locked (section 4.1), which is why |eps1| is 25x the locked case's."""
    e = {fc: _mismatch_run(1.0, 1.0, fc=fc, p_LU=3e5) for fc in (0.9, 1.0, 1.1)}
    assert 0.5 < e[1.0]["locked_LU"] < 0.99, e[1.0]["locked_LU"]
    eps = [e[fc]["max_abs_eps1_rel"] for fc in (0.9, 1.0, 1.1)]
    assert eps[0] > eps[1] + 1e-3 and eps[1] > eps[2] + 1e-3, eps  # each corner changes it
    assert all(0.01 < x < 0.06 for x in eps), eps
    assert all(abs(e[fc]["t_end"] - 7.542) <= 0.003 for fc in e), [e[fc]["t_end"] for fc in e]


def test_an_open_converter_is_outside_the_design_and_the_controller_says_so():
    """With the lock-up released (p_LU = 0) the torque reaching the gearbox is
    the converter's, not the engine's: the controller, whose model has the
    engine on the turbine (section 4.1), loses T_S (|eps1| 59 % of T_S when it
    kept on).  A documented limit of the thesis's design (docs/modelling.md).
    It notices: |eps1| beyond closed_loop.lost_fraction of T_S at three decisions
    in a row ends the closed loop with one warning, and C2 ramps to line
    pressure at the open-loop profile's rate from the pressure commanded then
    (the open-loop completion; with the converter open even that does not
    hold C2: the warning is what tells)."""
    LOST_FRACTION = DEFAULT.closed_loop.lost_fraction

    gains = dict(SAMPLED_GAINS, p_LU=0.0)
    nominal = replace(DEFAULT, closed_loop=replace(DEFAULT.closed_loop, **gains))
    cols, rows, st = closed_loop(nominal, continuous=False)
    run = Run(cols, rows)
    m = closed_loop_metrics(run, st)
    assert run["transmission.locked_LU"].max() == 0.0
    assert st["fallback"] is True
    assert [e[1] for e in st["log"]].count("fallback") == 1
    assert m["max_abs_eps1_rel"] > LOST_FRACTION  # what it saw before it gave up
    t_fb = next(e[0] for e in st["log"] if e[1] == "fallback")
    after = run.t > t_fb + 1e-9
    ol = nominal.open_loop
    ramp = np.minimum(ol.p_line, st["p_fb"] + ol.profile_12.rate * (run.t[after] - t_fb))
    assert np.allclose(run["controller.p_C2"][after], ramp, rtol=1e-12, atol=1e-6)
    assert run["controller.p_C2"][-1] == ol.p_line
    assert (run["controller.eps1"][after] == 0.0).all()


def test_a_loop_within_its_margin_never_falls_back():
    """The shipped runs stay far inside the margin: the reference and a
    measurement a sample old, told, keep the closed loop to its end."""
    for kw in ({}, {"measurement_delay": 1}):
        cols, rows, st = closed_loop(DEFAULT, continuous=False, **kw)
        assert st["fallback"] is False and "fallback" not in [e[1] for e in st["log"]]


@pytest.mark.parametrize("delay,known,limit", [(1, True, 5e-4), (2, True, 1e-3),
                                               (3, True, 1e-2), (1, False, None)])
def test_measurement_delay(delay, known, limit):
    """Beyond the thesis: the controller sees the plant 1-3 samples (1 ms)
    late.  Told the measurements' age it carries them forward with its model
    and the engine and C2 commands in effect then (_predict, its command
    histories) and the friction estimate pairs the measured C2 torque with
    the pressure it was measured under: |eps1| within about 3x the achieved
    (0.016, 0.028, 0.33 % of T_S); not told, one sample costs the 380 rad/s
    T_S loop its phase and |eps1| reaches 5.0 % (so the corner changes the
    answer and the compensation is what removes it)."""
    m = _mismatch_run(1.0, 1.0, measurement_delay=delay, delay_known=known)
    assert m["t_end"] > m["t1"] > m["t0"]
    if known:
        assert m["max_abs_eps1_rel"] <= limit, f"|eps1|/T_S {m['max_abs_eps1_rel']:.4%}"
    else:
        assert 0.01 < m["max_abs_eps1_rel"] < 0.1, f"|eps1|/T_S {m['max_abs_eps1_rel']:.4%}"


def test_measurement_delay_is_checked():
    with pytest.raises(ValueError, match="whole number"):
        closed_loop(DEFAULT, continuous=False, measurement_delay=-1)
    with pytest.raises(ValueError, match="sampled"):
        closed_loop(DEFAULT, measurement_delay=1)


def test_eq_4_2_5_as_corrected_brings_dT_SD_to_zero_in_T():
    """Eq. 4.2.5 as corrected, T = -2 dT_S(t1) / d2T_S(t1), against a
    numerical solution of the condition it encodes: d2T_SD falls linearly
    from d2T_S(t1) to zero in T, and dT_SD (dT_S(t1) plus the numerically
    integrated d2T_SD) reaches zero exactly then; T_SD is constant after.
    The printed T = 2 dT_S(t1) / T_S(t1) is a negative time (-0.032 s) here."""
    _, _, st = closed_loop(DEFAULT)
    c = ClosedLoop12Controller(DEFAULT)
    c.set_state(st)
    t1, T = st["t1"], st["T"]
    tau = np.linspace(0.0, 0.5, 50001)
    d2 = np.array([c.desired_T_S(t1 + x)[2] for x in tau])
    dT = st["dT_S1"] + np.concatenate([[0.0], np.cumsum(0.5 * (d2[1:] + d2[:-1]) * np.diff(tau))])
    root = tau[int(np.argmax(dT >= 0.0))]  # the first time dT_SD reaches zero
    assert st["dT_S1"] < 0.0 < st["dd1"]
    assert root == pytest.approx(T, abs=2e-5), (root, T)
    assert np.all(np.abs(dT[tau > T + 1e-4]) < 1e-6)  # and stays there
    flat = [c.desired_T_S(t1 + T + x)[0] for x in (0.0, 0.05, 0.2)]
    assert max(flat) - min(flat) < 1e-9
    assert 2.0 * st["dT_S1"] / st["T_S1"] < 0.0  # the printed form: no time at all


def test_decide_is_a_pure_function_of_time_measurements_and_state():
    """decide(t, meas, age, state) -> (commands, state) leaves the controller
    as it was: the same call twice gives the same commands; from a state
    handed in it continues that state; commit makes a decided state the
    controller's; the typed state refuses a field it does not have."""
    from hm440.control.sliding_mode_state import SlidingModeState
    from hm440.scenarios import closed_loop_start

    st = closed_loop_start(DEFAULT)
    c = ClosedLoop12Controller(DEFAULT)
    meas = {"shaft_torque": st["T_S"], "shaft_torque_rate": -121.4, "vehicle_acceleration": 1.0,
            "turbine_speed": st["w"][1], "w_CR": st["w"][5], "slip_C2": st["w"][1] - st["w"][3]}
    before = c.get_state()
    cmd_a, s_a = c.decide(6.9, meas)
    cmd_b, s_b = c.decide(6.9, meas)
    assert cmd_a == cmd_b and c.get_state() == before and s_a.phase == 1 and s_a.t0 == 6.9
    cmd_c, s_c = c.decide(6.901, meas, state=s_a)  # continues the decided state
    assert s_c.t0 == 6.9 and s_c.t_last == 6.901 and c.get_state() == before
    c.commit(s_a)
    assert c.get_state()["t0"] == 6.9
    with pytest.raises(AttributeError, match="no field"):
        SlidingModeState().update(phases=1)


def test_the_thesis_plan_is_not_realizable_by_this_engine():
    """Issue 16: the thesis's 1-2 controller asks for 362 N.m at 3770 rpm
    where this engine's air path gives 216 N.m.  With the realizable actuator
    (engine.actuator = "realizable") the delivered torque never exceeds the
    air path's (216 N.m), the requests wind up (far above it) and the shift
    does not track: |eps1| passes closed_loop.lost_fraction of T_S, and the controller
    gives the closed loop up with one warning (kept on, |eps1| grew beyond
    100 % of T_S) and completes the shift open loop.  The thesis's
    trajectory needs the ideal actuator; the engine-limited one
    (tests/test_engine_limited.py) plans within the limits."""
    LOST_FRACTION = DEFAULT.closed_loop.lost_fraction

    p = with_values(replace(DEFAULT, closed_loop=replace(DEFAULT.closed_loop, **SAMPLED_GAINS)),
                    {"engine.actuator": "realizable"})
    cols, rows, st = closed_loop(p, continuous=False)
    run = Run(cols, rows)
    m = closed_loop_metrics(run, st)
    t_fb = next(e[0] for e in st["log"] if e[1] == "fallback")
    closed = run.t <= t_fb
    assert run["engine.engine_torque"][closed].max() < 217.0
    assert run["controller.torque_request"][closed].max() > 300.0
    assert m["max_abs_eps1_rel"] > LOST_FRACTION
    assert st["fallback"] is True and [e[1] for e in st["log"]].count("fallback") == 1
    assert run["transmission.gear"][-1] == 2
