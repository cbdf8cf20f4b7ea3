"""Downshifts (docs/modelling.md, "Downshifts"): the open-loop controller's
shift map with downshift lines and hysteresis, a coast from 70 mph to rest
through 4-3-2-1, and the kick-downs (single and skip shifts) at wide open
throttle; monolithic, on the damped vehicle (a scenario beyond the thesis)."""
import numpy as np
import pytest

from hm440.analysis import Run, shift_metrics, upshift_quality
from hm440.control.schedule import DOWNSHIFT, OpenLoopController, map_speed
from hm440.params import DEFAULT, RPM, check, with_values
from hm440.profiles import profile
from hm440.reference import open_loop

DAMPED = profile("damped")
IDLE = DEFAULT.engine.idle_speed
#: closed throttle, the driver braking (800 N.m at the wheels) from 1 s
COAST = {"open_loop.throttle_warmup": 0.0, "open_loop.t_warmup": 1e9,
         "open_loop.t_brake": 1.0, "open_loop.brake_torque": 800.0}
#: cruising at 20 deg, the throttle floored (90 deg) at 2 s; the open-loop downshifts
KICK = {"open_loop.throttle_warmup": 20.0, "open_loop.t_warmup": 2.0,
        "open_loop.throttle": 90.0, "shift_map.downshift_control": "open"}
#: the same, the power-on downshifts closed loop
CLOSED = {**KICK, "shift_map.downshift_control": "closed"}
_runs = {}


def run(vals, gear0, v0, stop):
    key = (tuple(sorted(vals.items())), gear0, v0, stop)
    if key not in _runs:
        c, r, log = open_loop(with_values(DAMPED, vals), stop_time=stop, gear0=gear0, v0_mph=v0)
        _runs[key] = (Run(c, r), log)
    return _runs[key]


def test_the_downshift_lines_keep_their_hysteresis():
    """Each downshift line lies at least shift_map.hysteresis below its
    upshift line at every throttle point (and below chapter 3's fixed points):
    the defaults pass, a line moved into the gap is refused by name."""
    check(DEFAULT)
    sm = DEFAULT.shift_map
    for k in (1, 2, 3):
        for th in sm.throttle:
            assert map_speed(sm, k, th) - map_speed(sm, k + 1, th, down=True) >= sm.hysteresis
    bad = with_values(DEFAULT, {"shift_map.speeds_32": (14.0, 18.0, 27.0, 50.0, 54.0)})
    with pytest.raises(ValueError, match=r"shift_map.speeds_32 = 50 mph at 70 deg"):
        check(bad)


def test_a_coast_from_70_mph_to_rest_goes_4_3_2_1():
    """From 70 mph in 4th, throttle closed, braking: the controller shifts
    4-3, 3-2, 2-1 at the map's closed-throttle points, the car stops in 1st
    (creeping against the brake), the engine never stalls nor overspeeds,
    and ends idling.  Each downshift and the converter's load rising as the
    car slows load the idling engine; the idle spark reserve answers at the
    next firing and the idle air follows: the engine stays within 10 rpm
    (1.5 %) of its 650 rpm idle from the first downshift on (measured: 643
    rpm at the lowest, at the 4-3)."""
    r, log = run(COAST, 4, 70.0, 25.0)
    downs = [(e[0], e[2]) for e in log if e[1] == "down_end"]
    assert [g for _, g in downs] == [3, 2, 1]
    cmds = [e for e in log if e[1] == "down_command"]
    sm = DAMPED.shift_map
    for (t, _, g), line in zip(cmds, (sm.speeds_43[0], sm.speeds_32[0], sm.speeds_21[0])):
        v = r.at("driveline.vehicle_speed_mph", t)
        assert line - 0.05 < v <= line, (g, v, line)  # within one sample of the line
    assert not any(e[1] in ("command", "end") for e in log)  # no upshift: no hunting
    gear = r["transmission.gear"]
    assert [int(g) for g in gear[np.r_[True, np.diff(gear) != 0]] if g != 0] == [4, 3, 2, 1]
    t, w_E = r.t, r["transmission.engine_speed"]
    assert w_E.max() < DAMPED.engine.rev_limit
    assert w_E[t >= downs[0][0] - 0.2].min() > IDLE - 10 * RPM  # (no stall, no lugging)
    assert r["driveline.vehicle_speed_mph"][-1] == 0.0 and gear[-1] == 1
    assert abs(w_E[-1] - IDLE) < 5 * RPM
    q = {s["shift"]: s for s in upshift_quality(r, shift_metrics(r))}
    assert set(q) == {"4-3", "3-2", "2-1"}
    assert q["3-2"]["oncoming_energy_kJ"] > 0.0  # the 1-2 band, slipping in
    assert all(np.isfinite(v) for s in q.values() for v in s.values() if not isinstance(v, str))


@pytest.mark.ci_only
def test_without_the_idle_spark_reserve_the_coasting_engine_dips_and_hunts():
    """The same coast with the spark reserve off (idle_spark_retard = 0):
    the idle air alone, at the same gains, lets the engine fall more than
    40 rpm under its idle when 1st takes up the drive and overshoot more
    than 60 rpm over it (measured: 584 and 775 rpm)."""
    r, _ = run({**COAST, "engine.idle_spark_retard": 0.0, "engine.idle_spark_gain": 0.0},
               4, 70.0, 25.0)
    t, w_E = r.t, r["transmission.engine_speed"]
    late = w_E[t >= 16.0]
    assert late.min() < IDLE - 40 * RPM and late.max() > IDLE + 60 * RPM


@pytest.mark.parametrize("gear0,v0,target", [(4, 50.0, 3), (4, 45.0, 2), (3, 40.0, 2),
                                              (3, 25.0, 1), (2, 20.0, 1)])
def test_kick_down_single_and_skip_shifts(gear0, v0, target):
    """Floored at 2 s, the controller shifts down to the lowest gear whose
    kick-down point (the 90 deg end of the downshift lines) is above the
    speed: 4-3 at 50 mph, 4-2 at 45, 3-2 at 40, 3-1 at 25, 2-1 at 20; the
    gear is reached within 0.3 s and the engine stays under its rev limit."""
    r, log = run(KICK, gear0, v0, 4.0)
    cmd = [e for e in log if e[1] == "down_command"]
    end = [e for e in log if e[1] == "down_end"]
    assert len(cmd) == 1 and cmd[0][0] == pytest.approx(2.0) and cmd[0][2] == gear0
    assert len(end) == 1 and end[0][2] == target
    gear = r["transmission.gear"]
    reached = r.t[(r.t >= 2.0) & (gear == target)]
    assert reached.size and reached[0] < 2.3
    assert r["transmission.engine_speed"].max() < DAMPED.engine.rev_limit
    phase = r["controller.shift_phase"]
    assert set(np.unique(phase[(r.t >= 2.0) & (r.t < end[0][0])])) == {DOWNSHIFT}


def test_the_downshift_vents_the_offgoing_and_fills_the_band():
    """The pressures of a 3-2 downshift: C3 (off-going) vented linearly over
    shift_map.down_release, the 1-2 band (no sprag) along
    open_loop.profile_down, C2 held, and C1 (2nd applies it, its sprag
    overrunning there) at line once 2nd's elements have locked (floored at 2
    s in 3rd at 40 mph)."""
    ctl = OpenLoopController(with_values(DAMPED, KICK), gear=3)
    meas = {"vehicle_speed_mph": 40.0, **{f"locked_{n}": n in ("C2", "C3") for n in
                                          ("C1", "C2", "C3", "C4", "B12", "BR", "LU")},
            **{f"T_{n}": 0.0 for n in ("C1", "C2", "C3", "C4", "B12", "BR", "LU")}}
    ctl.step(1.9, meas)
    assert ctl.phase == 0
    ol, T = DAMPED.open_loop, DAMPED.shift_map.down_release
    p0 = ctl.step(2.0, meas)["pressures"]
    p1 = ctl.step(2.0 + 0.5 * T, meas)["pressures"]
    assert ctl.phase == DOWNSHIFT and ctl.target == 2
    assert p0["C3"] == ol.p_line and p1["C3"] == pytest.approx(0.5 * ol.p_line)
    assert p0["B12"] == ol.profile_down.p_fill
    assert p1["B12"] == pytest.approx(ol.profile_down.pressure(0.5 * T))
    assert p0["C1"] == p1["C1"] == 0.0 and p1["C2"] == ol.p_line
    assert ctl.step(2.0 + T, meas)["pressures"]["C3"] == 0.0
    meas.update(locked_C3=False, locked_B12=True)
    assert ctl.step(2.0 + 1.1 * T, meas)["pressures"]["C1"] == ol.p_line


def test_a_skip_downshift_vents_what_would_catch_the_gear_between():
    """4-2 (floored in 4th at 45 mph): C3, applied in 4th with its sprag
    overrunning, is vented at the command and C1 (2nd applies it for its
    sprag) waits for 2nd's elements to lock; without that their sprags
    catch 3rd on the way down (the gear passes through 3rd: measured a 365
    m/s3 jerk).  Open and closed loop, the gear goes 4, none, 2."""
    for vals in (KICK, CLOSED):
        r, log = run(vals, 4, 45.0, 4.0)
        gear = r["transmission.gear"][r.t >= 1.9]
        seen = [int(g) for g in gear[np.r_[True, np.diff(gear) != 0]]]
        assert seen == [4, 0, 2], (vals["shift_map.downshift_control"], seen)


def test_no_kick_down_right_after_an_upshift():
    """The shift timer: floored 1 s after a 2-3 upshift ended the controller
    stays in 3rd; once shift_map.min_time_in_gear has passed it kicks down."""
    p = with_values(DAMPED, KICK)
    ctl = OpenLoopController(p, gear=3)
    ctl.last_end, ctl.last_dir = 1.5, +1  # a 2-3 upshift ended at 1.5 s
    meas = {"vehicle_speed_mph": 40.0, **{f"locked_{n}": n in ("C2", "C3") for n in
                                          ("C1", "C2", "C3", "C4", "B12", "BR", "LU")},
            **{f"T_{n}": 0.0 for n in ("C1", "C2", "C3", "C4", "B12", "BR", "LU")}}
    T = p.shift_map.min_time_in_gear
    ctl.step(2.5, meas)  # floored from 2 s, 1 s after the upshift
    assert ctl.phase == 0 and ctl.gear == 3
    ctl.step(1.5 + T - 0.01, meas)
    assert ctl.phase == 0
    ctl.step(1.5 + T, meas)
    assert ctl.phase == DOWNSHIFT and ctl.target == 2


@pytest.mark.parametrize("gear0,v0,target,on", [(4, 50.0, 3, "C3"), (3, 40.0, 2, "B12"),
                                                 (2, 20.0, 1, "C1"), (4, 45.0, 2, "B12")])
def test_closed_loop_power_on_downshifts(gear0, v0, target, on):
    """Floored at 2 s, the single kick-downs 4-3, 3-2, 2-1 and the skip 4-2
    (4th and 2nd share C2) with the
    off-going element's torque shaping the on-coming's slip to zero
    (shift_map.downshift_control = "closed"): the on-coming's slip follows its
    plan within 5 % of where it started, the gear reached, the flare at most
    50 rpm, no tie-up, the peak jerk below the open loop's, the engine under
    its rev limit."""
    q = {}
    r, _ = run(CLOSED, gear0, v0, 4.0)
    t, s = r.t, r[f"transmission.slip_{on}"]
    s0, D = s[np.searchsorted(t, 2.0)], DAMPED.shift_map.down_slip_time
    x = np.clip((t - 2.0) / D, 0.0, 1.0)
    plan = (t >= 2.0) & (t <= 2.0 + D)
    s_D = s0 * (1.0 - x ** 3 * (10.0 - 15.0 * x + 6.0 * x * x))
    assert np.max(np.abs(s - s_D)[plan]) <= 0.05 * abs(s0)
    for name, vals in (("open", KICK), ("closed", CLOSED)):
        r, log = run(vals, gear0, v0, 4.0)
        end = [e for e in log if e[1] == "down_end"]
        assert len(end) == 1 and end[0][2] == target, name
        assert r["transmission.engine_speed"].max() < DAMPED.engine.rev_limit
        (q[name],) = upshift_quality(r, shift_metrics(r))
    print({k: {m: round(v, 2) for m, v in s.items() if not isinstance(v, str)}
           for k, s in q.items()})
    assert q["closed"]["flare_rpm"] <= 50.0 and q["closed"]["tie_up_Nm"] <= 1.0
    assert q["closed"]["peak_jerk_m_s3"] < q["open"]["peak_jerk_m_s3"]


@pytest.mark.parametrize("change", [{"open_loop.t_tip_out": 2.15, "open_loop.throttle_tip_out": 5.0},
                                    {"shift_map.down_max_time": 0.15}])
def test_a_closed_loop_downshift_never_leaves_the_gearbox_in_neutral(change):
    """The floored 3-2 closed loop, the driver lifting 0.15 s into it (or
    its plan cut short by down_max_time): the inertia phase ends at once
    (without it the gearbox stays in neutral: the engine, lifted to 5 deg,
    never brings the turbine to 2nd's speed),
    the band applied, the off-going vented; 2nd gear is reached within
    0.3 s of that instant."""
    r, log = run({**CLOSED, **change}, 3, 40.0, 4.0)
    end = [e for e in log if e[1] == "down_end"]
    assert len(end) == 1 and end[0][2] == 2
    gear = r["transmission.gear"]
    reached = r.t[(r.t >= 2.0) & (gear == 2)]
    assert reached.size and reached[0] < 2.15 + 0.3
