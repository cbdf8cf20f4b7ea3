"""Beyond the thesis's one run: the engine at closed throttle, at standstill,
stalled and restarted; part throttle; a long run's energy balance.  Each
scenario asserts physics (speeds never negative, idle held, the car never
rolls back, no growing ringing), monolithic and (for two) co-simulated.

The scenarios are the open-loop controller's with its driver changed
(``open_loop.throttle_warmup``, ``t_warmup``, ``throttle``, ``t_tip_out``,
``throttle_tip_out``): the same parameters in the Controller FMU.  They run
on the ``damped`` parameter profile (the shaft damper and the flat stall
curve), as every scenario beyond the thesis does.
"""
import math

import numpy as np
import pytest

from hm440.analysis import Run
from hm440.models import PowertrainModel
from hm440.models.powertrain import IX_CONV, IX_E, IX_WE, IX_WL
from hm440.params import DEFAULT, RPM, with_values
from hm440.profiles import PROFILES, profile
from hm440.physics.engine import EnginePhysics
from hm440.reference import open_loop

IDLE = DEFAULT.engine.idle_speed
DAMPED = profile("damped")
SCENARIOS = {
    # 70 deg launch, throttle closed at 4 s (12.5 mph, 1st gear)
    "tip-out in 1st": ({"open_loop.t_tip_out": 4.0, "open_loop.throttle_tip_out": 0.0}, 40.0),
    # the same, and the driver brakes (400 N.m at the wheels) from 10 s
    "tip-out in 1st and brake": ({"open_loop.t_tip_out": 4.0, "open_loop.throttle_tip_out": 0.0,
                                  "open_loop.t_brake": 10.0, "open_loop.brake_torque": 400.0},
                                 30.0),
    # closed at 8 s, after the 1-2 shift (40 mph, 2nd gear)
    "tip-out in 2nd": ({"open_loop.t_tip_out": 8.0, "open_loop.throttle_tip_out": 0.0}, 30.0),
    # 0 deg from rest, 1st gear applied, 60 s
    "closed throttle from rest": ({"open_loop.throttle_warmup": 0.0, "open_loop.t_warmup": 1e9},
                                  60.0),
    # 30 deg part throttle through the shift schedule
    "part throttle 30 deg": ({"open_loop.throttle": 30.0}, 60.0),
    # standing in gear at idle, the brake held for 20 s, released with 70 deg
    "launch from standing": ({"open_loop.throttle_warmup": 0.0, "open_loop.t_warmup": 20.0,
                              "open_loop.t_brake": 0.0, "open_loop.t_release": 20.0,
                              "open_loop.brake_torque": 1000.0}, 26.0),
    # standing in gear at idle, the brake held (1000 N.m at the wheels), two minutes
    "held at rest": ({"open_loop.throttle_warmup": 0.0, "open_loop.t_warmup": 1e9,
                      "open_loop.t_brake": 0.0, "open_loop.brake_torque": 1000.0}, 70.0),
}
_runs = {}


def scenario(name):
    if name not in _runs:
        vals, stop = SCENARIOS[name]
        cols, rows, log = open_loop(with_values(DAMPED, vals), stop_time=stop)
        _runs[name] = (Run(cols, rows), log)
    return _runs[name]


def test_engine_drag_opposes_rotation_and_vanishes_at_standstill():
    e = EnginePhysics(DEFAULT.engine)
    s, af = DEFAULT.engine.spark_advance, DEFAULT.engine.air_fuel_ratio
    assert e.brake_torque(0.3, 0.0, s, af, 70.0) == 0.0  # no combustion, no drag at rest
    for N in (0.5, 5.0, 50.0, 300.0):
        assert e.brake_torque(0.0, N, s, af, 70.0) < 0.0 < e.brake_torque(0.0, -N, s, af, 70.0)
        assert e.brake_torque(0.0, -N, s, af, 70.0) == pytest.approx(-e.brake_torque(0.0, N, s, af, 70.0))
    # continuous through zero (no chattering): |T| <= its slope times |N|
    slope = abs(e.brake_torque(0.0, 1e-3, s, af, 70.0)) / 1e-3
    assert slope == pytest.approx(37.2 / DEFAULT.engine.drag_speed, rel=0.1)
    # the thesis's engine above 400 rpm: the regression, to 1e-5 N.m
    for N in (400 * RPM, 2000 * RPM, 5000 * RPM):
        for m_a in (0.0, 0.3, 0.7):
            assert abs(e.brake_torque(m_a, N, s, af, 70.0) - e.indicated_torque(m_a, N, s, af)) < 1e-5


def test_tip_out_in_first_idles_and_never_rolls_back():
    r, log = scenario("tip-out in 1st")
    w_E, w_V, t = r["transmission.engine_speed"], r["driveline.wheel_speed"], r.t
    assert w_E.min() > 500 * RPM  # the idle air catches the engine: no stall
    assert np.all(w_V >= 0.0)
    after = t > 15.0
    assert np.all(np.abs(w_E[after] - IDLE) < 10 * RPM), w_E[after].min() / RPM
    assert not any(e[1] == "command" for e in log)  # no upshift while coasting
    # the car coasts down towards the creep speed the idling converter holds
    v = r["driveline.vehicle_speed_mph"]
    assert v[t > 4.5].max() > 13.0 and v[-1] < 7.0 and np.all(np.diff(v[t > 10.0]) < 1e-3)


def test_tip_out_in_first_brake_to_a_stop_engine_idles():
    """Tip-out, coast, brake: the car stops at a located zero crossing and
    stays (the brake and the static road load hold the idling converter's
    creep torque), never rolls back; the engine idles against the stalled
    converter.

    Known model limit (docs/modelling.md, "Torque converter" and "Driveline and
    road load"): held at rest, the gearbox
    rings on the undamped shaft with slowly growing amplitude (20 N.m p-p
    after the stop, 180 N.m after a minute): the thesis's turbine polynomial
    has dT_T/dw_T = c2 w_P > 0 for w_T below 0.029 w_P, a slight negative
    damping right at stall, and the thesis's driveline has no damping.  Pinned
    here (regression, not thesis) at what the first 10 s after the stop reach."""
    r, log = scenario("tip-out in 1st and brake")
    t, w_V, w_E = r.t, r["driveline.wheel_speed"], r["transmission.engine_speed"]
    assert np.all(w_V >= 0.0) and w_E.min() > 500 * RPM
    stop = float(t[np.argmax((w_V == 0.0) & (t > 10.0))])
    assert 10.0 < stop < 25.0
    assert np.all(w_V[t >= stop] == 0.0)
    assert np.all(np.abs(w_E[t > stop + 3.0] - IDLE) < 10 * RPM)
    T_S = r["transmission.shaft_torque"][t > stop]
    assert 0.0 < T_S.min() and T_S.max() < 400.0 + 50.8  # held: the brake never slips
    assert np.ptp(r["transmission.shaft_torque"][t > 27.0]) < 40.0  # measured 27.4 N.m


def test_tip_out_in_second_brakes_with_the_engine():
    """The throttle closed in 2nd at 3020 rpm: the wheels drive the engine;
    the manifold falls into the published range of deceleration vacuum (23-27
    inHg, 10-23 kPa; achieved 12.4-13.3 kPa: the plate's leakage and the
    throttle follower) instead of being pumped down to 34 Pa; above
    fuel_cut_speed no fuel (the engine gives its friction and pumping torque
    alone); as it slows below that speed the fuel comes back (86 % at the
    end, 1257 rpm); no ringing left."""
    from hm440.analysis import ringing

    r, log = scenario("tip-out in 2nd")
    t = r.t
    w_E, T_S = r["transmission.engine_speed"], r["transmission.shaft_torque"]
    assert [e[1] for e in log] == ["command", "torque_phase_end", "end"]  # 1-2 only
    late = t > 10.0
    assert w_E.min() > 600 * RPM
    assert np.all(T_S[late] < 0.0)  # the wheels drive the engine (overrun, coupling)
    assert np.all(np.diff(r["driveline.vehicle_speed_mph"][late]) < 0.0)
    assert np.all(r["engine.manifold_pressure"][t >= 8.0] >= 10e3)  # from the tip-out on
    en, e = DEFAULT.engine, EnginePhysics(DEFAULT.engine)
    T_E = r["engine.engine_torque"]
    motoring = np.array([e.motoring_torque(N, en.spark_advance, en.air_fuel_ratio) for N in w_E])
    cut = late & (w_E > en.fuel_cut_speed)
    assert cut.any() and np.all(np.abs(T_E[cut] - motoring[cut]) < 1e-9)
    back = late & (w_E < en.fuel_cut_speed)  # fuel coming back as the engine slows
    assert back.any() and np.all(T_E[back] > motoring[back])
    assert T_E[-1] > motoring[-1] + 20.0  # (1257 rpm at the end: 86 % fuelled)
    assert ringing(t, T_S, 25.0, t[-1] - 25.0) < 5.0  # no ringing left (the fuel's return is a trend)


def test_sixty_seconds_at_closed_throttle_idle_and_creep():
    r, _ = scenario("closed throttle from rest")
    t, w_E = r.t, r["transmission.engine_speed"]
    assert w_E.min() > 500 * RPM and np.all(r["driveline.wheel_speed"] >= 0.0)
    last = t > 50.0
    assert np.all(np.abs(w_E[last] - IDLE) < 1 * RPM)
    v = r["driveline.vehicle_speed_mph"][last]
    assert 3.0 < v.mean() < 8.0 and np.ptp(v) < 0.01  # a steady creep
    # no growing or undamped ringing: the shaft torque settles
    T_S = r["transmission.shaft_torque"]
    assert np.ptp(T_S[last]) < 1.0 < np.ptp(T_S[(t > 0.0) & (t < 10.0)])
    assert r["engine.manifold_pressure"][last].min() > 15e3  # idle air, not 34 Pa


@pytest.mark.ci_only
def test_held_at_rest_in_gear_the_shaft_settles():
    """Standing in 1st at idle with the brake held for 70 s: on the damped
    vehicle the shaft's ringing decays and is gone after 60 s (peak-to-peak
    at most 5 N.m; what is left is the idle's trend)."""
    r, _ = scenario("held at rest")
    t, T_S = r.t, r["transmission.shaft_torque"]
    assert np.all(r["driveline.wheel_speed"] == 0.0)  # the brake holds it
    assert np.all(np.abs(r["transmission.engine_speed"][t > 30.0] - IDLE) < 1 * RPM)
    pp = [np.ptp(T_S[(t >= a) & (t < a + 5.0)]) for a in (0.5, 10.0, 30.0)]
    assert pp[0] > 20.0 * pp[1] and pp[1] > pp[2]  # decaying from the start's swing
    assert np.ptp(T_S[t >= 60.0]) <= 5.0


def test_launch_from_standing_never_turns_the_turbine_backwards():
    """Standing in 1st at idle, the brake held, the shaft wound up by the
    creep torque; at 20 s the brake is released and the throttle opened to
    70 deg: the turbine never turns backwards and the car pulls away into the
    1-2 shift (on the printed model the turbine runs back to about -45 rpm
    there: the shaft's rebound is undamped)."""
    r, log = scenario("launch from standing")
    t, w_T = r.t, r["transmission.turbine_speed"]
    go = t >= 20.0
    assert np.all(r["driveline.wheel_speed"][t < 20.0] == 0.0)
    assert w_T[go].min() >= -1e-4  # rad/s: the decayed ringing's last trace, nothing more
    assert w_T[go][-1] > 100.0 and any(e[1] == "end" and e[2] == 1 for e in log)
    T_S = r["transmission.shaft_torque"]
    assert np.ptp(T_S[(t >= 18.0) & (t < 20.0)]) < 0.1  # standing: settled


@pytest.mark.ci_only
def test_held_at_rest_the_printed_model_rings_on():
    """The same on the thesis's printed model (undamped shaft, the turbine
    curve rising near stall): the ringing does not decay (about 280 N.m
    peak-to-peak at 10-20 s, still 190 after 60 s and 190 after two minutes),
    the reason for the damped profile."""
    vals, stop = SCENARIOS["held at rest"]
    cols, rows, _ = open_loop(with_values(DEFAULT, vals), stop_time=stop)
    r = Run(cols, rows)
    t, T_S = r.t, r["transmission.shaft_torque"]
    assert np.ptp(T_S[t >= 60.0]) > 0.5 * np.ptp(T_S[(t >= 10.0) & (t < 20.0)]) > 50.0


def test_part_throttle_shifts_through_the_schedule():
    r, log = scenario("part throttle 30 deg")
    ends = [e for e in log if e[1] == "end"]
    assert [e[2] for e in ends] == [1, 2]  # 1-2 and 2-3 done; 70.5 mph not reached in 60 s
    cmds = [e[0] for e in log if e[1] == "command"]
    for c, mph in zip(cmds, DEFAULT.open_loop.upshift_mph):
        assert r.at("driveline.vehicle_speed_mph", c) == pytest.approx(mph, abs=0.01)
    assert r["transmission.engine_speed"].min() > 600 * RPM


def test_stalled_engine_stays_stopped_restarts_when_driven_or_started():
    """Engine at rest, car at rest, throttle closed: it stays at rest
    (stalled, zero torque, never backwards).  With the starter on it cranks,
    fires and idles.  Stopped in gear with the car rolling at 10 mph: the
    converter drives it up until it fires and idles."""
    p = DEFAULT
    m = PowertrainModel(p, w0=[0.0] * 6, throttle0=0.0)
    m.set_inputs(pressures={"C1": 1e6, "B12": 1e6}, throttle=0.0)
    m.initialize()
    for _ in range(1000):
        m.advance(1e-3)
        assert m.x[0] >= 0.0
    out = m.outputs()
    assert out["stalled"] and out["engine_speed"] == 0.0 and out["engine_torque"] == 0.0
    m.set_inputs(start=True)
    for _ in range(1500):
        m.advance(1e-3)
    m.set_inputs(start=False)
    for _ in range(8000):
        m.advance(1e-3)
    assert not m.outputs()["stalled"]
    assert m.outputs()["engine_speed"] == pytest.approx(IDLE, abs=15 * RPM)

    from hm440.physics.gearbox import GEARS, GearboxSolver
    s = GearboxSolver(p)
    w_V = 10 * 0.44704 / p.driveline.tire_radius
    w = s.kinematic_speeds(GEARS[1], w_V / p.planetary.R_D * s.gear_ratio(GEARS[1]))
    w[0] = 0.0
    m = PowertrainModel(p, w0=w, w_V0=w_V, throttle0=0.0)
    m.set_inputs(pressures={"C1": 1e6, "B12": 1e6}, throttle=0.0)
    m.initialize()
    for _ in range(6000):
        m.advance(1e-3)
        assert m.x[0] >= 0.0
    assert m.outputs()["engine_speed"] > 600 * RPM and not m.outputs()["stalled"]


@pytest.mark.ci_only
def test_thousand_seconds_energy_balance():
    """1000 s at 70 deg through every upshift, then cruising in 4th: the
    engine's work equals the change of stored energy (inertias, shaft spring,
    vehicle) + clutch heat + converter loss + road work to 1e-6 of the engine
    work (the monolithic model's own quadratures)."""
    from hm440.control.schedule import OpenLoopController

    ctl = OpenLoopController(DEFAULT)
    m = PowertrainModel(DEFAULT, w0=[800 * RPM, 0, 0, 0, 0, 0], throttle0=12.0)
    cmd = ctl.step(0.0, {"vehicle_speed_mph": 0.0, **{f"locked_{n}": False for n in
                                                       ("C1", "C2", "C3", "C4", "B12", "BR", "LU")},
                         **{f"T_{n}": 0.0 for n in ("C1", "C2", "C3", "C4", "B12", "BR", "LU")}})
    m.set_inputs(pressures=cmd["pressures"], throttle=cmd["throttle"])
    m.initialize()
    E0 = m.stored_energy()
    for k in range(1, 1_000_001):
        m.advance(1e-3)
        cmd = ctl.step(k * 1e-3, m.outputs())
        m.set_inputs(pressures=cmd["pressures"], throttle=cmd["throttle"])
    x = m.x
    heat = sum(x[IX_E:IX_CONV]) + x[IX_CONV]
    balance = x[IX_WE] - (m.stored_energy() - E0 + heat + x[IX_WL])
    print(f"\n1000 s: engine work {x[IX_WE] / 1e6:.3f} MJ, balance {balance:.3e} J "
          f"({balance / x[IX_WE]:.2e})")
    assert ctl.gear == 4 and math.isfinite(balance)
    assert abs(balance) <= 1e-6 * x[IX_WE], (balance, x[IX_WE])


@pytest.mark.parametrize("name,stop", [("tip-out in 1st", 25.0), ("closed throttle from rest", 30.0)])
def test_cosimulated_scenarios_match_the_monolithic(built, name, stop):
    """The same scenarios through the four FMUs (the Controller's driver
    parameters set by the master): the same idle, the same creep."""
    from hm440.cosim.master import simulate

    vals, _ = SCENARIOS[name]
    # the Engine starts on the scenario's throttle, as the monolithic model does
    throttle0 = vals.get("open_loop.throttle_warmup", DEFAULT.open_loop.throttle_warmup)
    cols, rows = simulate(built["HM440.ssp"], stop_time=stop,
                          overrides={**PROFILES["damped"], "engine.initial_throttle": throttle0,
                                     **{f"controller.{k}": v for k, v in vals.items()}})
    cs = Run(cols, rows)
    ref, _ = scenario(name)
    w_E = cs["transmission.engine_speed"]
    assert w_E.min() > 500 * RPM and np.all(cs["driveline.wheel_speed"] >= 0.0)
    assert not cs["engine.stalled"].any()
    for t in (5.0, 10.0, stop):
        a, b = cs.at("transmission.engine_speed", t), ref.at("transmission.engine_speed", t)
        assert a == pytest.approx(b, rel=2e-3), (t, a / RPM, b / RPM)
        a, b = cs.at("driveline.vehicle_speed_mph", t), ref.at("driveline.vehicle_speed_mph", t)
        assert a == pytest.approx(b, rel=2e-3), (t, a, b)


def test_cosimulated_tip_out_in_second(built):
    from hm440.cosim.master import simulate

    vals, stop = SCENARIOS["tip-out in 2nd"]
    cols, rows = simulate(built["HM440.ssp"], stop_time=stop,
                          overrides={**PROFILES["damped"],
                                     **{f"controller.{k}": v for k, v in vals.items()}})
    cs = Run(cols, rows)
    ref, _ = scenario("tip-out in 2nd")
    assert cs["transmission.engine_speed"].min() > 600 * RPM
    late = cs.t > 10.0
    assert np.all(cs["transmission.shaft_torque"][late] < 0.0)
    for t in (9.0, 20.0, stop):
        for c in ("transmission.engine_speed", "driveline.vehicle_speed_mph"):
            assert cs.at(c, t) == pytest.approx(ref.at(c, t), rel=2e-3), (c, t)


def test_cosimulated_part_throttle_first_shift(built):
    """30 deg through the FMUs to 25 s: the 1-2 shift at 32.3 mph as in the
    monolithic run."""
    from hm440.analysis import shift_events
    from hm440.cosim.master import simulate

    vals, _ = SCENARIOS["part throttle 30 deg"]
    cols, rows = simulate(built["HM440.ssp"], stop_time=25.0,
                          overrides={**PROFILES["damped"],
                                     **{f"controller.{k}": v for k, v in vals.items()}})
    cs = Run(cols, rows)
    ref, log = scenario("part throttle 30 deg")
    ev = shift_events(cs)[0]
    t_ref = [e[0] for e in log if e[1] == "end" and e[2] == 1][0]
    assert ev["end_time"] == pytest.approx(t_ref, abs=3e-3)
    assert cs.at("driveline.vehicle_speed_mph", 25.0) == pytest.approx(
        ref.at("driveline.vehicle_speed_mph", 25.0), rel=2e-3)
