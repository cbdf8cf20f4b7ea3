"""Issue 16, item 2 and 5: the engine-limited 1-2 trajectory
(closed_loop.trajectory = engine_limited) with the realizable engine
(engine.actuator = realizable), monolithic and through the FMUs, from Table
4.2.1 and from the open loop's own state at 70 and 30 deg.

What it must show: no error, every active torque request within the
engine's torque_min/torque_max at its decision, the shift completed (C2
locked), |eps1| <= 1 % of T_S against its own T_SD, T_S peak-to-peak within
0.5 s after the shift <= 5 % of the open loop's."""
from dataclasses import replace

import numpy as np
import pytest

from hm440 import realizable
from hm440.analysis import Run, closed_loop_metrics, shift_metrics
from hm440.control.sliding_mode import ClosedLoop12Controller
from hm440.cosim.master import simulate
from hm440.params import DEFAULT, with_values
from hm440.reference import closed_loop, closed_loop_start, open_loop_12
from hm440.scenarios import SAMPLED_GAINS

LIMITED = {"engine.actuator": "realizable", "closed_loop.trajectory": "engine_limited"}


def _params(throttle=70.0, **extra):
    p = replace(DEFAULT, closed_loop=replace(DEFAULT.closed_loop, **SAMPLED_GAINS))
    return with_values(p, {"open_loop.throttle": throttle, **LIMITED, **extra})


@pytest.fixture(scope="module", params=[70.0, 30.0])
def own_start(request):
    """The open loop at this throttle to 1.5 s after its 1-2 shift; its T_S
    peak-to-peak over 0.5 s after the shift's end; its state at the command."""
    p = with_values(DEFAULT, {"open_loop.throttle": request.param})
    cols, rows, start = open_loop_12(p)
    ol = Run(cols, rows)
    s12 = shift_metrics(ol)[0]
    after = (ol.t >= s12["end_time"]) & (ol.t <= s12["end_time"] + 0.5)
    return request.param, start, float(np.ptp(ol["transmission.shaft_torque"][after]))


def _check(run, m, st, ptp_open, eps1_max=0.01):
    t = run.t
    active = run["controller.torque_request_active"] > 0.5
    req = run["controller.torque_request"]
    # the commands within the engine's limits at every decision (the
    # sampled controller decides on the row's measurements)
    assert np.all(req[active] <= run["engine.torque_max"][active])
    assert np.all(req[active] >= run["engine.torque_min"][active])
    assert np.all(run["engine.engine_torque"] <= run["engine.torque_max"] + 1e-9)
    assert active.any() and not active[0]  # a request only where it retards the engine
    # the shift completed: the controller's end, C2 locked and 2nd gear after it
    assert any(e[1] == "end" for e in st["log"])
    assert run["transmission.locked_C2"][-1] > 0.5 and m["t_lock_C2"] < t[-1] - 0.5
    assert m["max_abs_eps1_true_rel"] <= eps1_max, m["max_abs_eps1_true_rel"]
    assert m["T_S_peak_to_peak_after_Nm"] <= 0.05 * ptp_open, (
        m["T_S_peak_to_peak_after_Nm"], ptp_open)
    assert np.all(np.isfinite(run["transmission.shaft_torque"]))


def test_engine_limited_shift_from_table_4_2_1():
    """From Table 4.2.1 (70 deg): T_S ptp after against the 70-deg open
    loop's (1548 N.m here; the criterion 5 % is 77 N.m; achieved ~7 N.m)."""
    _, _, ptp_open = _own_start_70()
    cols, rows, st = closed_loop(_params(), continuous=False)
    run = Run(cols, rows)
    m = closed_loop_metrics(run, st)
    _check(run, m, st, ptp_open)
    # the inertia phase is longer than the thesis's 0.3 s: spark retard alone
    # (half the combustion torque) cannot pull the engine down that fast
    assert st["D"] > DEFAULT.closed_loop.shift_time
    assert st["T_E_after"] == pytest.approx(run.at("engine.engine_torque", m["t_end"] + 0.1),
                                            rel=0.01)


_OWN70 = {}


def _own_start_70():
    if not _OWN70:
        p = with_values(DEFAULT, {"open_loop.throttle": 70.0})
        cols, rows, start = open_loop_12(p)
        ol = Run(cols, rows)
        s12 = shift_metrics(ol)[0]
        after = (ol.t >= s12["end_time"]) & (ol.t <= s12["end_time"] + 0.5)
        _OWN70["v"] = (70.0, start, float(np.ptp(ol["transmission.shaft_torque"][after])))
    return _OWN70["v"]


@pytest.mark.parametrize("observer", [False, True])
def test_engine_limited_shift_from_the_open_loops_own_state(own_start, observer):
    """From the open loop's state at its 1-2 command, 70 and 30 deg, with
    ideal speed/torque sensors (|eps1| <= 1 %: achieved 0.023 % and 0.14 %)
    and with the shaft-torque observer (|eps1| of the plant's T_S against
    T_SD <= 2 %, issue 16 item 3's criterion for the observer: achieved 0.43 %
    and 1.16 %, 1.5 N.m at 30 deg's 126 N.m)."""
    th, start, ptp_open = own_start
    p = _params(th, **({"closed_loop.observer": True} if observer else {}))
    cols, rows, st = closed_loop(p, continuous=False, start=start,
                                 stop_time=start["t0"] + p.closed_loop.max_shift_time + 1.0)
    run = Run(cols, rows)
    _check(run, closed_loop_metrics(run, st), st, ptp_open, 0.02 if observer else 0.01)


def test_the_fmus_make_the_engine_limited_shift(built):
    """The four FMUs under our master (Gauss-Seidel) with the engine-limited
    parameters: no FMU error, the same criteria; the Controller reads the
    Engine's torque_max/torque_min through the SSP's connections."""
    _, _, ptp_open = _own_start_70()
    cols, rows = simulate(built["HM440.ssp"], ssd="ClosedLoop12",
                          overrides={"engine.engine.actuator": "realizable",
                                     "controller.closed_loop.trajectory": "engine_limited"})
    run = Run(cols, rows)
    m = closed_loop_metrics(run)
    active = run["controller.torque_request_active"] > 0.5
    req = run["controller.torque_request"]
    assert np.all(req[active] <= run["engine.torque_max"][active])
    assert np.all(req[active] >= run["engine.torque_min"][active])
    assert run["transmission.locked_C2"][-1] > 0.5
    assert m["max_abs_eps1_true_rel"] <= 0.01
    assert m["T_S_peak_to_peak_after_Nm"] <= 0.05 * ptp_open


def test_the_engine_limited_controller_refuses_to_plan_without_the_limits():
    """Unconnected limits (an FMU input left at 0, or absent) are an error
    naming what to connect, not a plan around a zero-torque engine."""
    c = ClosedLoop12Controller(_params())
    st = closed_loop_start(DEFAULT)
    meas = {"shaft_torque": st["T_S"], "shaft_torque_rate": -121.4, "vehicle_acceleration": 1.0,
            "turbine_speed": st["w"][1], "w_CR": st["w"][5], "slip_C2": 170.0,
            "wheel_speed": st["w_V"]}
    with pytest.raises(ValueError, match="connect the Engine FMU's torque_max"):
        c.decide(6.9, meas)
    with pytest.raises(ValueError, match="torque_max > torque_min"):
        c.decide(6.9, dict(meas, torque_max=0.0, torque_min=0.0))
    cmd, s = c.decide(6.9, dict(meas, torque_max=216.5, torque_min=87.6))
    assert s.phase == 1 and cmd["torque_request"] == 216.5
    assert not cmd["torque_request_active"]  # the engine's own air-path torque


def test_report_table_compares_the_four_runs():
    """hm440 reproduce's issue-16 table: the thesis's plan asks beyond the
    engine's limit, the engine-limited ones never do; the engine-limited
    shift's jerk is far below the open loop's (the torque-phase dip stays:
    no engine torque can fill it)."""
    res = realizable.runs(70.0)
    text, rows = realizable.table(res)
    thesis, limited, observed = (rows[label] for label, _ in realizable.VARIANTS)
    ol = rows["open loop"]
    assert thesis["peak_request_Nm"] > thesis["engine_limit_Nm"] + 100.0
    for r in (limited, observed):
        assert r["peak_request_Nm"] <= r["engine_limit_Nm"] + 1e-9
        assert r["peak_jerk_m_s3"] < 0.2 * ol["peak_jerk_m_s3"]
        assert r["T_S_dip_Nm"] > 0.5 * ol["T_S_dip_Nm"]
    assert text.count("\n") == 2 + 4
