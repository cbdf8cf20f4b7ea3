"""The thesis rows of the report: each reproduced number beside the
thesis's, its tolerance and verdict (the tests' own, from
:data:`hm440.thesis.CLAIMS`), its figure, and the one-line verdict."""
from __future__ import annotations

from .analysis import Run
from .params import RPM
from .thesis import CLAIMS, TABLE_3_1_ENERGY as TABLE_3_1, tolerance_text, within


REASONS = {
    "command": (
        "The thesis's engine equations are not given.  Ours (docs/modelling.md, Engine) "
        "is calibrated to its one "
        "published point (262 N.m at 2000 rpm) and to the shaft torque of Table 4.2.1 at "
        "the shift; with it the 70 deg launch after the 12 deg warm-up reaches 32.3 mph "
        "sooner.  The launch runs near the converter stall speed (2000-2600 rpm), at the "
        "torque peak the thesis fixes, so no calibration of the unknowns moves it by 0.5 s "
        "without contradicting 262 N.m; the state at the shift, which chapter 4 starts "
        "from, matches Table 4.2.1."),
    "turbine": (
        "The thesis reads about 2800 rpm at the end of the shift, then an immediate drop "
        "to 2200 rpm.  Ours drops to {ours_after:.0f} rpm (0.5 s later, the 2nd-gear "
        "synchronous speed at the vehicle speed then), as the thesis's, from "
        "{ours_end:.0f} rpm: at our lock the on-coming clutch has pulled w_CR up less than "
        "in the thesis (section 3.1's jerk mechanism is weaker here, and so is the "
        "post-shift T_S peak).  The on-coming profile (docs/modelling.md, Open-loop shift "
        "control; Figure 3.1 missing) is chosen "
        "to meet Table 3.1 and the T_S targets; a harder end of shift raises both the "
        "turbine speed at the lock and the peak, but then T_S at the end exceeds 1500 N.m."),
    "peak": (
        "Our post-shift peak is lower and our T_S at the shift end is lower or higher "
        "with the oscillation's phase at the lock; the on-coming profile (docs/modelling.md, "
        "Open-loop shift control) is chosen "
        "to meet Table 3.1 and both character targets at once."),
}


def _pct(ours, thesis):
    return 100.0 * (ours - thesis) / abs(thesis)


#: the figure that shows each claim's quantity: (key prefix, figure stem), the
#: first match wins
CLAIM_FIGURES = [
    ("open_loop.table_3_1.", "fig_3_1_3_clutch_torques"),
    ("open_loop.table_4_2_1.w_", "fig_3_1_1_speeds"),
    ("open_loop.table_4_2_1.dT_S", "fig_3_1_7_shaft_torque_rate"),
    ("open_loop.resonance", "fig_3_5_shaft_torque"),
    ("open_loop.", "fig_3_1_4_shaft_torque"),
    ("closed_loop.table_4_2_2.w_T", "fig_4_2_1_turbine_speed"),
    ("closed_loop.phi", "fig_4_2_1_turbine_speed"),
    ("closed_loop.Delta", "fig_4_2_1_turbine_speed"),
    ("closed_loop.", "fig_4_2_2_shaft_torque"),
]


def figure_of(key: str) -> str:
    """The figure stem that shows claim ``key``."""
    return next(stem for prefix, stem in CLAIM_FIGURES if key.startswith(prefix))


def _claim(key: str, quantity: str, ours: float, reason: str = "") -> dict:
    """A report row for claim ``key`` of :data:`hm440.thesis.CLAIMS`: the
    tolerance and the verdict are the tests' own."""
    c = CLAIMS[key]
    return dict(quantity=quantity, thesis=c.thesis, ours=ours, unit=c.unit,
                tol=tolerance_text(key), ok=within(key, ours), reason=reason or c.achieved,
                figure=figure_of(key))


def open_loop_rows(run: Run, m: dict) -> list[dict]:
    """Rows {quantity, thesis, ours, unit, tol, ok, reason} for chapter 3."""
    rows = []
    sh = {s["shift"]: s for s in m["shifts"]}
    s12 = sh.get("1-2")
    if s12:
        t0 = s12["command_time"]
        rows.append(_claim("open_loop.t0_1_2", "1-2 shift command time", t0, REASONS["command"]))
        state = {"w_T": run.at("transmission.turbine_speed", t0),
                 "w_CR": run.at("transmission.w_CR", t0),
                 "T_S": run.at("transmission.shaft_torque", t0),
                 "dT_S": run.at("transmission.shaft_torque_rate", t0),
                 "w_V": run.at("driveline.wheel_speed", t0)}
        for k in ("w_T", "w_CR", "T_S", "dT_S", "w_V"):
            rows.append(_claim(f"open_loop.table_4_2_1.{k}",
                               f"Table 4.2.1 {k} at the 1-2 command", state[k]))
    for name in TABLE_3_1:
        if name in sh:
            rows.append(_claim(f"open_loop.table_3_1.{name}",
                               f"Table 3.1 clutch energy {name} ({sh[name]['oncoming']})",
                               sh[name]["clutch_energy_J"]))
    res = m["resonance"]
    for key, claim, label in (("inertia_phase_1_2_rad_s", "resonance_inertia_phase",
                               "1-2 inertia phase"),
                              ("second_gear_rad_s", "resonance_second_gear", "2nd gear")):
        rows.append(_claim(f"open_loop.{claim}", f"shaft resonance measured from T_S, {label}",
                           res[key]))
    if s12:
        rows.append(_claim("open_loop.T_S_end_1_2", "1-2: T_S at the shift end (thesis: a "
                           "bound, \"less than 1500\")", s12["shaft_torque_at_end_Nm"]))
        rows.append(_claim("open_loop.T_S_peak_1_2", "1-2: T_S peak within 1 s after the end",
                           s12["shaft_torque_peak_Nm"], REASONS["peak"]))
        t1 = s12["end_time"]
        w_after = run.at("transmission.turbine_speed", t1 + 0.5) / RPM
        w_end = s12["turbine_speed_rpm_at_end"]
        rows.append(dict(quantity="1-2: turbine speed at the shift end (thesis: "
                                  "\"approximately 2800\", read off Figure 3.1.1)", thesis=2800.0,
                         ours=w_end, unit="rpm", tol="near", ok=None,
                         reason=REASONS["turbine"].format(ours_after=w_after, ours_end=w_end)))
        rows.append(dict(quantity="1-2: turbine speed after the end (thesis: \"immediately "
                                  "drops to 2200\", read off Figure 3.1.1; ours 0.5 s later)",
                         thesis=2200.0, ours=w_after, unit="rpm", tol="toward", ok=None,
                         reason=""))
    return rows


def verdict(rows) -> str:
    """One line: how many of the thesis rows the report compares are met,
    missed (each with its reason in the report) and without a target."""
    met = sum(r["ok"] is True for r in rows)
    missed = sum(r["ok"] is False for r in rows)
    free = sum(r["ok"] is None for r in rows)
    return (f"thesis rows: {met} of {len(rows)} met, {missed} missed (each with its reason in "
            f"the report), {free} without a numeric target")


def rows_markdown(rows) -> str:
    lines = ["| quantity | thesis | ours | difference | unit | target | figure | met |",
             "|---|---:|---:|---:|---|---|---|---|"]
    notes = []
    for r in rows:
        met = {True: "yes", False: "**no**", None: "-"}[r["ok"]]
        fig = f"[{r['figure']}](#{r['figure']})" if r.get("figure") else "-"
        lines.append(f"| {r['quantity']} | {r['thesis']:.6g} | {r['ours']:.6g} | "
                     f"{_pct(r['ours'], r['thesis']):+.1f} % | {r['unit']} | {r['tol']} | "
                     f"{fig} | {met} |")
        if r.get("reason") and r["ok"] is not True:
            notes.append(f"* **{r['quantity']}**: {r['reason']}")
    return "\n".join(lines) + ("\n\n" + "\n".join(notes) if notes else "") + "\n"




def closed_loop_rows(m: dict, label: str) -> list[dict]:
    rows = [_claim("closed_loop.t1", f"{label}: t1 (torque phase end)", m["t1"])]
    for k in ("w_T", "w_CR", "T_S", "dT_S", "w_V"):
        rows.append(_claim(f"closed_loop.table_4_2_2.{k}", f"{label}: Table 4.2.2 {k} at t1",
                           m["state_t1"][k]))
    if m.get("phi_rad") is not None:
        rows.append(_claim("closed_loop.phi", f"{label}: phase phi", m["phi_rad"]))
        rows.append(_claim("closed_loop.Delta", f"{label}: Delta", m["Delta_s"]))
    rows.append(_claim("closed_loop.t_end", f"{label}: shift end", m["t_end"]))
    return rows
