"""The 1-2 shift as this engine can make it: the open loop, the
thesis's closed loop (ideal engine actuator), the engine-limited closed loop
(realizable actuator, closed_loop.trajectory = engine_limited) and the same
with the shaft-torque observer, each started from the open-loop run's own
state at its 1-2 command, at 70 deg (the thesis's throttle) and 30 deg part
throttle.  Monolithic runs (:mod:`hm440.reference`), sampled at 1 ms as the
Controller FMU is."""
from __future__ import annotations

from dataclasses import replace

import numpy as np

from .analysis import Run, closed_loop_metrics, jerk, shift_metrics
from .params import DEFAULT, HM440, with_values
from .reference import closed_loop, open_loop_12
from .scenarios import SAMPLED_GAINS

THROTTLES = (70.0, 30.0)
#: the closed-loop variants: label, parameter values
VARIANTS = (
    ("thesis closed loop, ideal engine actuator", {}),
    ("engine-limited closed loop, realizable engine",
     {"engine.actuator": "realizable", "closed_loop.trajectory": "engine_limited"}),
    ("engine-limited, realizable engine, shaft-torque observer",
     {"engine.actuator": "realizable", "closed_loop.trajectory": "engine_limited",
      "closed_loop.observer": True}),
)


def runs(throttle: float, params: HM440 = DEFAULT) -> dict:
    """{"open": (Run, shift metrics), label: (Run, closed-loop metrics, controller state)}
    at ``throttle`` after the warm-up."""
    p = with_values(params, {"open_loop.throttle": throttle})
    cols, rows, start = open_loop_12(p)
    ol = Run(cols, rows)
    out = {"open": (ol, shift_metrics(ol)[0]), "start": start}
    pc = replace(p, closed_loop=replace(p.closed_loop, **SAMPLED_GAINS))
    for label, vals in VARIANTS:
        q = with_values(pc, vals)
        c, r, st = closed_loop(q, continuous=False, start=start,
                               stop_time=start["t0"] + q.closed_loop.max_shift_time + 1.0)
        run = Run(c, r)
        out[label] = (run, closed_loop_metrics(run, st), st)
    return out


def row(run: Run, t0: float, t1: float, t_lock: float) -> dict:
    """Shift time (command to C2's lock), C2 energy, peak |jerk| to 0.5 s
    after the lock, T_S's dip in the torque phase (T_S at the command less
    its least before t1), the peak engine torque and the engine's limit
    at the peak active request (its air-path torque)."""
    t = run.t
    win = (t >= t0) & (t <= t_lock)
    tp = (t >= t0) & (t <= t1)
    jw = (t >= t0) & (t <= t_lock + 0.5)
    T_E = run["engine.engine_torque"]
    if "controller.torque_request" in run.columns:  # the peak active request, the limit there
        act = win & (run["controller.torque_request_active"] > 0.5)
        act = act if act.any() else win
        i = int(np.argmax(np.where(act, run["controller.torque_request"], -np.inf)))
        req, limit = float(run["controller.torque_request"][i]), float(run["engine.torque_max"][i])
    else:  # the open loop runs on its air path: its torque is the limit
        i = int(np.argmax(np.where(win, T_E, -np.inf)))
        req = limit = float(T_E[i])
    T_S = run["transmission.shaft_torque"]
    return {"shift_time_s": t_lock - t0,
            "C2_energy_kJ": (run.at("transmission.E_C2", t_lock)
                             - run.at("transmission.E_C2", t0)) / 1e3,
            "peak_jerk_m_s3": float(np.max(np.abs(jerk(run)[jw]))),
            "T_S_dip_Nm": float(run.at("transmission.shaft_torque", t0) - np.min(T_S[tp])),
            "peak_engine_torque_Nm": float(np.max(T_E[win])), "peak_request_Nm": req,
            "engine_limit_Nm": limit}


def table(results: dict) -> tuple[str, dict]:
    """Markdown table and metrics for one throttle's :func:`runs`."""
    ol, s12 = results["open"]
    rows = {"open loop": row(ol, s12["command_time"], s12["torque_phase_end_time"],
                             s12["end_time"])}
    for label, _ in VARIANTS:
        run, m, _ = results[label]
        rows[label] = row(run, m["t0"], m["t1"], m["t_lock_C2"])
        rows[label]["max_abs_eps1_true_rel"] = m["max_abs_eps1_true_rel"]
        rows[label]["T_S_peak_to_peak_after_Nm"] = m["T_S_peak_to_peak_after_Nm"]
    lines = ["| run | shift time (s) | C2 energy (kJ) | peak jerk (m/s^3) | T_S dip, torque "
             "phase (N.m) | peak engine torque requested / delivered / engine's limit (N.m) |",
             "|---|---|---|---|---|---|"]
    for label, r in rows.items():
        lines.append(f"| {label} | {r['shift_time_s']:.3f} | {r['C2_energy_kJ']:.2f} | "
                     f"{r['peak_jerk_m_s3']:.1f} | {r['T_S_dip_Nm']:.0f} | "
                     f"{r['peak_request_Nm']:.0f} / {r['peak_engine_torque_Nm']:.0f} / "
                     f"{r['engine_limit_Nm']:.0f} |")
    return "\n".join(lines) + "\n", rows
