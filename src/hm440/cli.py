"""HM440 shift-control model and FMUs: build, run, report, reproduce the thesis.

``hm440 --help`` and ``hm440 <command> --help`` list the commands and their
options; the README's "Command line" table says what each does.
"""
from __future__ import annotations

import argparse
import json
import math
import pathlib
import sys
import time
from contextlib import nullcontext

from . import __version__, cli_cycle
from .interrupt import stop_on_signals
from .params import DEFAULT
from .profiles import PROFILES, profile
from .cli_build import _build, _ssp_sources
from .progress import Progress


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


#: exit codes (README, "Command line"): a usage or input error, a run
#: that stopped (a failed step, a result the disk refused), an internal
#: error; a run ended by SIGINT or SIGTERM exits with 128 + the signal
EXIT_FAILED, EXIT_USAGE, EXIT_INTERNAL = 1, 2, 3


class UsageError(Exception):
    """A command-line or input problem found before anything was written."""


def _check_times(stop, h, interval, start=None, stop_name="--stop-time"):
    """The stop time (None: the scenario's own; after ``start`` unless that
    is None), step and output interval checked before a run; the rows per
    recorded row (None without a step); UsageError naming the option."""
    if h is not None and not (0.0 < h < math.inf):
        raise UsageError(f"--step-size must be positive and finite, got {h!r}")
    if stop is not None and not math.isfinite(stop):
        raise UsageError(f"{stop_name} must be finite, got {stop!r}")
    if stop is not None and start is not None and not stop > start:
        raise UsageError(f"{stop_name} must be after the start time {start:g} s, got {stop!r}")
    if interval is not None and not (0.0 < interval < math.inf):
        raise UsageError(f"--output-interval must be positive and finite, got {interval!r}")
    try:
        return _every(interval, h) if h is not None else None
    except ValueError as e:
        raise UsageError(str(e)) from None


def _ended(tool, sink, e) -> int:
    """Close the sink after a run stopped by ``e`` and say so in one line
    per fact; the exit code."""
    from .interrupt import Interrupted
    from .results import ResultWriteError

    if isinstance(e, Interrupted):
        sink.close(error=str(e), state="interrupted")
        rc = e.exit_code
    elif isinstance(e, ResultWriteError):
        sink.close()  # closed already: the sidecar says write-error
        rc = EXIT_FAILED
    else:
        sink.close(error=str(e))
        rc = EXIT_FAILED
    where = f"t = {sink.last_time:.6f} s" if sink.last_time is not None else "the start"
    print(f"{tool}: {e}", file=sys.stderr)
    print(f"{tool}: {sink.rows} rows up to {where} are in {sink.path}; "
          f"{sink.status_file.name} says {sink.state}", file=sys.stderr)
    if sink.status_error:
        print(f"{tool}: {sink.status_error}", file=sys.stderr)
    return rc


def _reference(args) -> int:
    from .integrate import IntegrationError
    from .interrupt import Interrupted, check
    from .reference import CLOSED_LOOP_COLUMNS, COLUMNS, closed_loop, open_loop
    from .results import ResultWriteError, result_sink
    from .thesis import TABLE_4_2_1

    closed = args.scenario == "closed-loop"
    t0 = TABLE_4_2_1["t0"] if closed else 0.0
    every = _check_times(args.stop_time, args.step_size, args.output_interval, start=t0)
    stop = args.stop_time if args.stop_time is not None else (8.5 if closed else None)
    params = profile(args.profile)
    if closed and params.driveline.c != 0.0:
        raise UsageError("the closed-loop reference is the thesis's continuous controller on "
                         "its undamped shaft: give --profile thesis")
    sink = result_sink(args.output, CLOSED_LOOP_COLUMNS if closed else COLUMNS, every)
    bar = Progress("hm440 reference", None if stop is None else stop - t0, "s simulated",
                   quiet=args.quiet)

    def progress(t, gear):
        bar.to(t - t0)
        check()

    try:
        if closed:
            closed_loop(params, h=args.step_size, stop_time=stop, sink=sink, progress=progress)
        else:
            open_loop(params, h=args.step_size, stop_time=stop, sink=sink, progress=progress)
        sink.close()
    except (IntegrationError, ValueError, ArithmeticError, Interrupted, ResultWriteError) as e:
        bar.close()
        return _ended("hm440 reference", sink, e)
    bar.close()
    print(f"wrote {args.output} ({sink.rows} rows)")
    return 0


def _report(args) -> int:
    from .analysis import Run
    from .results import read_result
    from .run_report import summarize, text

    try:
        run = Run(*read_result(args.result))
        m = summarize(run)
    except (OSError, KeyError, ValueError) as e:
        print(f"hm440 report: {e}", file=sys.stderr)
        return 2
    print(text(m))
    if args.output:
        pathlib.Path(args.output).write_text(json.dumps(m, indent=2))
        print(f"wrote {args.output}")
    return 0


def _reproduce(args) -> int:
    from .report import reproduce

    return reproduce(pathlib.Path(args.out), short=args.short, studies=args.studies,
                     cycles=args.cycles)


def _sweep(args) -> int:
    from .sweep import SpecError, run_sweep

    try:
        r = run_sweep(args.spec, args.out, scheduler=args.scheduler, workers=args.workers,
                      csv=args.csv, retry_failed=args.retry_failed,
                      progress=not args.quiet)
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


def _settings(items, files=()) -> dict:
    """{name: value} of the --parameters files, in order, then the --set
    options (text values), which win."""
    from .calibration import CalibrationError, load

    out = {}
    for f in files:
        try:
            out.update(load(f))
        except CalibrationError as e:
            raise UsageError(f"--parameters {e}") from None
    for item in items:
        name, eq, value = item.partition("=")
        if not eq or not name.strip():
            raise UsageError(f"--set {item!r}: give NAME=VALUE (e.g. driveline.mass=2000)")
        out[name.strip()] = value
    return out


def _simulate(args) -> int:
    import zipfile

    from .cosim.master import Master, MasterError, System
    from .interrupt import Interrupted, check
    from .results import ResultWriteError, result_sink

    tool = getattr(args, "tool", "hm440 simulate")  # (hm440 cycle runs through here)
    # (what can be checked before the SSP is opened; again below with its step)
    _check_times(args.stop_time, args.step_size, args.output_interval)
    made = {}

    def sink(columns):  # made once the FMUs have initialized
        made["sink"] = result_sink(args.output, columns, every)
        return made["sink"]

    try:
        with System(args.ssp, args.ssd) as system, \
                Master(system, step_size=args.step_size, schedule=args.schedule,
                       logging=args.debug_logging,
                       overrides={**{k: repr(v) for k, v in PROFILES[args.profile].items()},
                                  **_settings(args.set, args.parameters)}) as m:
            start = system.start_time or 0.0
            stop = args.stop_time if args.stop_time is not None else system.stop_time
            every = _check_times(stop, m.h, args.output_interval, start=start)
            if m.h > MAX_QUIET_STEP * (1 + 1e-9):
                print(f"{tool}: warning: a {1e3 * m.h:g} ms communication step is "
                      f"coarser than the {1e3 * MAX_QUIET_STEP:g} ms the output shaft mode "
                      "(160 rad/s) tolerates: shift times and T_S peaks lose accuracy "
                      "(docs/cosim.md, \"Step size\", has the measured errors)", file=sys.stderr)
            bar = Progress(tool, stop - start, "s simulated", quiet=args.quiet)

            def progress(t, n, k):
                bar.to(t - start)
                check()

            try:
                m.run(stop_time=stop, sink=sink, progress=progress)
                made["sink"].close()
            except (MasterError, Interrupted, ResultWriteError) as e:
                bar.close()
                if "sink" not in made:  # initialization refused: nothing written
                    raise
                return _ended(tool, made["sink"], e)
            bar.close()
    except (MasterError, ValueError) as e:
        raise UsageError(str(e)) from None
    except zipfile.BadZipFile as e:
        raise UsageError(f"{args.ssp}: an FMU in it is not a readable zip file: {e}") from None
    print(f"wrote {args.output} ({made['sink'].rows} rows)")
    return 0


def _docs(args) -> int:
    from .fmu.docs import render

    for f in args.file or ["docs/fmus.md", "README.md"]:
        p = pathlib.Path(f)
        p.write_text(render(p.read_text()))
        print(f"wrote {p}")
    return 0


def _parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="hm440", description=__doc__.splitlines()[0])
    ap.add_argument("--version", action="version", version=f"hm440 {__version__}")
    sub = ap.add_subparsers(dest="cmd", required=True)
    p = sub.add_parser("reference", help="monolithic reference run (no FMI)")
    p.add_argument("scenario", choices=["open-loop", "closed-loop"])
    p.add_argument("--output", required=True,
                   help="result CSV (Arrow IPC for a name ending .arrow)")
    p.add_argument("--stop-time", type=float, default=None,
                   help="stop time, s (default: 3 s after the 3-4 shift)")
    p.add_argument("--step-size", type=float, default=1e-3, help="step, s (default 0.001)")
    _quiet(p)
    p.add_argument("--output-interval", type=float, default=None,
                   help="record every this many seconds (a multiple of the step; default: "
                        "every step)")
    _profile_arg(p)
    p.set_defaults(func=_reference)
    p = sub.add_parser("report", help="the shifts of a result (CSV or .arrow), as a table (and "
                       "metrics.json)")
    p.add_argument("result")
    p.add_argument("--output", default=None, help="also write the metrics as JSON here")
    p.set_defaults(func=_report)
    p = sub.add_parser("reproduce", help="reproduce the thesis into a folder")
    p.add_argument("--out", required=True, help="output folder")
    p.add_argument("--short", action="store_true",
                   help="shortened scenario (up to 1 s after the 1-2 shift), for tests")
    p.add_argument("--studies", action="store_true",
                   help="also run small versions of studies/*.toml (hm440 sweep, dask)")
    p.add_argument("--cycles", action="store_true",
                   help="also drive FTP-75, HWFET, US06 and WLTC3 co-simulated (hm440 cycle)")
    p.set_defaults(func=_reproduce)
    p = sub.add_parser("tables", help="print the physics-core comparison with the thesis")
    p.set_defaults(func=_tables)
    p = sub.add_parser("build", help="build the four FMUs into OUT/fmus (default build/) and "
                                      "the SSP packages into OUT: the plant native C, the "
                                      "Controller Python")
    p.add_argument("--out", default="build", help="output folder (default build)")
    p.add_argument("--calibration", default=None, metavar="FILE",
                   help="write this calibration (.toml or .ssv) into the SSP packages' "
                        "parameter sets (default: the thesis's, calibrations/thesis.toml)")
    p.add_argument("--python", action="store_true",
                   help="build the plant FMUs with pythonfmu too (they then need a libpython "
                        "in the host)")
    p.set_defaults(func=_build)
    p = sub.add_parser("docs", help="regenerate the FMU interface tables in docs/fmus.md and "
                                     "README.md")
    p.add_argument("--file", action="append", help="file to update (default both)")
    p.set_defaults(func=_docs)
    p = sub.add_parser("ssp-sources", help="regenerate the ssp/ sources (.ssd, .ssv) and "
                       "calibrations/thesis.toml")
    p.set_defaults(func=_ssp_sources)
    _run_parsers(sub)
    return ap


def _profile_arg(p):
    p.add_argument("--profile", choices=sorted(PROFILES), default="thesis",
                   help="parameter profile: thesis (the printed model, default) or damped "
                        "(the shaft damper and the flat stall curve, for runs beyond the "
                        "thesis); docs/modelling.md")


def _quiet(p):
    p.add_argument("--quiet", action="store_true",
                   help="no progress (otherwise a bar on a terminal, else a line on stderr at "
                        "every 10 %% and at least every 30 s)")


def _run_parsers(sub):
    """The parsers of the co-simulation commands: simulate and sweep."""
    p = sub.add_parser("simulate", help="co-simulate an SSP with the fmpy master")
    p.add_argument("ssp", help=".ssp file or unpacked folder")
    p.add_argument("--ssd", default=None, help="SSD in the package (default SystemStructure)")
    p.add_argument("--stop-time", type=float, default=None)
    p.add_argument("--step-size", type=float, default=None, help="default: the SSD's (1 ms)")
    p.add_argument("--schedule", choices=["gauss-seidel", "jacobi"], default="gauss-seidel")
    _quiet(p)
    p.add_argument("--debug-logging", action="store_true", help="FMU logging on")
    p.add_argument("--output", required=True, help="result CSV, written as the run goes (Arrow "
                   "IPC for a name ending .arrow)")
    p.add_argument("--output-interval", type=float, default=None,
                   help="record every this many seconds (a multiple of the step; default: "
                        "every step)")
    p.add_argument("--parameters", action="append", default=[], metavar="FILE",
                   help="parameter values from a .toml or .ssv file (repeatable; over the "
                        "SSP's, under --set); see calibrations/thesis.toml")
    p.add_argument("--set", action="append", default=[], metavar="NAME=VALUE",
                   help="set a parameter or input before initialization, over the SSP's "
                        "(repeatable): component.variable, or a variable name for every FMU "
                        "that has it (driveline.mass=2000 sets the vehicle mass of the plant "
                        "and of the controller's model)")
    _profile_arg(p)
    p.set_defaults(func=_simulate)
    p = sub.add_parser("sweep", help="a parametric study of an SSP on dask (see studies/)")
    p.add_argument("spec", help="the study, a TOML file (hm440.sweep documents it)")
    p.add_argument("--out", required=True, help="study folder (re-run: finished cases skipped)")
    p.add_argument("--scheduler", default=None,
                   help="address of a running dask scheduler (default: a LocalCluster)")
    p.add_argument("--workers", type=int, default=None,
                   help="LocalCluster worker processes (default: the CPU count)")
    p.add_argument("--csv", action="store_true", help="also write results.csv")
    _quiet(p)
    p.add_argument("--retry-failed", action="store_true",
                   help="also run again the cases the model failed (cases lost with a "
                        "worker are always run again)")
    p.set_defaults(func=_sweep)
    cli_cycle.add_parser(sub, _quiet)


def main(argv=None) -> int:
    args = _parser().parse_args(argv)
    t0 = time.time()
    tool = f"hm440 {args.cmd}"
    try:
        # a run stops cleanly between two steps; other commands as usual
        with stop_on_signals() if args.cmd in ("reference", "simulate", "cycle") else nullcontext():
            rc = args.func(args)
    except UsageError as e:
        print(f"{tool}: {e}", file=sys.stderr)
        return EXIT_USAGE
    except KeyboardInterrupt:
        print(f"{tool}: stopped at once by a second signal", file=sys.stderr)
        return 130
    except Exception as e:  # noqa: BLE001 -- one line, never a traceback
        import os
        import traceback

        if os.environ.get("HM440_TRACEBACK"):
            traceback.print_exc()
        print(f"{tool}: internal error: {type(e).__name__}: {e} (HM440_TRACEBACK=1 shows "
              "where)", file=sys.stderr)
        return EXIT_INTERNAL
    if args.cmd == "reproduce":
        print(f"done in {time.time() - t0:.1f} s")
    return rc


if __name__ == "__main__":  # python -m hm440.cli: the one module hm440.cli, as `hm440` runs it
    from hm440.cli import main as _main

    sys.exit(_main())
