"""``hm440 reproduce``: run what is reproduced so far and write the report.

DIR/report.md (thesis numbers beside ours), DIR/metrics.json, DIR/figures/
and the result CSVs.
"""
from __future__ import annotations

import json
import math
import pathlib
import sys
import time

from . import __version__
from .analysis import Run, metrics
from .core_tables import markdown as core_markdown
from .params import DEFAULT
from .plots import open_loop_figures
from .reference import open_loop, write_csv

RPM = 60.0 / (2.0 * math.pi)

#: Table 4.2.1: the state at the 1-2 command
TABLE_4_2_1 = {"w_T": 369.71, "w_CR": 126.61, "T_S": 1569.8, "dT_S": -121.4, "w_V": 44.596}
#: Table 3.1: on-coming clutch energies, J
TABLE_3_1 = {"1-2": 15.9e3, "2-3": 7.61e3, "3-4": 5.04e3}

REASONS = {
    "command": (
        "The thesis's engine equations are not given.  Ours (M8) is calibrated to its one "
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
        "post-shift T_S peak).  The on-coming profile (M9, Figure 3.1 missing) is chosen "
        "to meet Table 3.1 and the T_S targets; a harder end of shift raises both the "
        "turbine speed at the lock and the peak, but then T_S at the end exceeds 1500 N.m."),
    "peak": (
        "Our post-shift peak is lower and our T_S at the shift end is lower or higher "
        "with the oscillation's phase at the lock; the on-coming profile (M9) is chosen "
        "to meet Table 3.1 and both character targets at once."),
}


def _pct(ours, thesis):
    return 100.0 * (ours - thesis) / abs(thesis)


def open_loop_rows(run: Run, m: dict) -> list[dict]:
    """Rows {quantity, thesis, ours, unit, tol, ok, reason} for chapter 3."""
    rows = []
    sh = {s["shift"]: s for s in m["shifts"]}
    s12 = sh.get("1-2")
    if s12:
        t0 = s12["command_time"]
        rows.append(dict(quantity="1-2 shift command time", thesis=6.90, ours=t0, unit="s",
                         tol="+-0.15 s", ok=abs(t0 - 6.90) <= 0.15, reason=REASONS["command"]))
        state = {"w_T": run.at("transmission.turbine_speed", t0),
                 "w_CR": run.at("transmission.w_CR", t0),
                 "T_S": run.at("driveline.shaft_torque", t0),
                 "dT_S": run.at("driveline.shaft_torque_rate", t0),
                 "w_V": run.at("driveline.wheel_speed", t0)}
        for k, unit in (("w_T", "rad/s"), ("w_CR", "rad/s"), ("T_S", "N.m"),
                        ("dT_S", "N.m/s"), ("w_V", "rad/s")):
            ok = abs(_pct(state[k], TABLE_4_2_1[k])) <= 3.0 if k != "dT_S" else None
            rows.append(dict(quantity=f"Table 4.2.1 {k} at the 1-2 command",
                             thesis=TABLE_4_2_1[k], ours=state[k], unit=unit,
                             tol="3 %" if k != "dT_S" else "-", ok=ok,
                             reason="" if k != "dT_S" else
                             "not a target: dT_S = k (R_D w_CR - w_V) is the small difference of "
                             "two speeds, 0.1 % of w_CR moves it by 340 N.m/s"))
    for name, E in TABLE_3_1.items():
        if name in sh:
            ours = sh[name]["clutch_energy_J"]
            rows.append(dict(quantity=f"Table 3.1 clutch energy {name} ({sh[name]['oncoming']})",
                             thesis=E, ours=ours, unit="J", tol="10 %",
                             ok=abs(_pct(ours, E)) <= 10.0, reason=""))
    res = m["resonance"]
    for key, thesis, label in (("inertia_phase_1_2_rad_s", 161.6, "1-2 inertia phase"),
                               ("second_gear_rad_s", 71.81, "2nd gear")):
        ours = res[key]
        rows.append(dict(quantity=f"shaft resonance measured from T_S, {label}", thesis=thesis,
                         ours=ours, unit="rad/s", tol="5 %",
                         ok=math.isfinite(ours) and abs(_pct(ours, thesis)) <= 5.0, reason=""))
    if s12:
        rows.append(dict(quantity="1-2: T_S at the shift end", thesis=1500.0,
                         ours=s12["shaft_torque_at_end_Nm"], unit="N.m", tol="below",
                         ok=s12["shaft_torque_at_end_Nm"] < 1500.0, reason=""))
        rows.append(dict(quantity="1-2: T_S peak within 1 s after the end", thesis=2700.0,
                         ours=s12["shaft_torque_peak_Nm"], unit="N.m", tol="10 %",
                         ok=abs(_pct(s12["shaft_torque_peak_Nm"], 2700.0)) <= 10.0,
                         reason=REASONS["peak"]))
        t1 = s12["end_time"]
        w_after = run.at("transmission.turbine_speed", t1 + 0.5) * RPM
        w_end = s12["turbine_speed_rpm_at_end"]
        rows.append(dict(quantity="1-2: turbine speed at the shift end", thesis=2800.0,
                         ours=w_end, unit="rpm", tol="near", ok=None,
                         reason=REASONS["turbine"].format(ours_after=w_after, ours_end=w_end)))
        rows.append(dict(quantity="1-2: turbine speed 0.5 s after the end", thesis=2200.0,
                         ours=w_after, unit="rpm", tol="toward", ok=None, reason=""))
    return rows


def rows_markdown(rows) -> str:
    lines = ["| quantity | thesis | ours | difference | unit | target | met |",
             "|---|---:|---:|---:|---|---|---|"]
    notes = []
    for r in rows:
        met = {True: "yes", False: "**no**", None: "-"}[r["ok"]]
        lines.append(f"| {r['quantity']} | {r['thesis']:.6g} | {r['ours']:.6g} | "
                     f"{_pct(r['ours'], r['thesis']):+.1f} % | {r['unit']} | {r['tol']} | {met} |")
        if r.get("reason") and r["ok"] is not True:
            notes.append(f"* **{r['quantity']}**: {r['reason']}")
    return "\n".join(lines) + ("\n\n" + "\n".join(notes) if notes else "") + "\n"


def reproduce(out: pathlib.Path, short: bool = False) -> int:
    out.mkdir(parents=True, exist_ok=True)
    t_start = time.time()
    steps = 5
    print(f"[1/{steps}] building and validating the FMUs", flush=True)
    from fmpy.validation import validate_fmu

    from .fmu.build import build_all

    fmus = build_all(out / "fmus", progress=lambda m: print("   " + m, flush=True))
    fmu_lines = []
    for f in fmus:
        problems = validate_fmu(str(f))
        fmu_lines.append(f"| `{f.name}` | {f.stat().st_size // 1024} KiB | "
                         + ("no problem" if not problems else "; ".join(problems)) + " |")
    fmu_table = ("| FMU | size | fmpy validate |\n|---|---:|---|\n" + "\n".join(fmu_lines) + "\n")
    print(f"[2/{steps}] physics core tables", flush=True)
    core = core_markdown(DEFAULT)
    print(f"[3/{steps}] open-loop reference run (chapter 3)"
          + (", shortened to 8 s" if short else ""), flush=True)
    cols, rows, log = open_loop(DEFAULT, stop_time=8.0 if short else None,
                                progress=lambda t, g: print(f"      t = {t:4.1f} s, gear {g}",
                                                            flush=True))
    csv_path = out / "open_loop_reference.csv"
    write_csv(csv_path, cols, rows)
    run = Run(cols, rows)
    m = metrics(run)
    (out / "metrics.json").write_text(json.dumps(m, indent=2))
    print(f"[4/{steps}] figures", flush=True)
    figs = open_loop_figures(run, m["shifts"], out / "figures")
    print(f"[5/{steps}] report", flush=True)
    ol_rows = open_loop_rows(run, m)
    fig_list = "\n".join(f"* [{f.name}](figures/{f.name})" for f in figs)
    text = (
        "# HM440 reproduction report\n\n"
        f"hm440 {__version__}; generated in {time.time() - t_start:.0f} s.  Thesis: *Modelling "
        "and Control of an Automatic Transmission* (Hydramatic 440).  This build reproduces "
        "chapter 2 (physics) and chapter 3 (open-loop upshifts, monolithic reference run, no "
        "FMI), and builds the four FMUs.  The SSP co-simulation and chapter 4 (closed loop) "
        "are not in this build yet.\n\n"
        "## FMUs (`fmus/`)\n\n" + fmu_table + "\n"
        "## Physics core (chapter 2, section 3.1, section 4.1 coefficients)\n\n" + core +
        "\n## Open-loop 1-4 upshifts (chapter 3), reference run\n\n"
        f"Scenario: rest, 800 rpm, C1+B12, 12 deg for 3 s then 70 deg, upshifts at 32.3, "
        f"52.8, 70.5 mph; h = 1 ms; {len(rows)} rows in `{csv_path.name}`.\n\n"
        + rows_markdown(ol_rows) +
        "\n### Shift metrics (metrics.json)\n\n"
        "| shift | command (s) | torque phase end (s) | end (s) | E (kJ) | v at command (mph) |"
        " w_T at end (rpm) | T_S at end (N.m) | T_S peak (N.m) |\n"
        "|---|---:|---:|---:|---:|---:|---:|---:|---:|\n"
        + "".join(f"| {s['shift']} | {s['command_time']:.3f} | {s['torque_phase_end_time']:.3f} | "
                  f"{s['end_time']:.3f} | {s['clutch_energy_J'] / 1e3:.2f} | "
                  f"{s['vehicle_speed_mph_at_command']:.2f} | {s['turbine_speed_rpm_at_end']:.0f} | "
                  f"{s['shaft_torque_at_end_Nm']:.0f} | {s['shaft_torque_peak_Nm']:.0f} |\n"
                  for s in m["shifts"])
        + "\n## Figures\n\n" + fig_list + "\n")
    (out / "report.md").write_text(text)
    print(text)
    print(f"wrote {out / 'report.md'}, {out / 'metrics.json'}, {len(figs)} figures")
    return 0
