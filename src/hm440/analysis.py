"""Shift metrics of a run(metrics.json): shift times, clutch
energy (eq. 3.1), speeds and torques at the shift points, the shaft
resonance frequencies measured from the simulated T_S, jerk."""
from __future__ import annotations

import math

import numpy as np

from .params import DEFAULT, RPM
from .shifts import find_shifts



class Run:
    """A result table: ``time`` and ``<component>.<variable>`` columns."""

    def __init__(self, columns, rows):
        self.columns = list(columns)
        self.data = np.asarray(rows, dtype=float)
        if self.data.ndim != 2 or self.data.shape[1] != len(self.columns):
            raise ValueError("result rows do not match the columns")
        self.index = {c: i for i, c in enumerate(self.columns)}
        if "time" not in self.index:
            raise ValueError("result has no 'time' column")
        if not np.all(np.isfinite(self.data)):
            bad = [c for c, i in self.index.items() if not np.all(np.isfinite(self.data[:, i]))]
            raise ValueError(f"result has non-finite values in {bad[:5]}")

    def __getitem__(self, name) -> np.ndarray:
        try:
            return self.data[:, self.index[name]]
        except KeyError:
            raise KeyError(f"result has no column {name!r}") from None

    @property
    def t(self) -> np.ndarray:
        return self["time"]

    def at(self, name, time) -> float:
        return float(np.interp(time, self.t, self[name]))


def shift_events(run: Run) -> list[dict]:
    """Command, torque-phase end and end of each upshift from the
    controller's shift_phase (0 none, 1 torque phase, 2 inertia phase)."""
    ph = run["controller.shift_phase"]
    t = run.t
    events = []
    cur = None
    for i in range(1, len(ph)):
        a, b = ph[i - 1], ph[i]
        if a == 0 and b == 1:
            cur = {"command_time": float(t[i])}
        elif cur is not None and a == 1 and b == 2:
            cur["torque_phase_end_time"] = float(t[i])
        elif cur is not None and a == 2 and b == 0:
            cur["end_time"] = float(t[i])
            events.append(cur)
            cur = None
    return events


def _crossing(t, y, i):
    """Time in (t[i-1], t[i]] where y, extrapolated linearly from rows i-2
    and i-1, reaches zero (the event between two samples)."""
    if i < 2:
        return float(t[i])
    y1, y2 = y[i - 2], y[i - 1]
    if y1 == y2:
        return float(t[i])
    tc = t[i - 1] + y2 * (t[i - 1] - t[i - 2]) / (y1 - y2)
    return float(min(max(tc, t[i - 1]), t[i]))


def oscillation_frequency(t, y) -> float:
    """Angular frequency (rad/s) of the oscillation in y: least-squares fit
    of a linear trend plus an exponentially growing or decaying sinusoid,
    started from the mean spacing of the zero crossings about the trend."""
    from scipy.optimize import curve_fit

    t = np.asarray(t, float)
    y = np.asarray(y, float)
    if len(t) < 12:
        return math.nan
    tt = t - t[0]
    r = y - np.polyval(np.polyfit(tt, y, 1), tt)
    s = np.signbit(r)
    idx = np.nonzero(s[1:] != s[:-1])[0]
    if len(idx) < 3:
        return math.nan
    w0 = math.pi / float(np.mean(np.diff(tt[idx])))
    amp = 0.5 * (r.max() - r.min())

    def model(x, c0, c1, a, sig, w, ph):
        return c0 + c1 * x + a * np.exp(-sig * x) * np.cos(w * x + ph)

    best = None
    for ph in np.linspace(0, 2 * math.pi, 8, endpoint=False):
        try:
            p, _ = curve_fit(model, tt, y, p0=[y.mean(), 0.0, amp, 0.0, w0, ph], maxfev=4000)
        except RuntimeError:
            continue
        res = float(np.sum((model(tt, *p) - y) ** 2))
        if best is None or res < best[0]:
            best = (res, abs(p[4]))
    return math.nan if best is None else best[1]


#: the thesis's 2nd-gear window (7.625-7.975 s) relative to its shift end
#: (7.575 s, the end of its inertia-phase window)
SECOND_GEAR_WINDOW = (0.05, 0.40)


def resonance(run: Run, shifts: list[dict], second_gear_window=SECOND_GEAR_WINDOW) -> dict:
    """Shaft resonances measured from T_S in the thesis's two windows: the
    1-2 inertia phase (its 7.225-7.575 s) and 2nd gear (0.05-0.40 s after the
    shift end).  The 2nd-gear oscillation is damped by the converter
    (zeta about 0.2), so the measured frequency depends on the window: 64.5
    rad/s over 0-0.3 s, 71.3 rad/s over the thesis's window."""
    out = {"inertia_phase_1_2_rad_s": math.nan, "second_gear_rad_s": math.nan}
    if not shifts:
        return out
    s = shifts[0]
    t, T_S = run.t, run["transmission.shaft_torque"]
    m = (t >= s["torque_phase_end_time"]) & (t <= s["end_time"])
    out["inertia_phase_1_2_rad_s"] = oscillation_frequency(t[m], T_S[m])
    a, b = s["end_time"] + second_gear_window[0], s["end_time"] + second_gear_window[1]
    if len(shifts) > 1:
        b = min(b, shifts[1]["command_time"])
    m = (t >= a) & (t <= b)
    out["second_gear_rad_s"] = oscillation_frequency(t[m], T_S[m])
    return out


def shift_metrics(run: Run) -> list[dict]:
    """The metrics.json ``shifts`` list.  The command time is the controller's
    sample; the torque-phase end (the off-going reaction reaching zero) and
    the end (the on-coming slip reaching zero) are located between samples."""
    out = []
    t = run.t
    for sh in find_shifts(run):
        on, off = sh["oncoming"], sh["offgoing"]
        if on is None:  # (a skip shift: no single on-coming element to measure)
            continue
        i0 = sh["i_command"]
        t0 = float(t[i0])
        lk = run[f"transmission.locked_{on}"]
        i_end = i0 + int(np.argmax(lk[i0:] > 0.5))
        t1 = _crossing(t, run[f"transmission.slip_{on}"], i_end)
        lo = run[f"transmission.locked_{off}"]
        T_off = run[f"transmission.T_{off}"]
        sign0 = 1.0 if T_off[i0] >= 0 else -1.0
        released = (lo[i0:] < 0.5) | (T_off[i0:] * sign0 <= 0.0)
        i_tp = i0 + int(np.argmax(released))
        t_tp = _crossing(t, T_off, i_tp)
        after = (t >= t1) & (t <= t1 + 1.0)
        out.append({
            "shift": sh["shift"], "kind": sh["kind"], "from_gear": sh["from_gear"],
            "to_gear": sh["to_gear"], "oncoming": on, "offgoing": off,
            "command_time": t0,
            "torque_phase_end_time": t_tp,
            "end_time": t1,
            "clutch_energy_J": run.at(f"transmission.E_{on}", t1) - run.at(f"transmission.E_{on}", t0),
            "vehicle_speed_mph_at_command": run.at("driveline.vehicle_speed_mph", t0),
            "turbine_speed_rpm_at_end": run.at("transmission.turbine_speed", t1) * 60 / (2 * math.pi),
            "shaft_torque_at_end_Nm": run.at("transmission.shaft_torque", t1),
            "shaft_torque_peak_Nm": float(np.max(run["transmission.shaft_torque"][after])),
        })
    return out


#: the upshift quality limits (ours): the turbine never more than this above its
#: synchronous speed of the gear being left (a flare: the off-going element
#: let go before the on-coming one carries the torque), rpm ...
FLARE_LIMIT_RPM = 50.0
#: ... and the off-going element never holds more than this against its
#: reaction's direction at the command while the on-coming one slips (a
#: tie-up: both elements holding, fighting each other), N.m
TIE_UP_LIMIT_NM = 20.0


#: the window over which a shift's ringing is measured, s from the lock
RINGING_WINDOW = 1.0


def ringing(t, y, t_from: float, window: float = RINGING_WINDOW) -> float:
    """Peak-to-peak of ``y`` about its quadratic trend over [t_from, t_from +
    window] (ours): what rings after a shift, without the slow drift a
    gear's torque has as the engine's air-path torque and the road load
    change with speed (about 12 N.m/s in 2nd at 70 deg; the driveline's surge
    mode, 6 Hz, makes 6 periods in a second, which a quadratic does not
    follow; a wave the window does not hold whole periods of reads up to
    13 % high, the trend taking a little of it).  NaN with fewer than 4
    samples in the window."""
    w = (t >= t_from) & (t <= t_from + window)
    if np.count_nonzero(w) < 4:
        return math.nan
    x = t[w] - t_from
    trend = np.polyval(np.polyfit(x, y[w], 2), x)
    return float(np.ptp(y[w] - trend))


def lockup_events(run: Run, shifts: list[dict] | None = None) -> list[dict]:
    """Every engagement of the converter's lock-up clutch: {"shift":
    "lock-up", command_s (the LU pressure command leaving zero, else the
    applied pressure), end_time (the lock), shift_time_s, oncoming_energy_kJ
    (the LU clutch's), peak_jerk_m_s3 (command to 0.5 s after the lock),
    T_S_ringing_Nm (:func:`ringing` over 1 s from the lock)}; both windows
    end at the next shift command (``shifts``: :func:`shift_metrics`), so
    a shift's own jerk is not the lock-up's."""
    if "transmission.locked_LU" not in run.columns:
        return []
    commands = [sh["command_time"] for sh in (shift_metrics(run) if shifts is None else shifts)]
    t, lk = run.t, run["transmission.locked_LU"] > 0.5
    name = "controller.p_LU" if "controller.p_LU" in run.columns else "transmission.p_LU_applied"
    p = run[name] if name in run.columns else np.zeros_like(t)
    j = jerk(run)
    out = []
    for i in range(1, len(t)):
        if not lk[i] or lk[i - 1]:
            continue
        k = i
        while k > 0 and p[k - 1] > 0.0 and not lk[k - 1]:
            k -= 1
        t0, te = float(t[k]), float(t[i])
        nxt = min([c for c in commands if c > te], default=math.inf)
        out.append({"shift": "lock-up", "command_s": t0, "end_time": te,
                    "shift_time_s": te - t0,
                    "oncoming_energy_kJ": (run.at("transmission.E_LU", te)
                                           - run.at("transmission.E_LU", t0)) / 1e3,
                    "peak_jerk_m_s3": float(np.max(np.abs(
                        j[(t >= t0) & (t <= min(te + 0.5, nxt))]))),
                    "T_S_ringing_Nm": ringing(t, run["transmission.shaft_torque"], te,
                                              min(RINGING_WINDOW, nxt - te))})
    return out


def upshift_quality(run: Run, shifts: list[dict] | None = None) -> list[dict]:
    """Per shift (:func:`shift_metrics`, up or down, open or closed loop): shift time
    (command to the on-coming's lock), on-coming energy, peak |jerk| from
    the command to 0.5 s after the lock, T_S peak-to-peak over 0.5 s after
    the lock, the flare (the turbine's most above G_g w_CR, the synchronous
    speed of the lower gear g of the two, rpm) and the tie-up (the off-going element's most
    torque against its reaction's sign at the command while it is locked,
    N.m)."""
    from .physics.gearbox import GEARS, GearboxSolver

    solver = GearboxSolver(DEFAULT)
    shifts = shift_metrics(run) if shifts is None else shifts
    t, j = run.t, jerk(run)
    out = []
    for sh in shifts:
        t0, te = sh["command_time"], sh["end_time"]
        w = (t >= t0) & (t <= te)
        # the synchronous speed of the lower of the two gears: an upshift's old
        # gear, a downshift's new one
        G = solver.gear_ratio(GEARS[min(sh["from_gear"], sh["to_gear"])])
        flare = np.max(run["transmission.turbine_speed"][w] - G * run["transmission.w_CR"][w])
        off = sh["offgoing"]
        T_off = run[f"transmission.T_{off}"][w]
        sign0 = 1.0 if T_off[0] >= 0 else -1.0
        held = run[f"transmission.locked_{off}"][w] > 0.5
        tie = float(np.max(np.where(held, -sign0 * T_off, 0.0))) if held.any() else 0.0
        after = (t >= te) & (t <= te + 0.5)
        out.append({"shift": sh["shift"], "command_s": t0, "shift_time_s": te - t0,
                    "oncoming_energy_kJ": sh["clutch_energy_J"] / 1e3,
                    "peak_jerk_m_s3": float(np.max(np.abs(j[(t >= t0) & (t <= te + 0.5)]))),
                    "T_S_peak_to_peak_after_Nm": float(np.ptp(run["transmission.shaft_torque"][after])),
                    "T_S_ringing_Nm": ringing(t, run["transmission.shaft_torque"], te),
                    "flare_rpm": float(max(flare, 0.0) / RPM), "tie_up_Nm": max(tie, 0.0)})
    return out


def jerk(run: Run) -> np.ndarray:
    """Vehicle jerk, m/s^3 (derivative of the vehicle acceleration)."""
    return np.gradient(run["driveline.vehicle_acceleration"], run.t)


def metrics(run: Run) -> dict:
    shifts = shift_metrics(run)
    return {"shifts": shifts, "resonance": resonance(run, shifts)}


def closed_loop_metrics(run: Run, ctl_state: dict | None = None) -> dict:
    """metrics.json ``closed_loop``: t0, t1, t_end (the controller's shift end,
    from which the engine torque is held; the thesis's 7.548 s), t_lock_C2,
    phi, Delta,
    the state at t1, the largest tracking errors (as the controller sees them,
    and the plant's T_S against T_SD), and the post-shift T_S
    flatness (peak-to-peak over 0.5 s after the end, relative to its mean)
    and its ringing over 1 s from C2's lock (:func:`ringing`)."""
    t = run.t
    ph = run["controller.shift_phase"]
    i0 = int(np.argmax(ph > 0))
    t0 = float(t[i0])
    i1 = i0 + int(np.argmax(ph[i0:] == 2))
    t1 = float(t[i1])
    i_end = i1 + int(np.argmax(ph[i1:] == 0))
    t_end = float(t[i_end])  # the controller's shift end: engine torque held from here
    lk = run["transmission.locked_C2"]
    i_lk = i1 + int(np.argmax(lk[i1:] > 0.5))
    t_lock = _crossing(t, run["transmission.slip_C2"], i_lk)
    after = (t >= t_end) & (t <= t_end + 0.5)
    T_after = run["transmission.shaft_torque"][after]
    active = (t >= t0) & (t <= t_end)
    out = {
        "t0": t0, "t1": t1, "t_end": t_end, "t_lock_C2": t_lock,
        "state_t1": {"w_T": run.at("transmission.turbine_speed", t1),
                     "w_CR": run.at("transmission.w_CR", t1),
                     "T_S": run.at("transmission.shaft_torque", t1),
                     "dT_S": run.at("transmission.shaft_torque_rate", t1),
                     "w_V": run.at("driveline.wheel_speed", t1)},
        "max_abs_eps1_Nm": float(np.max(np.abs(run["controller.eps1"][active]))),
        "max_abs_eps2_rad_s": float(np.max(np.abs(run["controller.eps2"][active]))),
        "max_abs_eps1_rel": float(np.max(np.abs(run["controller.eps1"][active])
                                         / np.abs(run["transmission.shaft_torque"][active]))),
        # the plant's T_S against the controller's T_SD: eps1 as the controller
        # sees it is against its measured (or observed) T_S
        "max_abs_eps1_true_rel": float(np.max(np.abs(
            (run["transmission.shaft_torque"][active] - run["controller.T_SD"][active])
            / run["transmission.shaft_torque"][active]))),
        "T_S_peak_to_peak_after_Nm": float(np.ptp(T_after)) if len(T_after) else math.nan,
        "T_S_mean_after_Nm": float(np.mean(T_after)) if len(T_after) else math.nan,
        "T_S_ringing_Nm": ringing(t, run["transmission.shaft_torque"], t_lock),
        # the law's own steps (t0 to the last decision before the end), and
        # the step into the torque held from t_end
        "max_engine_torque_step_Nm": float(np.max(np.abs(np.diff(
            run["controller.torque_request"][active][:-1])))),
        "engine_torque_step_at_end_Nm": float(abs(
            run["controller.torque_request"][i_end] - run["controller.torque_request"][i_end - 1])),
    }
    if ctl_state:
        out["phi_rad"] = ctl_state.get("phi")
        out["Delta_s"] = ctl_state.get("delta")
    elif "controller.phi" in run.columns and run["controller.t1"][-1] > 0.0:
        # a co-simulation: the Controller FMU's outputs, fixed at t1
        out["phi_rad"] = float(run["controller.phi"][-1])
        out["Delta_s"] = float(run["controller.Delta"][-1])
    return out
