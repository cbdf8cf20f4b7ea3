"""Peak memory of `hm440 reference open-loop` and `hm440 simulate` against
their stop time: results stream to disk, so the peak should not grow with it.

Run: hm440 build && python benchmarks/memory_streaming.py [T1 T2 ...] [--simulate S1 ...]
(default 20 100 for the reference, 20 60 for the co-simulation; the
yardstick is a 1000 s reference run under 150 MB: give 1000).
Each run is its own child process; its peak resident set (ru_maxrss) is
printed with its wall time.
"""
import os
import subprocess
import sys
import tempfile
import time

PROBE = ("import resource, subprocess, sys; subprocess.run(sys.argv[1:], check=True, "
         "stdout=subprocess.DEVNULL); print(resource.getrusage(resource.RUSAGE_CHILDREN)"
         ".ru_maxrss)")


def peak(cmd):
    t0 = time.perf_counter()
    r = subprocess.run([sys.executable, "-c", PROBE] + cmd, capture_output=True, text=True,
                       check=True)
    return int(r.stdout.strip().splitlines()[-1]) / 1024.0, time.perf_counter() - t0


def main():
    args = sys.argv[1:]
    cut = args.index("--simulate") if "--simulate" in args else len(args)
    stops = [float(a) for a in args[:cut]] or [20.0, 100.0]
    sim_stops = [float(a) for a in args[cut + 1:]] if cut < len(args) else [20.0, 60.0]
    hm = os.path.join(os.path.dirname(sys.executable), "hm440")
    with tempfile.TemporaryDirectory() as d:
        out = os.path.join(d, "r.csv")
        for T in stops:
            mb, wall = peak([hm, "reference", "open-loop", "--stop-time", str(T), "--output", out])
            print(f"reference open-loop {T:7.0f} s: peak {mb:6.1f} MB, wall {wall:6.1f} s, "
                  f"CSV {os.path.getsize(out) / 1e6:7.1f} MB")
        for T in sim_stops:
            mb, wall = peak([hm, "simulate", "build/HM440.ssp", "--stop-time", str(T),
                             "--output", out])
            print(f"simulate (our master) {T:5.0f} s: peak {mb:6.1f} MB, wall {wall:6.1f} s, "
                  f"CSV {os.path.getsize(out) / 1e6:7.1f} MB")


if __name__ == "__main__":
    main()
