"""``hm440 report``: the metrics of any result CSV (a reference or a
co-simulation, open or closed loop, up- and downshifts) for machines
(metrics.json) and as a table for a person."""
from __future__ import annotations

from .analysis import (Run, closed_loop_metrics, lockup_events, resonance, shift_metrics,
                       upshift_quality)


def is_closed_loop(run: Run) -> bool:
    """A run of the chapter-4 controller: its torque request was active (a
    co-simulation records every output), or it has the tracking errors (a
    reference run records what it ran)."""
    if "controller.torque_request_active" in run.columns:
        return bool(run["controller.torque_request_active"].max() > 0.5)
    return "controller.eps1" in run.columns


def summarize(run: Run) -> dict:
    """{"shifts", "quality", "lockups", "resonance", and "closed_loop" for a
    closed loop}."""
    shifts = shift_metrics(run)
    out = {"shifts": shifts, "quality": upshift_quality(run, shifts),
           "lockups": lockup_events(run, shifts),
           "resonance": resonance(run, shifts) if shifts else {}}
    if is_closed_loop(run):
        out["closed_loop"] = closed_loop_metrics(run)
    if "engine.fuel_rate" in run.columns:
        out["fuel"] = fuel(run)
    return out


def fuel(run: Run) -> dict:
    """The fuel the engine burnt over the run and its mean rate: the Engine
    FMU's fuel_used (its integral of fuel_rate, at every step whatever the
    output interval) from the first row to the last, else fuel_rate
    integrated over the recorded rows (trapezoidal; a reference run)."""
    import numpy as np

    t = run.t
    if "engine.fuel_used" in run.columns:
        m = run["engine.fuel_used"]
        used = float(m[-1] - m[0])
    else:
        q = run["engine.fuel_rate"]
        used = float(np.sum(0.5 * (q[1:] + q[:-1]) * np.diff(t))) if len(t) > 1 else 0.0
    span = float(t[-1] - t[0])
    return {"fuel_used_kg": used, "mean_fuel_rate_g_s": 1e3 * used / span if span else 0.0,
            "duration_s": span}


#: the table's columns: (header, key in shifts or quality, format)
_COLUMNS = [("shift", "shift", "{}"), ("kind", "kind", "{}"),
            ("command (s)", "command_time", "{:.3f}"), ("end (s)", "end_time", "{:.3f}"),
            ("shift time (s)", "shift_time_s", "{:.3f}"),
            ("on-coming", "oncoming", "{}"), ("energy (kJ)", "oncoming_energy_kJ", "{:.2f}"),
            ("T_S peak after (N.m)", "shaft_torque_peak_Nm", "{:.0f}"),
            ("peak jerk (m/s^3)", "peak_jerk_m_s3", "{:.1f}"),
            ("T_S ringing (N.m)", "T_S_ringing_Nm", "{:.2f}"),
            ("flare (rpm)", "flare_rpm", "{:.1f}"), ("tie-up (N.m)", "tie_up_Nm", "{:.1f}")]


def _cell(row: dict, key: str, fmt: str) -> str:
    return fmt.format(row[key]) if key in row else "-"


def text(m: dict) -> str:
    """The summary as a table for a person."""
    lines = []
    if not m["shifts"] and not m.get("lockups"):
        lines.append("no shift in this run (no change of transmission.gear)")
    else:
        events = [{**s, **q} for s, q in zip(m["shifts"], m["quality"])]
        events += [{**e, "command_time": e["command_s"], "kind": "lock-up", "oncoming": "LU"}
                   for e in m.get("lockups", ())]
        events.sort(key=lambda e: e["command_time"])
        rows = [[_cell(e, key, fmt) for _, key, fmt in _COLUMNS] for e in events]
        heads = [h for h, _, _ in _COLUMNS]
        width = [max(len(h), *(len(r[i]) for r in rows)) for i, h in enumerate(heads)]
        lines.append("  ".join(h.rjust(w) for h, w in zip(heads, width)))
        lines += ["  ".join(c.rjust(w) for c, w in zip(r, width)) for r in rows]
    if "fuel" in m:
        f = m["fuel"]
        lines.append(f"fuel used: {1e3 * f['fuel_used_kg']:.1f} g over {f['duration_s']:.1f} s "
                     f"({f['mean_fuel_rate_g_s']:.2f} g/s)")
    cl = m.get("closed_loop")
    if cl:
        lines.append(f"closed loop: t0 {cl['t0']:.3f} s, t1 {cl['t1']:.4f} s (torque phase end), "
                     f"end {cl['t_end']:.4f} s; max |eps1| {cl['max_abs_eps1_Nm']:.2f} N.m "
                     f"({100 * cl['max_abs_eps1_rel']:.3f} % of T_S), max |eps2| "
                     f"{cl['max_abs_eps2_rad_s']:.3f} rad/s")
    return "\n".join(lines)
