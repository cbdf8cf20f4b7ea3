"""Command line: ``hm440 <command>`` (DESIGN.md 4).

* ``hm440 reference open-loop --output F.csv``: the chapter-3 run without FMI;
* ``hm440 report F.csv --output metrics.json``: shift metrics of a result;
* ``hm440 reproduce --out DIR``: everything reproduced so far, with
  DIR/report.md, DIR/figures/, DIR/metrics.json and the result CSVs;
* ``hm440 tables``: the physics-core comparison with the thesis.

* ``hm440 build``: the four FMUs into build/fmus/ and build/HM440.ssp;
* ``hm440 simulate SSP [--ssd NAME] [--stop-time T] [--step-size H] --output F.csv``.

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


def _progress(t, gear):
    print(f"  t = {t:5.1f} s, gear {gear}", file=sys.stderr, flush=True)


def _reference(args) -> int:
    from .reference import closed_loop, open_loop, write_csv

    if args.step_size <= 0:
        print("hm440: --step-size must be positive", file=sys.stderr)
        return 2
    import hm440.models as models

    models.PowertrainModel.h_max = min(models.H_MAX, args.step_size)
    if args.scenario == "closed-loop":
        cols, rows, _ = closed_loop(DEFAULT, h=args.step_size,
                                    stop_time=args.stop_time or 8.5)
    else:
        cols, rows, _ = open_loop(DEFAULT, h=args.step_size, stop_time=args.stop_time,
                                  progress=_progress)
    write_csv(args.output, cols, rows)
    print(f"wrote {args.output} ({len(rows)} rows)")
    return 0


def _report(args) -> int:
    from .analysis import Run, closed_loop_metrics, metrics
    from .reference import read_csv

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

    return reproduce(pathlib.Path(args.out), short=args.short)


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
    from .cosim.master import MasterError, simulate
    from .reference import write_csv

    def progress(t, n, k):
        print(f"  t = {t:6.2f} s ({100.0 * k / n:3.0f} %)", file=sys.stderr, flush=True)

    try:
        cols, rows = simulate(args.ssp, ssd=args.ssd, stop_time=args.stop_time,
                              step_size=args.step_size, schedule=args.schedule,
                              progress=progress, logging=args.debug_logging)
    except MasterError as e:
        print(f"hm440 simulate: {e}", file=sys.stderr)
        return 2
    write_csv(args.output, cols, rows)
    print(f"wrote {args.output} ({len(rows)} rows)")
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
    p.set_defaults(func=_reference)
    p = sub.add_parser("report", help="metrics.json from a result CSV")
    p.add_argument("result")
    p.add_argument("--output", required=True)
    p.set_defaults(func=_report)
    p = sub.add_parser("reproduce", help="reproduce the thesis into a folder")
    p.add_argument("--out", required=True, help="output folder")
    p.add_argument("--short", action="store_true",
                   help="shortened scenario (up to 1 s after the 1-2 shift), for tests")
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
    p.add_argument("--output", required=True, help="result CSV")
    p.set_defaults(func=_simulate)
    args = ap.parse_args(argv)
    t0 = time.time()
    rc = args.func(args)
    if args.cmd == "reproduce":
        print(f"done in {time.time() - t0:.1f} s")
    return rc


if __name__ == "__main__":
    sys.exit(main())
