"""Mean-value engine (docs/modelling.md, "Engine")."""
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


def _realizable(params, **kw):
    from hm440.params import with_values

    return with_values(params, {"engine.actuator": "realizable",
                                **{f"engine.{k}": v for k, v in kw.items()}})


def test_the_realizable_actuator_delivers_only_what_the_engine_can(params):
    """Issue 16, item 1.  At 3770 rpm and 70 deg (the closed-loop 1-2 shift's
    start) the sliding-mode controller asks for 362 N.m; the engine's
    full-throttle curve gives 215.5 N.m there.  Realizable: the delivered
    torque is the air path's (the steady 70 deg torque once the manifold has
    settled), flagged; the ideal actuator delivers the 362 N.m."""
    N = 3770 * RPM
    ideal = EngineModel(params, speed0=N, throttle0=70.0)
    real = EngineModel(_realizable(params), speed0=N, throttle0=70.0)
    for m in (ideal, real):
        m.set_inputs(torque_request=362.0, request_active=True)
        m.initialize()
        for _ in range(200):
            m.advance(1e-3)
    assert ideal.outputs()["engine_torque"] == 362.0 and not ideal.outputs()["request_limited"]
    out = real.outputs()
    ceiling = EnginePhysics(params.engine).steady_torque(70.0, N)
    full = EnginePhysics(params.engine).steady_torque(90.0, N)
    assert out["engine_torque"] == out["torque_max"]
    assert out["engine_torque"] == pytest.approx(ceiling, rel=1e-3), (out, ceiling)
    assert out["engine_torque"] < full < 362.0 and out["request_limited"]


def test_spark_retard_cuts_the_combustion_torque_to_its_floor_through_a_lag(params):
    """A request below the floor gets the floor: the air path's torque with
    its combustion part cut to retard_min_fraction (0.5; the friction and
    pumping part stays); a request inside the range is reached through the
    first-order lag retard_lag (5 ms): 63 % in one lag, within 0.1 % after
    seven."""
    N = 3000 * RPM
    m = EngineModel(_realizable(params), speed0=N, throttle0=70.0)
    m.set_inputs(torque_request=0.0, request_active=True)
    m.initialize()
    for _ in range(100):
        m.advance(1e-3)
    out = m.outputs()
    motoring = EnginePhysics(params.engine).brake_torque(0.0, N, 15.0, 14.6, 70.0)
    T_air = out["torque_max"]
    assert motoring < 0.0 < T_air
    assert out["torque_min"] == pytest.approx(T_air - 0.5 * (T_air - motoring), rel=1e-12)
    assert out["engine_torque"] == out["torque_min"] and out["request_limited"]
    target = 0.5 * (out["torque_min"] + T_air)
    T0 = m.x[1]  # the lag state, at the floor's side of the range
    m.set_inputs(torque_request=target)
    T = []
    for _ in range(40):
        m.advance(1e-3)
        T.append(m.outputs()["engine_torque"])
    lag = params.engine.retard_lag
    frac = [(x - T0) / (target - T0) for x in T]
    assert frac[int(round(lag / 1e-3)) - 1] == pytest.approx(1 - math.exp(-1), abs=0.02)
    assert abs(frac[int(round(7 * lag / 1e-3)) - 1] - 1.0) < 1e-3
    assert not m.outputs()["request_limited"]


def test_an_unknown_actuator_is_refused(params):
    from hm440.params import check, with_values

    with pytest.raises(ValueError, match="engine.actuator = 'magic': must be one of ideal"):
        check(with_values(params, {"engine.actuator": "magic"}))
    assert check(_realizable(params)).engine.actuator == "realizable"


def test_the_engine_fmu_flags_a_request_it_cannot_deliver(built):
    """The Engine FMU alone (fmpy), realizable actuator, a 1000 N.m request at
    3000 rpm: engine_torque is torque_max, never the request, and
    request_limited is set."""
    from fmpy import simulate_fmu

    r = simulate_fmu(str(built["fmus"] / "Engine.fmu"), stop_time=0.3, step_size=1e-3,
                     start_values={"engine.actuator": "realizable", "torque_request": 1000.0,
                                   "torque_request_active": True, "engine_speed": 3000 * RPM,
                                   "throttle": 70.0, "initial_engine_speed": 3000 * RPM,
                                   "initial_throttle": 70.0},
                     output=["engine_torque", "torque_max", "request_limited"])
    assert (r["engine_torque"] == r["torque_max"]).all()
    assert r["engine_torque"].max() < 300.0 and r["request_limited"].all()


def test_a_delayed_torque_request_acts_after_its_delay(params):
    """engine.request_delay: a request set at t acts from the first step
    start at or after t + delay (here 3 ms at 1 ms steps); a saved state
    carries the pending requests."""
    from hm440.params import with_values

    m = EngineModel(with_values(params, {"engine.request_delay": 0.003}), speed0=3000 * RPM,
                    throttle0=70.0)
    m.set_inputs(torque_request=100.0, request_active=True)
    m.initialize()
    m.advance(1e-3)
    m.set_inputs(torque_request=150.0)  # at t = 1 ms
    seen = []
    for _ in range(5):
        m.advance(1e-3)
        if len(seen) == 1:
            saved = m.get_state()
        seen.append(m.outputs()["engine_torque"])
    assert seen == [100.0, 100.0, 150.0, 150.0, 150.0]  # acts over the step from t = 4 ms
    m2 = EngineModel(with_values(params, {"engine.request_delay": 0.003}), speed0=3000 * RPM,
                     throttle0=70.0)
    m2.set_state(saved)  # at t = 3 ms, the 150 N.m still pending
    m2.advance(1e-3)
    assert m2.outputs()["engine_torque"] == 150.0


def test_a_step_after_the_outputs_were_read_is_the_step_without(params):
    """The first RK4 stage of a step reuses the torque, idle opening and
    dP_m/dt the outputs computed at that point: a model whose outputs were
    read (once before a new speed and throttle were set, once after) steps
    exactly like one whose outputs were never read; reading them and then
    setting a new input must not leave the old values in use."""
    def model():
        m = EngineModel(params, speed0=250.0, throttle0=40.0)
        m.initialize()
        return m

    a, b = model(), model()
    for k in range(30):
        for m in (a, b):
            m.set_inputs(speed=250.0 + 2.0 * k, acc=100.0, throttle=40.0 + (k % 7))
        a.outputs()
        if k % 3 == 0:  # outputs read, then an input changed before the step
            for m in (a, b):
                m.set_inputs(throttle=20.0)
        elif k % 3 == 1:
            for m in (a, b):
                m.set_inputs(speed=240.0)
        a.advance(1e-3)
        b.advance(1e-3)
        assert a.x == b.x and a.outputs() == b.outputs()


def test_the_idle_spark_reserve_advances_below_idle_and_only_at_a_closed_throttle(params):
    """With the throttle closed the spark fired is the input spark retarded
    by idle_spark_retard at the idle speed, advanced idle_spark_gain per
    rad/s below it up to idle_spark_retard beyond the input and retarded
    above it to twice idle_spark_retard under it; with the throttle open,
    and with the fuel cut off, the input spark itself."""
    en = params.engine
    e = EnginePhysics(en)
    s, R, k, N0 = en.spark_advance, en.idle_spark_retard, en.idle_spark_gain, en.idle_speed
    closed = 0.5 * en.idle_throttle
    assert e.fired_spark(s, N0, closed) == s - R
    assert e.fired_spark(s, N0 - 0.5, closed) == pytest.approx(s - R + 0.5 * k)
    assert e.fired_spark(s, N0 - 100.0, closed) == s + R
    assert e.fired_spark(s, N0 + 0.5, closed) == pytest.approx(s - R - 0.5 * k)
    assert e.fired_spark(s, 0.5 * (N0 + en.fuel_resume_speed), closed) == s - 2.0 * R
    assert e.fired_spark(s, en.fuel_cut_speed, closed) == s  # no fuel, no firing
    half = 0.5 * (en.fuel_resume_speed + en.fuel_cut_speed)
    assert e.fired_spark(s, half, closed) == pytest.approx(s - R)  # half fuelled
    for N in (N0 - 10.0, N0, N0 + 10.0):
        assert e.fired_spark(s, N, 2.0 * en.idle_throttle) == s
    # the reserve is torque: at the idle's charge, full advance gives more than 5 N.m
    m = e.charge(e.steady_manifold_pressure(closed, N0), N0)
    gain = (e.brake_torque(m, N0, s + R, en.air_fuel_ratio, closed)
            - e.brake_torque(m, N0, s - R, en.air_fuel_ratio, closed))
    assert gain > 5.0
