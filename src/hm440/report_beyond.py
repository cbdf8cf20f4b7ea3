"""The report's sections beyond the thesis: the 1-2 shift a realizable
engine can make, and every upshift closed loop."""
from __future__ import annotations

from .analysis import Run
from .reference import open_loop
from .report_text import TEMPLATES


def realizable_section(fig_dir) -> tuple[str, dict, list]:
    """The realizable 1-2 shift's table and figures: the 1-2 shift at 70 and 30 deg from the
    open loop's own state, open loop against the thesis's closed loop (ideal
    engine actuator) and the engine-limited ones (realizable engine, without
    and with the shaft-torque observer)."""
    from . import realizable
    from .plots import realizable_figures

    parts, metrics_, figs = [], {}, []
    for th in realizable.THROTTLES:
        res = realizable.runs(th)
        text, rows = realizable.table(res)
        st = res["start"]
        parts.append(TEMPLATES["realizable_throttle"].format(
            throttle=th, t0=st["t0"], w_T=st["w"][1], T_S=st["T_S"], w_P=st["w_P_open"],
            table=text))
        metrics_[f"{th:.0f}deg"] = rows
        figs += realizable_figures(res, th, fig_dir)
    return TEMPLATES["realizable"].format(items="".join(parts)), metrics_, figs


def upshifts_section(fig_dir) -> tuple[str, dict, list]:
    """Every upshift's tables and figures: every upshift closed loop (engine-
    limited, realizable engine, shift map) against the open loop, on the
    chapter-3 drive and on a tip-out (70 deg, back to 20 deg at 5 s; the
    open loop shifting by the same map), both on the damped vehicle."""
    from dataclasses import replace

    from .analysis import (FLARE_LIMIT_RPM, TIE_UP_LIMIT_NM, lockup_events, shift_metrics,
                           upshift_quality)
    from .params import with_values
    from .plots import upshift_figures
    from .plots_shift import shift_panels
    from .profiles import profile
    from .reference import closed_loop_upshifts
    from .scenarios import SAMPLED_GAINS

    # the damped vehicle (beyond the thesis), the open loop's too
    damped = profile("damped")
    base = with_values(replace(damped, closed_loop=replace(damped.closed_loop, **SAMPLED_GAINS)),
                       {"engine.actuator": "realizable"})
    tip = {"open_loop.t_tip_out": 5.0, "open_loop.throttle_tip_out": 20.0}
    c, r, _ = closed_loop_upshifts(base)
    closed = Run(c, r)
    oc, orow, _ = open_loop(damped)
    open_run = Run(oc, orow)
    oc, orow, _ = open_loop(with_values(damped, {**tip, "shift_map.in_open_loop": True}),
                            stop_time=16.0)
    tip_open = Run(oc, orow)
    c, r, _ = closed_loop_upshifts(with_values(base, tip), stop_time=16.0)
    tip_closed = Run(c, r)
    parts, metrics_ = [], {}
    figs = upshift_figures(open_run, closed, fig_dir, "drive")
    figs += upshift_figures(tip_open, tip_closed, fig_dir, "tip_out")
    for name, tag, caption, o, cl in (
            ("chapter-3 drive (70 deg)", "closed_upshifts", "every upshift closed loop",
             open_run, closed),
            ("tip-out: 70 deg, 20 deg from 5 s", "closed_tip_out", "closed loop, tip-out at 5 s",
             tip_open, tip_closed)):
        so, sc = shift_metrics(o), shift_metrics(cl)
        qo, qc = upshift_quality(o, so), upshift_quality(cl, sc)
        lu = lockup_events(cl, sc)  # (the open loop never locks the converter)
        rows = [TEMPLATES["lockup_row"].format(**e) for e in lu]
        for a, b in zip(qo, qc):
            rows.append(TEMPLATES["upshift_row"].format(
                shift=a["shift"], **{f"o_{k}": v for k, v in a.items() if k != "shift"},
                **{f"c_{k}": v for k, v in b.items() if k != "shift"}))
        parts.append(TEMPLATES["upshift_table"].format(name=name, rows="".join(rows)))
        metrics_[name] = {"open_loop": qo, "closed_loop": qc, "closed_loop_lockups": lu}
        # a panel per upshift, closed loop, the open loop's same shift dashed over it
        figs += shift_panels(cl, sc, fig_dir, tag, f"{caption}; open loop dashed",
                             {s["shift"]: ("open loop", o, s) for s in so})
    text = TEMPLATES["upshifts"].format(flare=FLARE_LIMIT_RPM, tie=TIE_UP_LIMIT_NM,
                                        tables="".join(parts))
    return text, metrics_, figs
