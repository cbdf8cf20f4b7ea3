"""Parametric studies on dask.distributed (chapter 5's robust-gain and
actuator studies): many co-simulations of one SSD with FMU parameters
varied, one case per task, every finished case on disk as it arrives.

A study is a TOML file::

    ssp = "ClosedLoop12.ssp"     # relative to the spec file, absolute, or
                                 # "builtin:ClosedLoop12.ssp" (built into DIR/package)
    ssd = "ClosedLoop12"         # optional: the package's default SSD
    stop_time = 8.5              # optional: the SSD's DefaultExperiment
    timeout = 300                # s of wall time per case (optional)
    kind = "closed_loop"         # metrics family: closed_loop, open_loop, auto (default)
    metrics = ["max_abs_eps1_rel", "t_end"]   # keys of metrics.json (flattened)

    [sampling]
    method = "grid"              # grid | list | lhs | monte_carlo
    n = 16                       # cases, for lhs and monte_carlo
    seed = 1

    [parameters]                 # any FMU parameter, "component.name"
    "transmission.friction.mu_0" = {scale = [0.9, 1.0, 1.1]}     # x nominal
    "controller.closed_loop.eta1" = {values = [3e6, 6e6]}        # absolute
    "transmission.inertias.I_T" = {scale_uniform = [0.95, 1.05]} # lhs / mc
    "controller.closed_loop.phi1" = {uniform = [1e4, 3e4]}       # or normal = [m, sd]
    # one axis for several parameters: each "also" parameter takes the same
    # factor of its own nominal (scale kinds) or the same value
    "transmission.friction.mu_0" = {scale = [0.9, 1.1], also = ["transmission.friction.mu_1"]}

The nominal of a parameter is the SSP's bound value, else the FMU's start
value.  Each case runs our master (:func:`hm440.cosim.master.simulate`) in a
dask worker process; a failing case is recorded with its error and the
study goes on: status ``error`` when the model or its FMUs failed (or the
case timed out), ``lost`` when its worker died or the task was lost.  ``DIR`` receives
``spec.toml`` and ``study.json`` (the spec and the package version),
``cases/<id>.parquet`` (one row per finished case: parameters, metrics,
status, error, wall time; written as it arrives), ``results.parquet`` (and
``results.csv`` on request), ``summary.md``, ``summary.html`` and ``plots/``.  Running the same
spec into the same DIR again skips the finished cases (resume): the ``lost``
ones run again, the ``error`` ones only with ``--retry-failed``.
"""
from __future__ import annotations

import hashlib
import json
import math
import pathlib
import time

# the spec's part of this module's API (hm440 sweep, the report's studies)
from .progress import Progress
from .sweep_report import study_plots, summary_markdown, write_html
from .sweep_spec import BUILTIN, SpecError, case_id, cases, load_spec, small_version  # noqa: F401


# -- one case -----------------------------------------------------------------------
def _flat(d, prefix="") -> dict:
    out = {}
    for k, v in d.items():
        name = f"{prefix}{k}"
        if isinstance(v, dict):
            out.update(_flat(v, name + "."))
        elif isinstance(v, list) and v and isinstance(v[0], dict) and "shift" in v[0]:
            for s in v:  # metrics.json "shifts": by shift name
                out.update(_flat({x: y for x, y in s.items() if x != "shift"},
                                 f"{name}.{s['shift']}."))
        elif isinstance(v, (int, float, bool)) or v is None:
            out[name] = math.nan if v is None else float(v)
    return out


def case_metrics(cols, rows, kind: str = "auto") -> dict:
    """metrics.json's quantities of one run, flattened ("shifts.1-2.end_time",
    "max_abs_eps1_rel"): ``kind`` "closed_loop" (the closed-loop metrics),
    "open_loop" (the shift metrics) or "auto" (closed loop when the
    controller planned a T_SD)."""
    import numpy as np

    from .analysis import Run, closed_loop_metrics, metrics

    run = Run(cols, rows)
    if kind == "auto":
        closed = "controller.T_SD" in cols and bool(np.any(run["controller.T_SD"] != 0.0))
        kind = "closed_loop" if closed else "open_loop"
    if kind == "closed_loop":
        return _flat(closed_loop_metrics(run))
    return _flat(metrics(run))


def run_case(ssp: str, ssd: str | None, stop_time, params: dict, timeout: float,
             metric_names=(), kind: str = "auto") -> dict:
    """One case in this process: {parameters..., metrics..., status, error,
    wall_s}.  Never raises for a failing simulation: the error is recorded."""
    from .cosim.master import simulate

    t0 = time.monotonic()
    row = {"case": case_id(params), **params}
    deadline = t0 + float(timeout)

    def watch(t, n, k):
        if time.monotonic() > deadline:
            raise TimeoutError(f"time-out: {timeout:g} s of wall time at t = {t:.3f} s")

    try:
        cols, rows = simulate(ssp, ssd=ssd, stop_time=stop_time, overrides=params,
                              progress=watch)
        got = case_metrics(cols, rows, kind)
        names = metric_names or sorted(got)
        missing = [m for m in names if m not in got]
        if missing:
            raise KeyError(f"no metric {', '.join(missing)} (have e.g. {', '.join(sorted(got)[:8])})")
        row.update({m: got[m] for m in names})
        row.update(status="ok", error="")
    except Exception as e:  # recorded, the study goes on
        row.update({m: math.nan for m in metric_names})
        row.update(status="error", error=f"{type(e).__name__}: {e}")
    row["wall_s"] = time.monotonic() - t0
    return row


# -- the study ----------------------------------------------------------------------
def _write_row(path: pathlib.Path, row: dict):
    import pyarrow as pa
    import pyarrow.parquet as pq

    tmp = path.with_suffix(".tmp")
    pq.write_table(pa.Table.from_pylist([row]), tmp)
    tmp.replace(path)  # a case file is complete or absent


def read_results(out_dir) -> list[dict]:
    """Every finished case in ``out_dir`` (the case files), in case-id order."""
    import pyarrow.parquet as pq

    files = sorted((pathlib.Path(out_dir) / "cases").glob("*.parquet"))
    return [pq.read_table(f).to_pylist()[0] for f in files]


def _prepare(spec, out: pathlib.Path):
    """The study folder: spec.toml and study.json written, or checked against
    the spec when resuming."""
    from . import __version__

    out.mkdir(parents=True, exist_ok=True)
    (out / "cases").mkdir(exist_ok=True)
    stored = out / "spec.toml"
    if stored.exists() and stored.read_text() != spec["_text"]:
        raise SpecError(f"{out} holds another study's results (its spec.toml differs): "
                        "use a new folder")
    stored.write_text(spec["_text"])
    if spec["ssp"].startswith(BUILTIN):
        name = spec["ssp"][len(BUILTIN):]
        pkg = out / "package" / name
        if not pkg.exists():
            from .cosim import ssp
            from .fmu.build import ROOT, build_all

            build_all(out / "package" / "fmus", progress=lambda *a: None)
            ssp.package_all(out / "package", ROOT / "ssp", out / "package" / "fmus")
        spec["ssp"] = str(pkg)
    meta = {"hm440": __version__, "ssp": spec["ssp"], "ssd": spec.get("ssd"),
            "spec_sha1": hashlib.sha1(spec["_text"].encode()).hexdigest()}
    (out / "study.json").write_text(json.dumps(meta, indent=2))


def run_sweep(spec_path, out_dir, scheduler: str | None = None, workers: int | None = None,
              csv: bool = False, progress: bool = True, plots: bool = True,
              retry_failed: bool = False) -> dict:
    """Run (or resume) the study of ``spec_path`` into ``out_dir``: on the
    dask scheduler at ``scheduler``, else on a LocalCluster of ``workers``
    processes (default: the CPU count), one thread each.  A resume runs the
    cases not yet run and those lost with a worker (status ``lost``); those
    the model failed (status ``error``) only with ``retry_failed``.  Returns
    a summary {cases, ran, skipped, failed, wall_s}."""
    from dask.distributed import Client, LocalCluster, as_completed

    t_start = time.monotonic()
    if workers is not None and workers < 1:
        raise SpecError(f"workers must be at least 1, got {workers}")
    spec = load_spec(spec_path)
    out = pathlib.Path(out_dir)
    _prepare(spec, out)
    all_cases = cases(spec)
    # a case lost with its worker is run again; one the model failed only
    # when asked (its error is the study's finding until then)
    rerun = {"lost", "error"} if retry_failed else {"lost"}
    done = {r["case"] for r in read_results(out) if r["status"] not in rerun}
    todo = [c for c in all_cases if case_id(c) not in done]
    args = (spec["ssp"], spec.get("ssd"), spec.get("stop_time"))
    failed = 0
    if todo:
        cluster = None
        if scheduler:
            client = Client(scheduler)
        else:
            import os

            n = workers or os.cpu_count() or 1
            cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True,
                                   dashboard_address=None, silence_logs=40)
            client = Client(cluster)
        try:
            futures = {client.submit(run_case, *args, c, spec["timeout"],
                                     tuple(spec["metrics"]), spec["kind"], pure=False): c
                       for c in todo}
            finished = 0
            bar = Progress("hm440 sweep", len(todo), "cases", quiet=not progress)
            for fut in as_completed(futures):
                params = futures[fut]
                try:
                    row = fut.result()
                except Exception as e:  # the worker died or the task was lost
                    row = {"case": case_id(params), **params,
                           **{m: math.nan for m in spec["metrics"]},
                           "status": "lost", "error": f"{type(e).__name__}: {e}",
                           "wall_s": math.nan}
                failed += row["status"] != "ok"
                _write_row(out / "cases" / f"{row['case']}.parquet", row)
                finished += 1
                bar.to(finished)
            bar.close()
        finally:
            client.close()
            if cluster is not None:
                cluster.close()
    rows = read_results(out)
    _combine(rows, out, csv)
    figs = study_plots(rows, list(spec["parameters"]), spec["metrics"], out / "plots") \
        if plots else []
    text = summary_markdown(rows, list(spec["parameters"]), spec["metrics"], figs)
    (out / "summary.md").write_text(text)
    write_html(out, text)
    return {"cases": len(all_cases), "ran": len(todo), "skipped": len(all_cases) - len(todo),
            "failed": sum(r["status"] != "ok" for r in rows), "wall_s": time.monotonic() - t_start}


def _combine(rows, out: pathlib.Path, csv: bool):
    import pyarrow as pa
    import pyarrow.parquet as pq

    if not rows:
        return
    table = pa.Table.from_pylist(rows)
    pq.write_table(table, out / "results.parquet")
    if csv:
        import pyarrow.csv as pcsv

        pcsv.write_csv(table, out / "results.csv")
