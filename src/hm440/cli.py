"""Command line: ``hm440 <command>`` (DESIGN.md 4).

* ``hm440 reference open-loop --output F.csv``: the chapter-3 run without FMI;
* ``hm440 report F.csv --output metrics.json``: shift metrics of a result;
* ``hm440 reproduce --out DIR``: everything reproduced so far, with
  DIR/report.md, DIR/figures/, DIR/metrics.json and the result CSVs;
* ``hm440 tables``: the physics-core comparison with the thesis.

* ``hm440 build``: the four FMUs into build/fmus/ and build/HM440.ssp;
* ``hm440 simulate SSP [--ssd NAME] [--stop-time T] [--step-size H]
  [--output-interval T] --output F.csv``: rows written as the run goes, a
  status sidecar F.csv.status.json, exit 1 with the reason on a failed step.

* ``hm440 reference closed-loop --output F.csv``: section 4.2 without FMI.
"""
from __future__ import annotations

import argparse
import json
import pathlib
import sys
import time

from . import __version__
from .params import DEFAULT


#: coarsest communication step the stiff shaft mode tolerates without a
#: warning (docs/cosim.md, "Step size": the measured errors)
MAX_QUIET_STEP = 2e-3


def _every(interval, h) -> int:
    """Rows to skip between recorded ones for --output-interval (a whole
    multiple of the step)."""
    if interval is None:
        return 1
    n = interval / h
    if not (interval > 0 and abs(n - round(n)) <= 1e-9 * max(1.0, n) and round(n) >= 1):
        raise ValueError(f"--output-interval {interval!r} s must be a positive whole multiple "
                         f"of the step {h!r} s")
    return int(round(n))


class _Bar:
    """A tqdm progress bar on a terminal (stderr), nothing otherwise."""

    def __init__(self, total, unit):
        from tqdm import tqdm

        self.bar = tqdm(total=total, unit=unit, disable=not sys.stderr.isatty(),
                        file=sys.stderr, mininterval=0.5)

    def to(self, k):
        self.bar.update(max(k - self.bar.n, 0))

    def close(self):
        self.bar.close()


def _stopped(tool, sink, e) -> int:
    sink.close(error=str(e))
    where = f"t = {sink.last_time:.6f} s" if sink.last_time is not None else "the start"
    print(f"{tool}: {e}\n{tool}: {sink.rows} rows up to {where} are in {sink.path}; "
          f"{sink.path.name}.status.json says where and why it stopped", file=sys.stderr)
    return 1


def _reference(args) -> int:
    from .integrate import IntegrationError
    from .reference import CLOSED_LOOP_COLUMNS, COLUMNS, closed_loop, open_loop
    from .thesis import TABLE_4_2_1
    from .results import CsvSink

    if not args.step_size > 0:
        print("hm440: --step-size must be positive", file=sys.stderr)
        return 2
    try:
        every = _every(args.output_interval, args.step_size)
    except ValueError as e:
        print(f"hm440 reference: {e}", file=sys.stderr)
        return 2
    closed = args.scenario == "closed-loop"
    sink = CsvSink(args.output, CLOSED_LOOP_COLUMNS if closed else COLUMNS, every)
    stop = args.stop_time or (8.5 if closed else None)
    bar = _Bar(None if stop is None else stop, "s")
    try:
        if closed:
            closed_loop(DEFAULT, h=args.step_size, stop_time=stop, sink=sink,
                        progress=lambda t, g: bar.to(t - TABLE_4_2_1["t0"]))
        else:
            open_loop(DEFAULT, h=args.step_size, stop_time=stop, sink=sink,
                      progress=lambda t, g: bar.to(t))
    except (IntegrationError, ValueError, ArithmeticError) as e:
        bar.close()
        return _stopped("hm440 reference", sink, e)
    bar.close()
    sink.close()
    print(f"wrote {args.output} ({sink.rows} rows)")
    return 0


def _report(args) -> int:
    from .analysis import Run, closed_loop_metrics, metrics
    from .results import read_csv

    try:
        cols, rows = read_csv(args.result)
        run = Run(cols, rows)
        if "controller.torque_request_active" in cols:  # a co-simulation: all outputs
            closed = run["controller.torque_request_active"].max() > 0.5
        else:  # a reference run: the closed loop has the tracking errors
            closed = "controller.eps1" in cols
        m = ({"shifts": [], "resonance": {}, "closed_loop": closed_loop_metrics(run)}
             if closed else metrics(run))
    except (OSError, KeyError, ValueError) as e:
        print(f"hm440 report: {e}", file=sys.stderr)
        return 2
    pathlib.Path(args.output).write_text(json.dumps(m, indent=2))
    print(f"wrote {args.output}")
    return 0


def _reproduce(args) -> int:
    from .report import reproduce

    return reproduce(pathlib.Path(args.out), short=args.short, studies=args.studies)


def _sweep(args) -> int:
    from .sweep import SpecError, run_sweep

    try:
        r = run_sweep(args.spec, args.out, scheduler=args.scheduler, workers=args.workers,
                      csv=args.csv)
    except (SpecError, OSError) as e:
        print(f"hm440 sweep: {e}", file=sys.stderr)
        return 2
    print(f"{r['cases']} cases: {r['ran']} run, {r['skipped']} already done, {r['failed']} "
          f"failed; {args.out}/results.parquet, summary.md, plots/ ({r['wall_s']:.0f} s)")
    return 0


def _tables(args) -> int:
    from .core_tables import markdown

    print(markdown(DEFAULT))
    return 0


def _build(args) -> int:
    from .cosim import ssp
    from .fmu.build import ROOT, BuildError, build_all

    out = pathlib.Path(args.out)
    try:
        built = build_all(out / "fmus")
    except BuildError as e:
        print(f"hm440 build: {e}", file=sys.stderr)
        return 2
    for f in built:
        print(f"wrote {f}")
    src = ROOT / "ssp"
    stale = [rel for rel, data in ssp.source_files().items()
             if not (src / rel).exists() or (src / rel).read_bytes() != data]
    if stale:
        print(f"hm440 build: ssp/ sources are not current ({', '.join(stale)}); "
              "run `hm440 ssp-sources`", file=sys.stderr)
        return 2
    for p in ssp.package_all(out, src, out / "fmus"):
        print(f"wrote {p}")
    return 0


def _ssp_sources(args) -> int:
    from .cosim import ssp
    from .fmu.build import ROOT

    for p in ssp.write_sources(ROOT / "ssp"):
        print(f"wrote {p}")
    return 0


def _simulate(args) -> int:
    from .cosim.master import Master, MasterError, System
    from .results import CsvSink

    try:
        with System(args.ssp, args.ssd) as system, \
                Master(system, step_size=args.step_size, schedule=args.schedule,
                       logging=args.debug_logging) as m:
            every = _every(args.output_interval, m.h)
            if m.h > MAX_QUIET_STEP * (1 + 1e-9):
                print(f"hm440 simulate: warning: a {1e3 * m.h:g} ms communication step is "
                      f"coarser than the {1e3 * MAX_QUIET_STEP:g} ms the output shaft mode "
                      "(160 rad/s) tolerates: shift times and T_S peaks lose accuracy "
                      "(docs/cosim.md, \"Step size\", has the measured errors)", file=sys.stderr)
            sink = CsvSink(args.output, m.columns(), every)
            start = system.start_time or 0.0
            stop = args.stop_time if args.stop_time is not None else system.stop_time
            bar = _Bar(int(round((stop - start) / m.h)) if stop else None, "step")
            try:
                m.run(stop_time=args.stop_time, sink=sink, progress=lambda t, n, k: bar.to(k))
            except MasterError as e:
                bar.close()
                return _stopped("hm440 simulate", sink, e)
            bar.close()
            sink.close()
    except (MasterError, ValueError) as e:
        print(f"hm440 simulate: {e}", file=sys.stderr)
        return 2
    print(f"wrote {args.output} ({sink.rows} rows)")
    return 0


def _docs(args) -> int:
    from .fmu.docs import render

    for f in args.file or ["docs/fmus.md", "README.md"]:
        p = pathlib.Path(f)
        p.write_text(render(p.read_text()))
        print(f"wrote {p}")
    return 0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="hm440", description=__doc__.splitlines()[0])
    ap.add_argument("--version", action="version", version=f"hm440 {__version__}")
    sub = ap.add_subparsers(dest="cmd", required=True)
    p = sub.add_parser("reference", help="monolithic reference run (no FMI)")
    p.add_argument("scenario", choices=["open-loop", "closed-loop"])
    p.add_argument("--output", required=True, help="result CSV")
    p.add_argument("--stop-time", type=float, default=None,
                   help="stop time, s (default: 3 s after the 3-4 shift)")
    p.add_argument("--step-size", type=float, default=1e-3, help="step, s (default 0.001)")
    p.add_argument("--output-interval", type=float, default=None,
                   help="record every this many seconds (a multiple of the step; default: "
                        "every step)")
    p.set_defaults(func=_reference)
    p = sub.add_parser("report", help="metrics.json from a result CSV")
    p.add_argument("result")
    p.add_argument("--output", required=True)
    p.set_defaults(func=_report)
    p = sub.add_parser("reproduce", help="reproduce the thesis into a folder")
    p.add_argument("--out", required=True, help="output folder")
    p.add_argument("--short", action="store_true",
                   help="shortened scenario (up to 1 s after the 1-2 shift), for tests")
    p.add_argument("--studies", action="store_true",
                   help="also run small versions of studies/*.toml (hm440 sweep, dask)")
    p.set_defaults(func=_reproduce)
    p = sub.add_parser("tables", help="print the physics-core comparison with the thesis")
    p.set_defaults(func=_tables)
    p = sub.add_parser("build", help="build the four FMUs into OUT/fmus (default build/)")
    p.add_argument("--out", default="build", help="output folder (default build)")
    p.set_defaults(func=_build)
    p = sub.add_parser("docs", help="regenerate the FMU interface tables in docs/fmus.md and "
                                     "README.md")
    p.add_argument("--file", action="append", help="file to update (default both)")
    p.set_defaults(func=_docs)
    p = sub.add_parser("ssp-sources", help="regenerate the ssp/ sources (.ssd, .ssv)")
    p.set_defaults(func=_ssp_sources)
    p = sub.add_parser("simulate", help="co-simulate an SSP with the fmpy master")
    p.add_argument("ssp", help=".ssp file or unpacked folder")
    p.add_argument("--ssd", default=None, help="SSD in the package (default SystemStructure)")
    p.add_argument("--stop-time", type=float, default=None)
    p.add_argument("--step-size", type=float, default=None, help="default: the SSD's (1 ms)")
    p.add_argument("--schedule", choices=["gauss-seidel", "jacobi"], default="gauss-seidel")
    p.add_argument("--debug-logging", action="store_true", help="FMU logging on")
    p.add_argument("--output", required=True, help="result CSV (written as the run goes)")
    p.add_argument("--output-interval", type=float, default=None,
                   help="record every this many seconds (a multiple of the step; default: "
                        "every step)")
    p.set_defaults(func=_simulate)
    p = sub.add_parser("sweep", help="a parametric study of an SSP on dask (see studies/)")
    p.add_argument("spec", help="the study, a TOML file (hm440.sweep documents it)")
    p.add_argument("--out", required=True, help="study folder (re-run: finished cases skipped)")
    p.add_argument("--scheduler", default=None,
                   help="address of a running dask scheduler (default: a LocalCluster)")
    p.add_argument("--workers", type=int, default=None,
                   help="LocalCluster worker processes (default: the CPU count)")
    p.add_argument("--csv", action="store_true", help="also write results.csv")
    p.set_defaults(func=_sweep)
    args = ap.parse_args(argv)
    t0 = time.time()
    rc = args.func(args)
    if args.cmd == "reproduce":
        print(f"done in {time.time() - t0:.1f} s")
    return rc


if __name__ == "__main__":
    sys.exit(main())
