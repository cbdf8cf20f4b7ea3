"""Wall time and real-time factor of the open-loop run, measured in one run:
the monolithic reference, our fmpy master on build/HM440.ssp (both schedules),
libcosim and Ecos on the same SSP.

Run: hm440 build && python benchmarks/cosim_speed.py [stop_time]
"""
import pathlib
import sys
import time

from hm440.cosim.ecos import simulate as ecos_simulate
from hm440.cosim.libcosim import simulate as lc_simulate
from hm440.cosim.master import simulate
from hm440.reference import open_loop


def timed(label, fn, stop):
    t0 = time.perf_counter()
    fn()
    wall = time.perf_counter() - t0
    print(f"{label:28s} {stop:6.1f} s simulated in {wall:6.2f} s: real-time factor "
          f"{stop / wall:5.2f}, {1e6 * wall / (stop / 1e-3):5.0f} us per 1 ms step")
    return wall


def main():
    stop = float(sys.argv[1]) if len(sys.argv) > 1 else 22.0
    ssp = pathlib.Path("build/HM440.ssp")
    if not ssp.exists():
        raise SystemExit("build/HM440.ssp missing: run `hm440 build` first")
    w_ref = timed("reference (monolithic)", lambda: open_loop(stop_time=stop), stop)
    w_gs = timed("fmpy master, propagated", lambda: simulate(ssp, stop_time=stop), stop)
    w_j = timed("fmpy master, Jacobi", lambda: simulate(ssp, stop_time=stop, schedule="jacobi"),
                stop)
    w_lc = timed("libcosim (libcosimpy)", lambda: lc_simulate(ssp, stop_time=stop), stop)
    w_ec = timed("Ecos (ecospy)", lambda: ecos_simulate(ssp, stop_time=stop), stop)
    print(f"ratios to the reference: master {w_gs / w_ref:.2f}, Jacobi {w_j / w_ref:.2f}, "
          f"libcosim {w_lc / w_ref:.2f}, Ecos {w_ec / w_ref:.2f}")


if __name__ == "__main__":
    main()
