"""Work per step of the co-simulation against the reference, counted, not
timed (issue 13): on a shared, noisy machine a count is repeatable where a
time is not.

* Python opcodes per 1 ms step (``sys.settrace`` with opcode events), the
  difference of runs to two stop times (loading and initialization drop
  out), for the monolithic reference and our master (Gauss-Seidel,
  recording every output) on HM440.ssp, split into the FMI layers (bridge,
  slave, FMU scripts), the master, and the rest (models and physics);
* with ``--valgrind`` (valgrind installed): machine instructions and L1
  instruction-cache misses per step (cachegrind), the same difference.

Run: hm440 build && python benchmarks/cosim_work.py [--valgrind]
Slow under tracing (about a minute); prints numbers, asserts nothing.
"""
from __future__ import annotations

import collections
import os
import pathlib
import re
import shutil
import subprocess
import sys

SSP = pathlib.Path("build/HM440.ssp")
T1, T2 = 0.3, 0.5  # s: the steps between are counted


def _runner(what: str):
    """A function of the stop time that runs the reference, or our master on
    the SSP ``what`` (one instance set for every run: loading drops out)."""
    if what == "reference":
        from hm440.reference import open_loop
        return lambda stop: open_loop(stop_time=stop)
    from hm440.cosim.master import Master, System
    m = Master(System(what))
    return lambda stop: m.run(stop_time=stop)


def _run(what: str, stop: float):
    """Both stop times' runs in one process (the second counted by the
    difference): warm-up, then ``stop``."""
    run = _runner(what)
    run(T1)
    run(stop)


def opcodes(what: str) -> collections.Counter:
    """{category: opcodes per step} between the stop times T1 and T2."""
    counts = {}
    run = _runner(what)
    run(T1)  # warm-up: imports, generated kernels, first calls
    for stop in (T1, T2):
        cnt = collections.Counter()

        def tracer(frame, event, arg):
            frame.f_trace_opcodes = True
            fn = frame.f_code.co_filename
            cat = ("FMI layers" if re.search(r"fmu/(bridge|slave)\.py$|resources/\w+\.py$", fn)
                   else "master" if "cosim" in fn or fn.startswith("<hm440 master")
                   else "models and physics")

            def local(frame, event, arg):
                if event == "opcode":
                    cnt[cat] += 1
                return local
            return local
        sys.settrace(tracer)
        try:
            run(stop)
        finally:
            sys.settrace(None)
        counts[stop] = cnt
    steps = (T2 - T1) / 1e-3
    return collections.Counter({k: (counts[T2][k] - counts[T1][k]) / steps
                                for k in counts[T2]})


def instructions(what: str) -> dict:
    """{"instructions", "I1 misses"} per step under cachegrind."""
    out = {}
    for stop in (T1, T2):
        arg = "reference" if what == "reference" else str(what)
        code = (f"import sys; sys.path.insert(0, {str(pathlib.Path(__file__).parent)!r}); "
                f"import cosim_work; cosim_work._run({arg!r}, {stop})")
        r = subprocess.run(["valgrind", "--tool=cachegrind", "--cache-sim=yes",
                            "--cachegrind-out-file=/dev/null", sys.executable, "-c", code],
                           capture_output=True, text=True, env={**os.environ,
                                                                "PYTHONHASHSEED": "0"})
        ir = re.search(r"I\s+refs:\s+([\d,]+)", r.stderr)
        i1 = re.search(r"I1\s+misses:\s+([\d,]+)", r.stderr)
        if not (ir and i1):
            raise SystemExit(f"cachegrind gave no counts:\n{r.stderr[-2000:]}")
        out[stop] = (int(ir.group(1).replace(",", "")), int(i1.group(1).replace(",", "")))
    steps = (T2 - T1) / 1e-3
    return {"instructions": (out[T2][0] - out[T1][0]) / steps,
            "I1 misses": (out[T2][1] - out[T1][1]) / steps}


def main():
    if not SSP.exists():
        raise SystemExit("build/HM440.ssp missing: run `hm440 build` first")
    ref, co = opcodes("reference"), opcodes(str(SSP))
    print(f"Python opcodes per 1 ms step (runs to {T1:g} s and {T2:g} s):")
    print(f"  reference (monolithic)  {sum(ref.values()):8.0f}")
    print(f"  co-simulation (GS)      {sum(co.values()):8.0f}   ratio "
          f"{sum(co.values()) / sum(ref.values()):.2f}")
    for cat in ("models and physics", "FMI layers", "master"):
        print(f"    {cat:22s}{co.get(cat, 0):8.0f}   (reference {ref.get(cat, 0):.0f})")
    if "--valgrind" in sys.argv:
        if shutil.which("valgrind") is None:
            raise SystemExit("--valgrind: valgrind is not installed")
        a, b = instructions("reference"), instructions(str(SSP))
        print("machine instructions per step (cachegrind):")
        for k in ("instructions", "I1 misses"):
            print(f"  {k:14s} reference {a[k]:10.0f}   co-simulation {b[k]:10.0f}   "
                  f"ratio {b[k] / a[k]:.2f}")


if __name__ == "__main__":
    main()
