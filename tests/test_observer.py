"""Issue 16, item 3: the shaft-torque observer on speed pickups (T_S and
dT_S/dt from w_CR and w_V and the known commands, where torque transducers
are impractical; thesis chapter 5)."""
import math
from dataclasses import replace

import numpy as np
import pytest

from hm440.analysis import Run, closed_loop_metrics
from hm440.control.observer import SpeedPickup
from hm440.params import DEFAULT
from hm440.reference import closed_loop
from hm440.scenarios import SAMPLED_GAINS


def test_a_pickup_at_constant_speed_reads_it_to_the_timer_resolution():
    """60 teeth, a 1 us timer, 135 rad/s: a tooth period of 0.776 ms, read to
    1 us: the speed within 0.13 % (1 us / 0.776 ms), as old as half a tooth
    period plus the time since the last edge."""
    pu = SpeedPickup(60, 1e-6)
    st = pu.new_state()
    w = 135.0
    for k in range(50):
        v = pu.update(st, 7.0 + k * 1e-3, w)
    assert abs(v - w) / w <= 1e-6 / (2 * math.pi / 60 / w) * 1.01
    assert 0.0 < pu.age(st, 7.049) <= 1.5 * (2 * math.pi / 60 / w)


def test_a_pickup_averages_over_a_tooth_and_jitter_is_seeded():
    """Accelerating at 200 rad/s^2 the reading is the mean speed of the last
    tooth period (the speed at its middle, within the timer's resolution);
    edge-time jitter is reproducible by seed and changes the reading."""
    def run(jitter, seed):
        pu = SpeedPickup(60, 1e-9, jitter, seed)
        st = pu.new_state()
        for k in range(100):
            t = k * 1e-3
            v = pu.update(st, t, 100.0 + 200.0 * t)
        return v, pu.age(st, 0.099)
    v, age = run(0.0, 1)
    assert v == pytest.approx(100.0 + 200.0 * (0.099 - age), abs=2e-3)
    assert run(1e-6, 3) == run(1e-6, 3) != run(1e-6, 4)
    with pytest.raises(ValueError, match="teeth"):
        SpeedPickup(0)


def _shift(**cl):
    p = replace(DEFAULT, closed_loop=replace(DEFAULT.closed_loop, **dict(SAMPLED_GAINS, **cl)))
    cols, rows, st = closed_loop(p, continuous=False)
    run = Run(cols, rows)
    m = closed_loop_metrics(run, st)
    t = run.t
    sh = (t >= m["t0"]) & (t <= m["t_end"])
    T_S = run["transmission.shaft_torque"][sh]
    true_eps1 = np.max(np.abs(T_S - run["controller.T_SD"][sh])) / np.mean(T_S)
    return m, true_eps1


@pytest.mark.parametrize("jitter,limit", [(0.0, 1.5e-3), (1e-6, 7.5e-3)])
def test_the_closed_loop_on_the_observer(jitter, limit):
    """The sampled 1-2 shift with T_S and dT_S/dt from the observer (60-tooth
    pickups on w_CR and w_V, a 1 us timer, edge jitter 0 or 1 us) instead of
    ideal sensors: the true |eps1| (the plant's T_S against the controller's
    T_SD) within about 3x the achieved (0.041 %, 0.25 % of T_S; ideal
    sensors 0.012 %), far within the 2 % issue 16 asks; the shift ends at
    t_f = 7.549 s, or where C2 is seen locked up to 5 ms before it (with
    jitter: 7.545 s)."""
    m, e = _shift(observer=True, pickup_jitter=jitter)
    assert e <= limit, f"true |eps1|/T_S {e:.4%}"
    assert 7.549 - 5e-3 <= m["t_end"] <= 7.549 + 1e-9, m["t_end"]
    assert m["t1"] == pytest.approx(7.248, abs=3e-3)


def test_the_observer_state_is_the_controllers():
    """With the observer on, the controller's state (what an FMU state saves)
    holds the estimate and the pickups' states; restored, the controller
    continues exactly."""
    from hm440.control.sliding_mode import ClosedLoop12Controller
    from hm440.scenarios import closed_loop_start

    p = replace(DEFAULT, closed_loop=replace(DEFAULT.closed_loop, observer=True))
    st = closed_loop_start(p)
    meas = {"shaft_torque": st["T_S"], "shaft_torque_rate": -121.4, "vehicle_acceleration": 1.0,
            "turbine_speed": st["w"][1], "w_CR": st["w"][5], "slip_C2": st["w"][1] - st["w"][3],
            "wheel_speed": st["w_V"]}
    a = ClosedLoop12Controller(p)
    for k in range(5):
        a.step(6.9 + k * 1e-3, dict(meas, w_CR=meas["w_CR"] + 0.02 * k))
    saved = a.get_state()
    assert saved["obs_x"] is not None and set(saved["pickups"]) == {"w_CR", "w_V"}
    b = ClosedLoop12Controller(p)
    b.set_state(saved)
    m2 = dict(meas, w_CR=meas["w_CR"] + 0.1)
    assert a.step(6.905, m2) == b.step(6.905, m2)


def test_the_controller_fmu_runs_the_observer(built):
    """The same through the four FMUs (ClosedLoop12.ssd, our master), the
    observer switched on by the Controller FMU's parameter."""
    from hm440.cosim.master import simulate

    cols, rows = simulate(built["ClosedLoop12.ssp"],
                          overrides={"controller.closed_loop.observer": True})
    run = Run(cols, rows)
    m = closed_loop_metrics(run)
    t = run.t
    sh = (t >= m["t0"]) & (t <= m["t_end"])
    T_S = run["transmission.shaft_torque"][sh]
    e = np.max(np.abs(T_S - run["controller.T_SD"][sh])) / np.mean(T_S)
    assert e <= 1.5e-3 and 7.549 - 5e-3 <= m["t_end"] <= 7.549 + 1e-9, (e, m["t_end"])
