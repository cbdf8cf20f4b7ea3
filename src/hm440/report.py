"""``hm440 reproduce``: run what is reproduced so far and write the report.

DIR/report.md (thesis numbers beside ours), DIR/metrics.json, DIR/figures/
and the result CSVs.
"""
from __future__ import annotations

import json
import pathlib
import time

import numpy as np
from fmpy.validation import validate_fmu

from . import __version__
from .analysis import Run, closed_loop_metrics, jerk, metrics
from .core_tables import markdown as core_markdown
from .params import DEFAULT, RPM
from .plots import open_loop_figures
from .plots_shift import shift_panels
from .reference import open_loop
from .results import write_csv
from .thesis import TABLE_3_1_ENERGY as TABLE_3_1
from .report_beyond import realizable_section, upshifts_section
from .report_html import write_html
from .report_text import TEMPLATES
from .thesis import CLAIMS, tolerance_text, within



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


#: the figures shown first: the 1-4 run's shaft torque, the 1-2 shift open
#: versus closed loop
GLANCE = ("fig_3_5_shaft_torque", "fig_compare_shaft_torque")


def _glance(figs) -> str:
    """The first figures, side by side where the viewer allows (raw HTML,
    which markdown viewers and report.html both show)."""
    names = {f.stem: f.name for f in figs}
    imgs = [f'<img alt="{stem}" src="figures/{names[stem]}" width="48%">'
            for stem in GLANCE if stem in names]
    return f'<div class="glance">{"".join(imgs)}</div>\n\n' if imgs else ""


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


def _cosim_table(ref_m, cs_m, label) -> str:
    lines = [f"| shift | quantity | reference | {label} | difference |", "|---|---|---:|---:|---:|"]
    for a, b in zip(ref_m["shifts"], cs_m["shifts"]):
        for k, unit in (("command_time", "s"), ("torque_phase_end_time", "s"), ("end_time", "s"),
                        ("clutch_energy_J", "J"), ("shaft_torque_peak_Nm", "N.m")):
            d = b[k] - a[k]
            ds = f"{1e3 * d:+.2f} ms" if unit == "s" else f"{_pct(b[k], a[k]):+.2f} %"
            lines.append(f"| {a['shift']} | {k} | {a[k]:.4f} | {b[k]:.4f} | {ds} |")
    return "\n".join(lines) + "\n"


#: the report's fixed text, by section (str.format templates)
def studies_section(out: pathlib.Path, workers: int | None = None) -> str:
    """Run the shipped studies' small versions into out/studies/ (hm440.sweep)
    and tabulate their envelopes."""
    from .fmu.build import ROOT
    from .sweep import read_results, run_sweep, small_version, summary_markdown, load_spec

    items = []
    for f in sorted((ROOT / "studies").glob("*.toml")):
        small = small_version(f, out / "studies" / f"{f.stem}.toml")
        r = run_sweep(small, out / "studies" / f.stem, workers=workers)
        spec = load_spec(small)
        table = summary_markdown(read_results(out / "studies" / f.stem), list(spec["parameters"]),
                                 spec["metrics"]).split("\n", 2)[2]
        items.append(TEMPLATES["study"].format(name=f.stem, cases=r["cases"], failed=r["failed"],
                                               table=table))
    return TEMPLATES["studies"].format(items="\n".join(items))


def _build_of(fmu) -> str:
    """What an FMU is built as: native C (its platforms, its sources) or
    Python (pythonfmu)."""
    import zipfile

    with zipfile.ZipFile(fmu) as z:
        names = z.namelist()
    platforms = sorted({n.split("/")[1] for n in names if n.startswith("binaries/")
                        and n.count("/") >= 2})
    if any(n.startswith("sources/") for n in names):
        return f"native C ({', '.join(platforms)}, sources)"
    return f"Python, pythonfmu ({', '.join(platforms)})"


def fmu_section(fmus) -> str:
    """The FMUs' sizes and fmpy validation, the SSP files' XSD validity."""
    from .cosim import ssp

    fmu_lines = []
    for f in fmus:
        problems = validate_fmu(str(f))
        fmu_lines.append(f"| `{f.name}` | {_build_of(f)} | {f.stat().st_size // 1024} KiB | "
                         + ("no problem" if not problems else "; ".join(problems)) + " |")
    ssd_lines = [f"| `{rel}` | " + ("valid" if not ssp.validate(data, rel[-3:]) else "INVALID")
                 + " |" for rel, data in ssp.source_files().items()]
    table = ("| FMU | build | size | fmpy validate |\n|---|---|---:|---|\n" + "\n".join(fmu_lines)
             + "\n\n| SSP file | SSP 1.0 XSD |\n|---|---|\n" + "\n".join(ssd_lines) + "\n")
    return TEMPLATES["fmus"].format(table=table)


def open_loop_section(run: Run, n_rows: int, m: dict, cosim_text: str) -> str:
    """Chapter 3: the claims, the shift metrics, the co-simulation."""
    shifts = "".join(TEMPLATES["shift_row"].format(E_kJ=x["clutch_energy_J"] / 1e3, **x)
                     for x in m["shifts"])
    return TEMPLATES["open_loop"].format(n_rows=n_rows, claims=rows_markdown(open_loop_rows(run, m)),
                                         shifts=shifts, cosim=cosim_text)


def cosim_section(run: Run, m: dict, cs: Run, mcs: dict, any_master) -> tuple[str, float]:
    """The co-simulation against the reference, the other masters; and the
    RMS T_S difference."""
    from .cosim import masters

    n = min(len(cs.t), len(run.t))
    d = cs["transmission.shaft_torque"][:n] - run["transmission.shaft_torque"][:n]
    rms = float(np.sqrt(np.mean(d * d)))
    peak = float(np.max(np.abs(run["transmission.shaft_torque"][:n])))
    text = (_cosim_table(m, mcs, "co-simulation")
            + TEMPLATES["rms"].format(rms=rms, pct=100 * rms / peak, peak=peak)
            + TEMPLATES["masters"].format(table=masters.markdown(any_master)))
    return text, rms


def comparison_table(run: Run, s12: dict, cl: Run, mcl: dict, kcs: Run, mkc: dict) -> str:
    """Open versus closed loop: shift time, C2 energy, T_S after the shift, jerk."""
    ot = run.t
    after = (ot >= s12["end_time"]) & (ot <= s12["end_time"] + 0.5)
    win = (ot >= s12["command_time"]) & (ot <= s12["end_time"] + 1.0)

    def energy(r, mm):
        return (r.at("transmission.E_C2", mm["t_lock_C2"]) - r.at("transmission.E_C2", mm["t0"])) / 1e3

    return TEMPLATES["comparison"].format(
        ol_time=s12["end_time"] - s12["command_time"], cl_time=mcl["t_end"] - mcl["t0"],
        cs_time=mkc["t_end"] - mkc["t0"],
        ol_E=s12["clutch_energy_J"] / 1e3, cl_E=energy(cl, mcl), cs_E=energy(kcs, mkc),
        ol_ptp=np.ptp(run["transmission.shaft_torque"][after]),
        cl_ptp=mcl["T_S_peak_to_peak_after_Nm"], cs_ptp=mkc["T_S_peak_to_peak_after_Nm"],
        ol_peak=run["transmission.shaft_torque"][win].max(),
        cl_peak=cl["transmission.shaft_torque"].max(), cs_peak=kcs["transmission.shaft_torque"].max(),
        ol_jerk=np.abs(jerk(run)[win]).max(), cl_jerk=np.abs(jerk(cl)).max(),
        cs_jerk=np.abs(jerk(kcs)).max())


def closed_loop_section(mcl: dict, mkc: dict, comparison: str) -> str:
    """Chapter 4: the claims for the reference and the co-simulation, the
    tracking errors, open versus closed loop."""
    return TEMPLATES["closed_loop"].format(
        claims=rows_markdown(closed_loop_rows(mcl, "reference")
                             + closed_loop_rows(mkc, "co-simulation")),
        r_eps1=mcl["max_abs_eps1_Nm"], r_eps1_pct=100 * mcl["max_abs_eps1_rel"],
        r_eps2=mcl["max_abs_eps2_rad_s"], c_eps1=mkc["max_abs_eps1_Nm"],
        c_eps1_pct=100 * mkc["max_abs_eps1_rel"], c_eps2=mkc["max_abs_eps2_rad_s"],
        comparison=comparison)


def reproduce(out: pathlib.Path, short: bool = False, studies: bool = False) -> int:
    """The whole reproduction into ``out``: FMUs and SSPs, the reference and
    co-simulated runs of chapters 3 and 4 (and the other masters), the CSVs,
    metrics.json, the figures and report.md; with ``studies`` the shipped
    studies' small versions too (a dask LocalCluster)."""
    out.mkdir(parents=True, exist_ok=True)
    t_start = time.time()
    steps = 8 if studies else 7

    def step(i, msg):
        print(f"[{i}/{steps}] {msg} ({time.time() - t_start:.0f} s)", flush=True)

    r = _runs(out, short, step)
    step(7, "report")
    m = r["m"]
    m["closed_loop"] = r["mcl"]
    m["closed_loop_cosim"] = r["mkc"]
    m["open_loop_cosim"] = {"shifts": r["mcs"]["shifts"], "resonance": r["mcs"]["resonance"],
                            "rms_shaft_torque_difference_Nm": r["rms"]}
    m["masters"] = r["any_master"]
    m["realizable_12"] = r["real_m"]
    m["upshifts"] = r["up_m"]
    (out / "metrics.json").write_text(json.dumps(m, indent=2))
    study_text = ""
    if studies:
        step(8, "studies (small versions of studies/*.toml on a dask LocalCluster)")
        study_text = studies_section(out)
    run, figs = r["run"], r["figs"]
    line = verdict(open_loop_rows(run, m) + closed_loop_rows(r["mcl"], "reference")
                   + closed_loop_rows(r["mkc"], "co-simulation"))
    text = (TEMPLATES["header"].format(version=__version__, seconds=time.time() - t_start,
                                       shortened=" (shortened scenario)" if short else "",
                                       verdict=line, glance=_glance(figs))
            + r["fmu_text"] + TEMPLATES["core"].format(table=r["core"])
            + open_loop_section(run, r["n_rows"], m, r["cosim_text"])
            + closed_loop_section(r["mcl"], r["mkc"], comparison_table(
                run, m["shifts"][0], r["cl"], r["mcl"], r["kcs"], r["mkc"]))
            + r["real_text"] + r["up_text"]
            + study_text
            + TEMPLATES["figures"].format(items="\n\n".join(
                f'<a id="{f.stem}"></a>\n![{f.stem}](figures/{f.name})\n*{f.name}*'
                for f in figs)))
    (out / "report.md").write_text(text)
    write_html(out / "report.html", text, out)
    print(line)
    print(f"report: {out / 'report.html'} and {out / 'report.md'} ({len(figs)} figures); "
          f"metrics: {out / 'metrics.json'}; {time.time() - t_start:.0f} s")
    return 0


def _runs(out: pathlib.Path, short: bool, step) -> dict:
    """Steps 1-6 of :func:`reproduce`: the FMUs and SSPs built, every run
    made (CSVs written), the metrics and the figures."""
    from .cosim import masters, ssp
    from .cosim.master import simulate
    from .fmu.build import ROOT, build_all
    from .plots import closed_loop_figures
    from .reference import closed_loop

    r = {}
    stop = 8.0 if short else None
    step(1, "building and validating the FMUs and the SSP")
    fmus = build_all(out / "fmus", progress=lambda m: print("   " + m, flush=True))
    r["fmu_text"] = fmu_section(fmus)
    pkg, pkg_closed = ssp.package_all(out, ROOT / "ssp", out / "fmus")[:2]
    step(2, "physics core tables")
    r["core"] = core_markdown(DEFAULT)
    step(3, "open-loop reference run (chapter 3)" + (", to 8 s" if short else ""))
    cols, rows, log = open_loop(DEFAULT, stop_time=stop)
    write_csv(out / "open_loop_reference.csv", cols, rows)
    r["run"] = run = Run(cols, rows)
    r["n_rows"] = len(rows)
    r["m"] = m = metrics(run)
    step(4, "open-loop co-simulation (our master; then libcosim, Ecos and 2 ms on both SSPs)")
    cc, cr = simulate(pkg, stop_time=run.t[-1],
                      progress=lambda t, n, k: print(f"      t = {t:5.1f} s", flush=True)
                      if k % 5000 == 0 else None)
    write_csv(out / "open_loop_cosim.csv", cc, cr)
    cs = Run(cc, cr)
    r["mcs"] = mcs = metrics(cs)
    chosen = masters.MASTERS if not short else [x for x in masters.MASTERS
                                                if x[0] == "ours, Jacobi"]
    r["any_master"] = masters.compare(pkg, pkg_closed, run, m, chosen,
                                      progress=lambda name: print(f"      {name}", flush=True))
    r["cosim_text"], r["rms"] = cosim_section(run, m, cs, mcs, r["any_master"])
    step(5, "closed-loop 1-2 shift (chapter 4): reference and co-simulation")
    clc, clr, clst = closed_loop(DEFAULT)
    write_csv(out / "closed_loop_reference.csv", clc, clr)
    r["cl"] = cl = Run(clc, clr)
    r["mcl"] = closed_loop_metrics(cl, clst)
    kc, kr = simulate(pkg_closed)
    write_csv(out / "closed_loop_cosim.csv", kc, kr)
    r["kcs"] = kcs = Run(kc, kr)
    r["mkc"] = closed_loop_metrics(kcs)
    step(6, "the 1-2 shift this engine can make, from the open loop's own state; figures")
    r["real_text"], r["real_m"], real_figs = realizable_section(out / "figures")
    r["up_text"], r["up_m"], up_figs = (("", {}, []) if short
                                        else upshifts_section(out / "figures", run))
    figs = open_loop_figures(run, m["shifts"], out / "figures")
    figs += (closed_loop_figures(cl, run, m["shifts"][0], out / "figures", kcs) + real_figs
             + up_figs)
    # a panel per shift: the open loop's, its 1-2 with the closed loop's over it
    cl_shift = {"shift": "1-2", "command_time": r["mcl"]["t0"], "end_time": r["mcl"]["t_end"]}
    figs += shift_panels(run, m["shifts"], out / "figures", "open_loop",
                         "open loop (reference); closed loop dashed",
                         {"1-2": ("closed loop", cl, cl_shift)})
    r["figs"] = figs
    return r
