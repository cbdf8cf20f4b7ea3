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
from .params import DEFAULT
from .plots import open_loop_figures
from .plots_shift import shift_panels
from .reference import open_loop
from .results import write_csv
from .report_beyond import realizable_section, upshifts_section
from .report_vehicle import vehicle_section
from .report_html import write_html
from .report_rows import _pct, closed_loop_rows, open_loop_rows, rows_markdown, verdict
from .report_text import TEMPLATES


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


def reproduce(out: pathlib.Path, short: bool = False, studies: bool = False,
              cycles: bool = False) -> int:
    """The whole reproduction into ``out``: FMUs and SSPs, the reference and
    co-simulated runs of chapters 3 and 4 (and the other masters), the CSVs,
    metrics.json, the figures and report.md; with ``studies`` the shipped
    studies' small versions too (a dask LocalCluster); with ``cycles`` the
    four standard drive cycles co-simulated."""
    out.mkdir(parents=True, exist_ok=True)
    t_start = time.time()
    steps = 7 + studies + cycles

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
    m["vehicle"] = r["veh_m"]
    study_text = ""
    if studies:
        step(8, "studies (small versions of studies/*.toml on a dask LocalCluster)")
        study_text = studies_section(out)
    run, figs = r["run"], r["figs"]
    cycle_text = ""
    if cycles:
        from .report_cycles import cycles_section

        step(steps, "the standard drive cycles co-simulated (hm440 cycle)")
        cycle_text, m["cycles"], cycle_figs = cycles_section(out, out / "DriveCycle.ssp",
                                                             out / "figures")
        figs = figs + cycle_figs
    (out / "metrics.json").write_text(json.dumps(m, indent=2))
    line = verdict(open_loop_rows(run, m) + closed_loop_rows(r["mcl"], "reference")
                   + closed_loop_rows(r["mkc"], "co-simulation"))
    text = (TEMPLATES["header"].format(version=__version__, seconds=time.time() - t_start,
                                       shortened=" (shortened scenario)" if short else "",
                                       verdict=line, glance=_glance(figs))
            + r["fmu_text"] + TEMPLATES["core"].format(table=r["core"])
            + open_loop_section(run, r["n_rows"], m, r["cosim_text"])
            + closed_loop_section(r["mcl"], r["mkc"], comparison_table(
                run, m["shifts"][0], r["cl"], r["mcl"], r["kcs"], r["mkc"]))
            + r["real_text"] + r["up_text"] + r["veh_text"]
            + study_text + cycle_text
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
                                        else upshifts_section(out / "figures"))
    r["veh_text"], r["veh_m"] = ("", {}) if short else vehicle_section()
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
