"""One panel per shift, on one time base, for a shift calibrator: the clutch
pressures commanded and applied (through the valves), the slips of the elements that move, the output shaft
torque, the vehicle jerk, and the engine torque with the engine's limits
(where the run has them); another run of the same shift overlaid (the open
loop against the closed loop), aligned at the shift command.  The shift
command (dotted) and end (dashed) are in every legend."""
from __future__ import annotations

import pathlib

import numpy as np

from .analysis import Run, jerk
from .physics.elements import ELEMENTS
from .units import RPM
from .plots import _plt, _save

#: before the command and after the end, s
BEFORE, AFTER = 0.2, 0.8
#: a commanded pressure that moves less than this over the window is not drawn
MOVES = {"p": 1e3}  # Pa


def _pressures(run: Run, m) -> list[str]:
    """The elements whose commanded pressure moves in the window."""
    return [e for e in ELEMENTS if f"controller.p_{e}" in run.columns
            and np.ptp(run[f"controller.p_{e}"][m]) > MOVES["p"]]


def _shifting(run: Run, shift: dict, m) -> list[str]:
    """The elements of the shift: the on-coming one, those whose pressure
    moves and those that lock or unlock in the window."""
    out = set(_pressures(run, m)) | {shift.get("oncoming")}
    out |= {e for e in ELEMENTS if f"transmission.locked_{e}" in run.columns
            and np.ptp(run[f"transmission.locked_{e}"][m]) > 0.5}
    return [e for e in ELEMENTS if e in out and f"transmission.slip_{e}" in run.columns]


def shift_panel(run: Run, shift: dict, path, title: str, other=None) -> pathlib.Path:
    """The panel of ``shift`` (a :func:`hm440.analysis.metrics` shift) of
    ``run``; ``other``: (label, run, its shift) drawn dashed over it,
    aligned at its command.  Time axis: seconds from the shift command."""
    plt = _plt()
    t0 = shift["command_time"]
    t_end = shift["end_time"]
    m = (run.t >= t0 - BEFORE) & (run.t <= t_end + AFTER)
    x = run.t[m] - t0
    runs = [("", run, m, x)]
    if other is not None:
        label, o, osh = other
        om = (o.t >= osh["command_time"] - BEFORE) & (o.t <= osh["end_time"] + AFTER)
        runs.append((label, o, om, o.t[om] - osh["command_time"]))
    fig, axes = plt.subplots(5, 1, figsize=(8, 11), sharex=True)
    fig.suptitle(title)
    p_ax, s_ax, T_ax, j_ax, e_ax = axes
    for label, r, rm, rx in runs:
        style = dict(ls="--", lw=1.0) if label else dict(lw=1.2)
        tag = f" ({label})" if label else ""
        for e in _pressures(r, rm):
            line, = p_ax.plot(rx, r[f"controller.p_{e}"][rm] / 1e5,
                              label=f"p_{e} commanded{tag}", **style)
            applied = f"transmission.p_{e}_applied"
            if not label and applied in r.columns:
                p_ax.plot(rx, r[applied][rm] / 1e5, ls="-.", lw=0.9, color=line.get_color(),
                          label=f"p_{e} applied (valve)")
        for e in _shifting(r, shift, rm):
            s_ax.plot(rx, r[f"transmission.slip_{e}"][rm] / RPM, label=f"slip {e}{tag}", **style)
        T_ax.plot(rx, r["transmission.shaft_torque"][rm], label=f"T_S{tag}", **style)
        j_ax.plot(rx, jerk(r)[rm], label=f"jerk{tag}", **style)
        e_ax.plot(rx, r["engine.engine_torque"][rm], label=f"engine torque{tag}", **style)
        if not label and "engine.torque_max" in r.columns:
            e_ax.plot(rx, r["engine.torque_max"][rm], "k:", lw=0.7, label="engine's torque_max")
            e_ax.plot(rx, r["engine.torque_min"][rm], "k-.", lw=0.7, label="engine's torque_min")
    for ax, ylabel in zip(axes, ("pressure (bar)", "slip (rpm)", "T_S (N.m)", "jerk (m/s^3)",
                                 "engine torque (N.m)")):
        ax.axvline(0.0, color="grey", ls=":", lw=0.8, label="shift command")
        ax.axvline(t_end - t0, color="grey", ls="--", lw=0.8, label="shift end")
        ax.set_ylabel(ylabel)
        ax.grid(True, alpha=0.4)
        ax.legend(fontsize=6, loc="upper right", ncol=2)
    axes[-1].set_xlabel(f"time from the shift command at {t0:.3f} s (s)")
    return _save(fig, path)


def shift_panels(run: Run, shifts: list[dict], out_dir, tag: str, caption: str,
                 others=None) -> list[pathlib.Path]:
    """A panel per shift of ``run``: ``fig_shift_<tag>_<k-(k+1)>.png``;
    ``others``: {shift name: (label, run, its shift)} overlaid."""
    out = pathlib.Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    return [shift_panel(run, s, out / f"fig_shift_{tag}_{s['shift']}.png",
                        f"{s['shift']} shift, {caption}", (others or {}).get(s["shift"]))
            for s in shifts]
