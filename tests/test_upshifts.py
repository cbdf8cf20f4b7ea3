"""Issue 17: every upshift closed loop (control/upshift.py), the realizable
engine, the shift map; monolithic, with model errors and a command delay,
through the FMUs in every master, and a tip-out upshift.

What it must show: every shift completes, no flare (the turbine never more
than FLARE_LIMIT_RPM above its synchronous speed of the gear being left), no
tie-up (the off-going element never holds more than TIE_UP_LIMIT_NM against
its reaction's sign at the command), and a shift better than the open
loop's (T_S peak-to-peak after it, peak jerk)."""
import os
from dataclasses import fields, replace

import numpy as np
import pytest

from hm440.analysis import (FLARE_LIMIT_RPM, TIE_UP_LIMIT_NM, Run, lockup_events,
                             upshift_quality)
from hm440.control.plant_model import shift_model_12
from hm440.control.plant_model import upshift_model
from hm440.control.upshift_sequence import ClosedLoopUpshifts
from hm440.cosim.masters import COMMAND_DELAY, run_master
from hm440.params import DEFAULT, with_values
from hm440.profiles import PROFILES, profile
from hm440.reference import closed_loop_upshifts, open_loop
from hm440.scenarios import SAMPLED_GAINS

#: the damped vehicle (a scenario beyond the thesis), the realizable engine
BASE = with_values(replace(DEFAULT, closed_loop=replace(DEFAULT.closed_loop, **SAMPLED_GAINS)),
                   {"engine.actuator": "realizable", **PROFILES["damped"]})
DAMPED = profile("damped")
TIP_OUT = {"open_loop.t_tip_out": 5.0, "open_loop.throttle_tip_out": 20.0}


def _scaled_inertias(f):
    return replace(BASE, inertias=replace(BASE.inertias, **{
        x.name: getattr(BASE.inertias, x.name) * f for x in fields(BASE.inertias)}))


def _scaled_friction(f):
    return with_values(BASE, {"friction.mu_0": DEFAULT.friction.mu_0 * f,
                              "friction.mu_1": DEFAULT.friction.mu_1 * f,
                              "friction.mu_static": DEFAULT.friction.mu_static * f})


@pytest.fixture(scope="module")
def open_quality():
    cols, rows, _ = open_loop(DAMPED)
    return upshift_quality(Run(cols, rows))


@pytest.fixture(scope="module")
def nominal():
    cols, rows, st = closed_loop_upshifts(BASE)
    run = Run(cols, rows)
    return run, upshift_quality(run), st


def _assert_clean(q, label):
    assert [x["shift"] for x in q] == ["1-2", "2-3", "3-4"], label
    for x in q:
        assert x["flare_rpm"] <= FLARE_LIMIT_RPM, (label, x)
        assert x["tie_up_Nm"] <= TIE_UP_LIMIT_NM, (label, x)


def test_the_1_2_model_is_the_thesis_coefficients_from_the_same_solver():
    """The generic model of shift 1 is section 4.1's: dw_CR = dw_T / G_1 in
    1st gear (4.1.1.13), 4.1.2.2 in the inertia phase, b_E of 4.1.2.1 as the
    slip's engine coefficient (B12 locked: slip_C2 = dw_t)."""
    m12, up = shift_model_12(DEFAULT), upshift_model(DEFAULT, 1)
    assert up.tp_CR == pytest.approx((m12.a_E / m12.G_1, -m12.a_C2 / m12.G_1,
                                      -m12.a_S / m12.G_1), rel=1e-12)
    assert up.ip_CR == pytest.approx((0.0, m12.c_C2, -m12.c_S), rel=1e-12, abs=1e-12)
    assert up.ip_slip[0] == pytest.approx(m12.b_E, rel=1e-12)
    assert up.kappa == pytest.approx(1.0, rel=1e-12)
    # 2-3: the on-coming C3 slips backwards in 2nd (w_SI above w_T) and the
    # 1-2 band has no sprag; 3-4: direct drive, C4 slips forward
    assert upshift_model(DEFAULT, 2).sign == -1.0 and upshift_model(DEFAULT, 3).sign == 1.0


def test_every_upshift_closed_loop_completes_without_flare_or_tie_up(nominal, open_quality):
    """The 1-4 drive of chapter 3 with every upshift closed loop: the shifts
    complete (4th gear, each on-coming locked), flare and tie-up within the
    limits, T_S peak-to-peak 0.5 s after each shift below 5 % of the open
    loop's and the peak jerk below a fifth of it (the damped vehicle, both);
    T_S's ringing over 1 s after each shift within 1 N.m, monolithic (no
    master's delay; achieved 0.72, 0.47, 0.73; with T_S's end planned at t1
    only, not re-aimed, 1.68, 1.24, 0.77)."""
    run, q, st = nominal
    _assert_clean(q, "nominal")
    assert run["transmission.gear"][-1] == 4
    for c, o in zip(q, open_quality):
        assert c["T_S_peak_to_peak_after_Nm"] <= 0.05 * o["T_S_peak_to_peak_after_Nm"], (c, o)
        assert c["peak_jerk_m_s3"] <= 0.2 * o["peak_jerk_m_s3"], (c, o)
        assert c["T_S_ringing_Nm"] <= 1.0, c
    active = run["controller.torque_request_active"] > 0.5
    req = run["controller.torque_request"]
    assert np.all(req[active] <= run["engine.torque_max"][active])
    assert np.all(req[active] >= run["engine.torque_min"][active])


@pytest.mark.parametrize("label,plant,delay", [
    ("inertias +5 %", lambda: _scaled_inertias(1.05), 0.0),
    ("inertias -5 %", lambda: _scaled_inertias(0.95), 0.0),
    ("friction +10 %", lambda: _scaled_friction(1.10), 0.0),
    ("friction -10 %", lambda: _scaled_friction(0.90), 0.0),
    ("2 ms command delay", lambda: BASE, 0.002),
    pytest.param("3 ms command delay", lambda: BASE, 0.003, marks=pytest.mark.ci_only),
])
def test_every_upshift_survives_model_errors_and_delay(label, plant, delay, open_quality):
    """The plant off the controller's model (the controller keeps the
    nominal parameters) or the engine request 2 or 3 ms late: every shift
    completes, no flare, no tie-up, T_S after each shift still below 10 %
    of the open loop's swing (3 ms: |eps1| 2.8 % of T_S, the upshifts do not
    predict over a delay beyond the engine's own; 23 N.m against 572 after
    the 2-3)."""
    p = with_values(plant(), {"engine.request_delay": delay}) if delay else plant()
    cols, rows, st = closed_loop_upshifts(p, model_params=BASE)
    run = Run(cols, rows)
    q = upshift_quality(run)
    _assert_clean(q, label)
    assert run["transmission.gear"][-1] == 4
    for c, o in zip(q, open_quality):
        assert c["T_S_peak_to_peak_after_Nm"] <= 0.1 * o["T_S_peak_to_peak_after_Nm"], (label, c)


def test_a_tip_out_upshifts_by_the_map(open_quality):
    """70 deg launch, back to 20 deg at 5 s (22 mph): the map's 20-deg 1-2
    point (15 mph) is passed, so the 1-2 shift follows once the tip-out's
    surge has settled (converter locked, |dT_S/dt| <= settle_rate for
    settle_time), well below the 70-deg 32.3 mph; then 2-3 at the 20-deg
    25 mph.  Clean, and smoother than the open loop shifting by the same
    map."""
    p = with_values(BASE, TIP_OUT)
    cols, rows, st = closed_loop_upshifts(p, stop_time=16.0)
    run = Run(cols, rows)
    q = upshift_quality(run)
    assert [x["shift"] for x in q][:2] == ["1-2", "2-3"]
    for x in q:
        assert x["flare_rpm"] <= FLARE_LIMIT_RPM and x["tie_up_Nm"] <= TIE_UP_LIMIT_NM
    cmd12 = next(e[0] for e in st["log"] if e[1] == "command" and e[2] == 1)
    assert 5.0 < cmd12 and run.at("driveline.vehicle_speed_mph", cmd12) < 32.3
    oc, orow, _ = open_loop(with_values(DAMPED, {**TIP_OUT, "shift_map.in_open_loop": True}),
                            stop_time=16.0)
    qo = upshift_quality(Run(oc, orow))
    assert q[0]["peak_jerk_m_s3"] < 0.2 * qo[0]["peak_jerk_m_s3"]


def test_the_lock_up_closes_on_the_slip_without_a_shock(nominal):
    """The converter's lock-up under slip control (control/lockup.py): its
    peak jerk below every controlled shift's (achieved 1.7 m/s^3 against
    7.5, 13.2 and 12.7), T_S quiet after it (ringing 2.4 N.m within 5), and
    the engine's torque lowered while the slip closes, never below
    torque_min.  The same drive with the lock-up's pressure ramped open loop
    (lockup_control = "ramp", 0.5 s) closes with a shock: 29.8 m/s^3, more
    than any controlled shift."""
    run, q, _ = nominal
    (lu,) = lockup_events(run)
    assert lu["peak_jerk_m_s3"] < min(x["peak_jerk_m_s3"] for x in q), (lu, q)
    assert lu["T_S_ringing_Nm"] <= 5.0, lu
    during = (run.t >= lu["command_s"]) & (run.t < lu["end_time"])
    active = during & (run["controller.torque_request_active"] > 0.5)
    assert active.any()
    req = run["controller.torque_request"][active]
    assert np.all(req <= run["engine.torque_max"][active] + 1e-9)
    assert np.all(req >= run["engine.torque_min"][active] - 1e-9)
    cols, rows, _ = closed_loop_upshifts(with_values(BASE, {"shift_map.lockup_control": "ramp"}),
                                         stop_time=8.0)
    ramp = Run(cols, rows)
    (lu_ramp,) = lockup_events(ramp)
    assert lu_ramp["peak_jerk_m_s3"] > max(x["peak_jerk_m_s3"] for x in q), lu_ramp


def test_the_map_interpolates_and_keeps_the_thesis_points():
    c = ClosedLoopUpshifts(DEFAULT)
    assert [c.shift_speed(g, 70.0) for g in (1, 2, 3)] == list(DEFAULT.open_loop.upshift_mph)
    assert c.shift_speed(1, 10.0) == pytest.approx(13.5)
    assert c.shift_speed(1, 100.0) == DEFAULT.shift_map.speeds_12[-1]


#: third-party masters run once in CI (marked ci_only: not in the README's
#: test command, which keeps to about 10 min)
_THIRD = pytest.mark.ci_only
MASTERS = ["gauss-seidel", "jacobi", pytest.param("libcosim", marks=_THIRD),
           pytest.param("ecos", marks=_THIRD)]


@pytest.mark.parametrize("master", MASTERS)
def test_the_closed_loop_upshifts_ssp_in_every_master(built, master, nominal):
    """ClosedLoopUpshifts.ssp, as shipped, at 1 ms: each gear change within
    25 ms of the monolithic run (Ecos: its one-step command delay more;
    achieved: Gauss-Seidel 1 ms, Jacobi 13 ms, Ecos 20 ms on the 1-2, whose
    start waits for the surge to settle and so moves with a master's step
    order), every shift clean.  libcosim and Ecos run in CI (they need their
    libraries; elsewhere they skip with the reason)."""
    if master == "ecos":
        try:
            import ecospy  # noqa: F401
        except (ImportError, OSError) as e:
            if os.environ.get("HM440_REQUIRE_THIRD_PARTY"):
                pytest.fail(f"ecospy cannot load: {e}")
            pytest.skip(f"ecospy cannot load ({e}); apt-get install libtbb12")
    ref, _, _ = nominal
    cols, rows = run_master(master, built["ClosedLoopUpshifts.ssp"], 1e-3,
                            stop_time=float(ref.t[-1]))
    run = Run(cols, rows)
    q = upshift_quality(run)
    _assert_clean(q, master)

    def changes(r):
        g = r["controller.gear_command"]
        return r.t[np.nonzero(np.diff(g))[0] + 1]

    d = COMMAND_DELAY.get(master, 0) * 1e-3
    ours, theirs = changes(run), changes(ref)
    assert len(ours) == 3, ours
    print(master, "gear changes", ours, "reference", theirs)
    assert np.max(np.abs(ours - theirs - d)) <= 0.025, (ours, theirs)
    # T_S quiet after every shift: ringing within 2 N.m (achieved at most 0.85
    # Gauss-Seidel, 1.39 Jacobi and libcosim, 0.87 Ecos); the lock-up's peak
    # jerk below every shift's (its ringing at most 2.6 N.m, within 5)
    for x in q:
        assert x["T_S_ringing_Nm"] <= 2.0, (master, x)
    (lu,) = lockup_events(run)
    assert lu["peak_jerk_m_s3"] < min(x["peak_jerk_m_s3"] for x in q), (master, lu)
    assert lu["T_S_ringing_Nm"] <= 5.0, (master, lu)


def test_ringing_is_the_oscillation_about_the_trend():
    """analysis.ringing: a 6 Hz oscillation of 3 N.m amplitude riding on a
    quadratic drift of 12 N.m over the second reads its 6 N.m peak to peak
    (the drift removed), up to 13 % more with the wave's phase (the trend's
    fit takes a little of a wave the window does not hold whole periods of:
    it errs high); the drift alone reads nothing; a window with fewer than
    four samples is NaN."""
    from hm440.analysis import ringing

    t = np.arange(0.0, 3.0, 1e-3)
    drift = 1100.0 - 12.0 * (t - 1.0) + 2.0 * (t - 1.0) ** 2
    wave = 3.0 * np.sin(2 * np.pi * 6.0 * (t - 1.0) + 0.3)
    assert 6.0 <= ringing(t, drift + wave, 1.0) <= 6.0 * 1.14
    assert ringing(t, drift, 1.0) < 1e-9
    assert np.isnan(ringing(t, drift, 2.9985))


def test_an_upshift_that_cannot_be_planned_is_postponed_not_an_error(built, capsys):
    """ClosedLoopUpshifts.ssp (our master) on the tip-out drive with neither
    the surge damper nor the settle time, on the printed (undamped) vehicle,
    whose surge the tip-out excites.  With the loop kept on whatever it sees
    (closed_loop.lost_fraction = 1e9) the 2-3 falls due at 12.383 s while
    T_S swings through the surge, where no C3 torque hands the engine's torque
    over from B12 (the planner's NoHandover).  The Controller keeps 2nd, says
    so once (information), tries again at every decision and makes the shift
    74 ms later; the run goes on to its end (it used to stop with an FMU
    error there).  Both shifts take 3 s there (|eps1| up to 406 and 2812 N.m:
    the engine, cut to its 12 N.m, cannot steer the surge); with the default
    lost_fraction each loop is given up with one warning within 20 ms and
    completed open loop (the on-coming ramped to line pressure): 2nd and
    then 3rd engaged, each within 0.4 s of its command (achieved 0.25 and
    0.22 s)."""
    from hm440.cosim.master import simulate

    over = {"controller.open_loop.t_tip_out": 5.0, "controller.open_loop.throttle_tip_out": 20.0,
            "controller.shift_map.surge_damping": 0.0, "controller.shift_map.settle_time": 0.0,
            **{k: 0.0 for k in PROFILES["damped"]}}  # (the thesis's: no damper)
    capsys.readouterr()
    cols, rows = simulate(built["ClosedLoopUpshifts.ssp"], stop_time=16.0, logging=True,
                          overrides={**over, "controller.closed_loop.lost_fraction": 1e9})
    out = capsys.readouterr().out
    run = Run(cols, rows)
    assert run.t[-1] == pytest.approx(16.0)
    q = upshift_quality(run)
    assert [x["shift"] for x in q] == ["1-2", "2-3"]
    assert out.count("2-3 postponed: no C3 torque hands") == 1, out[-2000:]
    assert q[1]["command_s"] > 12.383
    assert "loop is lost" not in out

    cols, rows = simulate(built["ClosedLoopUpshifts.ssp"], stop_time=16.0, logging=True,
                          overrides=over)
    out = capsys.readouterr().out
    run = Run(cols, rows)
    lost = [x for x in out.splitlines() if "loop is lost" in x]
    assert [x.split(": ")[2][:3] for x in lost] == ["1-2", "2-3"], out[-2000:]
    g = run["controller.gear_command"]
    for shift in (1, 2):
        t_cmd = run.t[np.argmax(run["controller.shift_phase"] * (g == shift) > 0)]
        t_lost = float(lost[shift - 1].split("t = ")[1].split(" s")[0])
        t_gear = run.t[np.argmax(g == shift + 1)]
        assert t_lost - t_cmd <= 0.02 and t_gear - t_cmd <= 0.4, (shift, t_cmd, t_lost, t_gear)
    assert run["transmission.gear"][-1] == 3 and g[-1] == 3


def test_poor_tracking_is_said_once_a_shift(built, capsys):
    """The closed-loop upshifts with the engine's request 3 ms late track,
    but not as designed (|eps1| up to 2.8 % of T_S; 0.1 % on time): a
    warning says so once in each shift that passes 1 % of T_S at three
    decisions in a row (the 2-3 and the 3-4); on time, nothing is said."""
    from hm440.cosim.master import simulate

    capsys.readouterr()
    simulate(built["ClosedLoopUpshifts.ssp"], logging=True, stop_time=20.5)
    assert "tracks poorly" not in capsys.readouterr().out
    simulate(built["ClosedLoopUpshifts.ssp"], logging=True, stop_time=20.5,
             overrides={"engine.engine.request_delay": 0.003})
    said = [x for x in capsys.readouterr().out.splitlines() if "tracks poorly" in x]
    assert [x.split(": ")[2][:3] for x in said] == ["2-3", "3-4"], said
