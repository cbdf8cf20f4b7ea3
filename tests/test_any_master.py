"""Right answers in any FMI master (DESIGN.md 4: the shaft spring inside the
Transmission, the cut at the vehicle).  Both SSPs, as shipped, run at 1 ms in
our master (Gauss-Seidel propagation and Jacobi), libcosim (libcosimpy) and
Ecos (ecospy), against the monolithic reference:

* open loop: every shift's command, torque-phase end and end within 2 ms;
  clutch energies and T_S peaks within 1 %; vehicle speed at every whole
  second within 0.1 %;
* closed loop: t1 within 3 ms of 7.248 s, Table 4.2.2 within 0.5 %, shift
  end within 3 ms of 7.548 s, |eps1| <= 0.5 % of T_S;
* the energy sent across each FMU boundary (engine torque x engine speed,
  shaft torque x wheel speed), integrated by each side, agrees within 0.1 %.

Each run happens once per session (the runs are the expensive part); the
achieved numbers are printed with the assertions.
"""
import math

import numpy as np
import pytest

from hm440.analysis import Run, closed_loop_metrics, metrics
from hm440.cosim.masters import COMMAND_DELAY, run_master
from hm440.params import DEFAULT
from hm440.thesis import TABLE_4_2_2, describe, within
from hm440.reference import closed_loop, open_loop

#: third-party masters run once in CI (marked ci_only: not in the README's
#: test command, which keeps to about 10 min)
_THIRD = pytest.mark.ci_only
MASTERS = ["ours-gauss-seidel", "ours-jacobi", pytest.param("libcosim", marks=_THIRD),
           pytest.param("ecos", marks=_THIRD)]
_cache = {}


def _need_ecos():
    """ecospy loads its library at import; it needs Debian's libtbb12.  Where
    it cannot load, the Ecos cases skip with the reason, except in CI
    (HM440_REQUIRE_THIRD_PARTY=1, set by .ci/run, which installs libtbb12),
    where that is a failure."""
    import os

    try:
        import ecospy  # noqa: F401
    except (ImportError, OSError) as e:
        if os.environ.get("HM440_REQUIRE_THIRD_PARTY"):
            pytest.fail(f"ecospy cannot load: {e}")
        pytest.skip(f"ecospy cannot load ({e}); apt-get install libtbb12")


def _run(built, master, scenario, step=1e-3, stop=None):
    key = (master, scenario, step, stop)
    if key in _cache:
        return _cache[key]
    pkg = built["HM440.ssp" if scenario == "open" else "ClosedLoop12.ssp"]
    if master == "ecos":
        _need_ecos()
    cols, rows = run_master(master.removeprefix("ours-"), pkg, step, stop_time=stop)
    _cache[key] = Run(cols, rows)
    return _cache[key]


@pytest.fixture(scope="module")
def open_reference():
    cols, rows, _ = open_loop()
    run = Run(cols, rows)
    return run, metrics(run)


@pytest.fixture(scope="module")
def closed_reference():
    cols, rows, st = closed_loop()
    return closed_loop_metrics(Run(cols, rows), st)


@pytest.mark.parametrize("master", MASTERS)
def test_open_loop_in_every_master(built, master, open_reference):
    ref, mr = open_reference
    run = _run(built, master, "open", stop=float(ref.t[-1]))
    m = metrics(run)
    assert [s["shift"] for s in m["shifts"]] == ["1-2", "2-3", "3-4"]
    lines = []
    for a, b in zip(m["shifts"], mr["shifts"]):
        for key in ("command_time", "torque_phase_end_time", "end_time"):
            d = a[key] - b[key] - COMMAND_DELAY.get(master.removeprefix("ours-"), 0) * 1e-3
            lines.append(f"{a['shift']} {key} {1e3 * d:+.2f} ms")
            assert abs(d) <= 2e-3 + 1e-9, (master, a["shift"], key, a[key], b[key])
        for key in ("clutch_energy_J", "shaft_torque_peak_Nm"):
            d = a[key] / b[key] - 1.0
            lines.append(f"{a['shift']} {key} {100 * d:+.3f} %")
            assert abs(d) <= 0.01, (master, a["shift"], key, a[key], b[key])
    n = min(len(run.t), len(ref.t))
    d = run["transmission.shaft_torque"][:n] - ref["transmission.shaft_torque"][:n]
    rms = float(np.sqrt(np.mean(d * d)))
    peak = float(np.max(np.abs(ref["transmission.shaft_torque"][:n])))
    lines.append(f"RMS T_S difference {rms:.2f} N.m ({100 * rms / peak:.3f} % of the peak)")
    assert rms <= 5e-3 * peak, (master, rms)
    worst = 0.0
    for s in range(1, int(ref.t[-1]) + 1):
        v_ref = ref.at("driveline.vehicle_speed_mph", s)
        d = run.at("driveline.vehicle_speed_mph", s) / v_ref - 1.0
        worst = max(worst, abs(d))
        assert abs(d) <= 1e-3, (master, s, d)
    print(f"\n{master}: " + "; ".join(lines) + f"; worst speed {100 * worst:.4f} %")


@pytest.mark.parametrize("master", MASTERS)
@pytest.mark.parametrize("scenario", ["open", "closed"])
def test_energy_across_every_fmu_boundary(built, master, scenario, open_reference):
    """Each side integrates the power it sends or receives (the engine: T_E
    w_E with the speed it was given; the transmission: the T_E it was given
    times w_P; the shaft: T_S w_V on both sides); the two agree within 0.1 %
    of the energy transmitted.  A cut that lets a side read a value the other
    did not send (the first build's angle coupling) fails this."""
    stop = float(open_reference[0].t[-1]) if scenario == "open" else None
    run = _run(built, master, scenario, stop=stop)
    msgs = []
    for sent, received in (("engine.engine_work", "transmission.engine_work"),
                           ("transmission.shaft_work", "driveline.shaft_work")):
        a, b = run[sent][-1], run[received][-1]
        msgs.append(f"{sent} {a:.1f} J, {received} {b:.1f} J ({(b - a) / abs(a):+.2e})")
        assert abs(a) > 1e4
        assert abs(b - a) <= 1e-3 * abs(a), (master, scenario, sent, a, b)
    print(f"\n{master} {scenario}: " + "; ".join(msgs))


@pytest.mark.parametrize("master", MASTERS)
def test_closed_loop_in_every_master(built, master, closed_reference):
    m = closed_loop_metrics(_run(built, master, "closed"))
    st = m["state_t1"]
    print(f"\n{master}: t1 {m['t1']:.4f} s, end {m['t_end']:.4f} s, |eps1| "
          f"{m['max_abs_eps1_Nm']:.3f} N.m ({100 * m['max_abs_eps1_rel']:.4f} % of T_S), "
          + ", ".join(f"{k} {st[k]:.4f} (thesis {v})" for k, v in TABLE_4_2_2.items()))
    checks = [("closed_loop.t1", m["t1"]), ("closed_loop.t_end", m["t_end"])]
    checks += [(f"closed_loop.table_4_2_2.{k}", st[k]) for k in TABLE_4_2_2]
    for key, ours in checks:  # the claims of hm440.thesis, as for the reference
        assert within(key, ours), f"{master}: {describe(key, ours)}"
    # |eps1| within 0.05 % of T_S: about 3x the worst achieved at 1 ms (0.017 %, Jacobi)
    assert m["max_abs_eps1_rel"] <= 5e-4, f"{master}: |eps1|/T_S {m['max_abs_eps1_rel']:.4%}"
    # after the shift T_S is quiet: its ringing over 1 s from C2's lock
    # within 2 N.m (achieved 0.05 Gauss-Seidel, 0.31 Jacobi and libcosim,
    # 0.22 Ecos; 14-33 N.m when the torque held was the last sampled command)
    assert m["T_S_ringing_Nm"] <= 2.0, (master, m["T_S_ringing_Nm"])


@pytest.mark.parametrize("schedule", ["gauss-seidel", "jacobi"])
def test_closed_loop_at_2_ms(built, schedule):
    """A 2 ms communication step, with measurements a step (2 ms) old under
    Jacobi and the engine torque a further step late (it passes through the
    Engine FMU): the controller sees its sample interval, estimates the engine
    path's delay and predicts over it; the shift keeps the 1 ms criteria."""
    m = closed_loop_metrics(_run(built, f"ours-{schedule}", "closed", step=2e-3))
    print(f"\n2 ms {schedule}: t1 {m['t1']:.4f}, end {m['t_end']:.4f}, |eps1| "
          f"{m['max_abs_eps1_Nm']:.2f} N.m ({100 * m['max_abs_eps1_rel']:.3f} %)")
    for key, ours in (("closed_loop.t1", m["t1"]), ("closed_loop.t_end", m["t_end"])):
        assert within(key, ours), describe(key, ours)
    # within 0.3 % of T_S: about 3x the achieved 0.11 % (Jacobi; Gauss-Seidel 0.05 %)
    assert m["max_abs_eps1_rel"] <= 3e-3, f"|eps1|/T_S {m['max_abs_eps1_rel']:.4%}"
    # T_S's ringing after the shift within 5 N.m at 2 ms (achieved 0.14
    # Gauss-Seidel, 0.43 Jacobi)
    assert m["T_S_ringing_Nm"] <= 5.0, m["T_S_ringing_Nm"]


def test_open_loop_needs_no_parameter_set(built):
    """Ecos's init() without a set name applies no .ssv: the open loop's
    parameter sets only restate the FMUs' defaults, so it runs the same."""
    from hm440.cosim import ssp
    from hm440.scenarios import parameter_sets
    from hm440.fmu import interfaces

    for comp, values in parameter_sets()["SystemStructure"]["params"].items():
        start = {v.name: v.start for v in interfaces.ALL[ssp.COMPONENTS[comp]]}
        for name, value in values.items():
            assert start[name] == pytest.approx(value), (comp, name)


def test_reading_outputs_changes_nothing(built):
    """Reading every output any number of times between steps leaves the
    results bit for bit the same (the first build's angle coupling did not)."""
    from hm440.cosim.master import Master, System

    def run(reads):
        with System(built["HM440.ssp"]) as s, Master(s) as m:
            orig = m.get

            def get(comp, v):
                for _ in range(reads - 1):
                    orig(comp, v)
                return orig(comp, v)
            m.get = get
            cols, rows = m.run(stop_time=3.2)
            return rows
    assert run(1) == run(3)


@pytest.mark.parametrize("schedule,step,delay,limit", [
    ("gauss-seidel", 1e-3, 3e-3, 5e-4), ("jacobi", 1e-3, 3e-3, 5e-4),
    ("gauss-seidel", 2e-3, 3e-3, 1.5e-3), ("jacobi", 2e-3, 3e-3, 3.5e-3)])
def test_delay_margin(built, schedule, step, delay, limit):
    """Issue 16, item 4: a command delay (engine.request_delay: the engine
    receives the torque request that much later) of up to 3 ms at 1 ms and
    2 ms communication steps: the controller estimates the engine path's
    delay (0-5 samples) and predicts over it with its command histories;
    the shift completes with |eps1| within about 3x what is achieved (0.012,
    0.017, 0.048, 0.114 % of T_S; Jacobi at 2 ms: measurements a step old and
    the engine torque a further step late through the Engine FMU, 8 ms of
    loop delay in all); no output is NaN."""
    from hm440.cosim.master import simulate

    cols, rows = simulate(built["ClosedLoop12.ssp"], step_size=step, schedule=schedule,
                          overrides={"engine.engine.request_delay": delay})
    run = Run(cols, rows)
    m = closed_loop_metrics(run)
    assert all(math.isfinite(x) for row in rows for x in row)
    assert within("closed_loop.t_end", m["t_end"]) or abs(m["t_end"] - 7.550) <= 1e-3
    assert m["max_abs_eps1_rel"] <= limit, f"|eps1|/T_S {m['max_abs_eps1_rel']:.4%}"



@_THIRD
def test_ecos_at_2_ms_tracks_with_the_default_gains(built):
    """Ecos at 2 ms hands every value on a step late (measurements 2 ms old
    while they look current, the C2 pressure a step and the engine torque
    two steps late) and reads the Controller's outputs twice a point (after
    the step, what it delivers, and after its transfer, for its observers).
    The Controller commits the first decision of a point (it committed the
    last: its command histories then held commands Ecos never delivered, and
    ClosedLoop12 lost its loop, t1 146 ms early; ClosedLoopUpshifts ended its
    1-2 1.85 s late and the run between gears).  ClosedLoop12: t1 and the end
    within 5 ms of the reference, |eps1| within 1 % of T_S (achieved t1
    7.248 s, end 7.546 s, 0.13 %); ClosedLoopUpshifts: all three upshifts,
    clean, each ending within 20 ms of our master at 1 ms (achieved 11, 11
    and 3 ms), the run ending in 4th gear."""
    from hm440.analysis import FLARE_LIMIT_RPM, TIE_UP_LIMIT_NM, shift_metrics, upshift_quality
    from hm440.cosim.ecos import simulate as ecos
    from hm440.cosim.master import simulate as ours

    _need_ecos()
    m = closed_loop_metrics(_run(built, "ecos", "closed", step=2e-3))
    assert abs(m["t1"] - 7.248) <= 5e-3 and abs(m["t_end"] - 7.548) <= 5e-3, m
    assert m["max_abs_eps1_rel"] <= 0.01, m["max_abs_eps1_rel"]
    up = Run(*ecos(built["ClosedLoopUpshifts.ssp"], step_size=2e-3))
    ref = Run(*ours(built["ClosedLoopUpshifts.ssp"]))
    a, b = shift_metrics(ref), shift_metrics(up)
    assert [s["shift"] for s in b] == ["1-2", "2-3", "3-4"]
    for x, y in zip(a, b):
        assert abs(y["end_time"] - x["end_time"]) <= 0.02, (x["shift"], x["end_time"], y["end_time"])
    for q in upshift_quality(up, b):
        assert q["flare_rpm"] <= FLARE_LIMIT_RPM and q["tie_up_Nm"] <= TIE_UP_LIMIT_NM, q
    assert up["transmission.gear"][-1] == 4 and np.isfinite(up.data).all()


def _commands_late(pkg, n, stop=None):
    """Our master with every Controller command (pressures, torque request,
    throttle) reaching the plant ``n`` communication points late: the run,
    and the Controller's warnings and errors."""
    import collections

    from hm440.cosim.master import Master, System

    with System(pkg) as s, Master(s, batched=False) as m:
        plain, queues = m.set, {}

        def late(comp, v, value):
            src = m.source_of.get((comp, v.name))
            if src is not None and src[0] == "controller":
                q = queues.setdefault((comp, v.name), collections.deque([value] * n))
                q.append(value)
                value = q.popleft()
            plain(comp, v, value)
        m.set = late
        cols, rows = m.run(stop_time=stop)
        return Run(cols, rows), list(m.messages.get("controller", []))


@pytest.mark.parametrize("ssp,stop,shifts", [
    ("ClosedLoop12.ssp", None, ["1-2"]),
    pytest.param("ClosedLoopUpshifts.ssp", 12.5, ["1-2", "2-3"], marks=pytest.mark.ci_only)])
def test_commands_two_steps_late_give_the_loop_up_and_complete_every_shift(
        built, ssp, stop, shifts):
    """Every Controller command two 1 ms steps late (a host's bus, pressures
    and engine torque alike): beyond the controllers' margin (no estimate of
    the C2 path's delay; kept on, ClosedLoop12 locked C2 at 7.406 s, slipped
    again and ended in neutral, the engine at 9092 rpm, every status OK).
    Each shift's loop is given up with one warning saying so ("the
    shaft-torque loop is lost"), from then eps1 is zero and the on-coming
    pressure ramps to line pressure, and every shift is made, once: the run
    ends in the gear after the last, locked, every output finite."""
    from hm440.analysis import shift_metrics

    run, msgs = _commands_late(built[ssp], 2, stop)
    lost = [x for x in msgs if x.startswith("[WARNING]") and "loop is lost" in x]
    assert len(lost) == len(shifts), msgs
    assert all("%%" not in x for x in msgs), msgs  # (a printf format's escape, shown as "%")
    assert [s["shift"] for s in shift_metrics(run)] == shifts
    last = int(shifts[-1][-1])
    assert run["transmission.gear"][-1] == last
    assert np.isfinite(run.data).all()
    t_lost = float(lost[-1].split("t = ")[1].split(" s")[0])
    after = run.t > t_lost + 2e-3
    assert (run["controller.eps1"][after] == 0.0).all()
    on = {2: "C2", 3: "C3", 4: "C4"}[last]
    line = DEFAULT.open_loop.p_line_C4 if on == "C4" else DEFAULT.open_loop.p_line
    p = run[f"controller.p_{on}"][after]
    assert (np.diff(p) >= 0.0).all() and p[-1] == line  # ramped, then held at line pressure
    ol = DEFAULT.open_loop
    rate = {2: ol.profile_12, 3: ol.profile_23, 4: ol.profile_34}[last].rate
    d = np.diff(p)[p[1:] < line]  # the ramp: the open-loop profile's rate
    assert d.size > 10 and np.allclose(d, rate * 1e-3, rtol=1e-9), d[:5]
    assert run[f"transmission.locked_{on}"][-1] == 1.0
