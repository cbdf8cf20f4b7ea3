"""How a study scales on dask (issue 18, item 6): 16 closed-loop cases
(ClosedLoop12, the gains varied) run (a) in a plain loop in this process,
(b) on a LocalCluster of 1 worker process, (c) on 2 worker processes.
Prints wall times, the parallel efficiency of 2 workers against 1
(t1 / (2 t2)) and the per-case overhead of the dask path against the plain
loop ((t_dask1 - t_loop) / t_loop).  The cluster start-up is measured apart
and left out of both ratios (it is paid once per study, not per case).

Run: python benchmarks/sweep_scale.py [--cases 16] [--repeats 2]
"""
from __future__ import annotations

import argparse
import pathlib
import sys
import tempfile
import time

ROOT = pathlib.Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "src"))


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--cases", type=int, default=16)
    ap.add_argument("--repeats", type=int, default=2)
    a = ap.parse_args()
    from dask.distributed import Client, LocalCluster, wait

    from hm440.cosim import ssp
    from hm440.fmu.build import build_all
    from hm440.sweep import run_case

    tmp = pathlib.Path(tempfile.mkdtemp(prefix="hm440-sweep-scale-"))
    build_all(tmp / "fmus", progress=lambda *x: None)
    pkg = str(ssp.package_all(tmp, ROOT / "ssp", tmp / "fmus")[1])
    cases = [{"controller.closed_loop.eta1": 3e6 + 2e5 * i} for i in range(a.cases)]
    args = (pkg, None, 8.1)
    metrics = ("max_abs_eps1_rel",)

    def loop():
        t = time.perf_counter()
        rows = [run_case(*args, c, 300.0, metrics) for c in cases]
        assert all(r["status"] == "ok" for r in rows), rows
        return time.perf_counter() - t

    def on(client):
        t = time.perf_counter()
        futs = [client.submit(run_case, *args, c, 300.0, metrics, pure=False) for c in cases]
        wait(futs)
        assert all(f.result()["status"] == "ok" for f in futs)
        return time.perf_counter() - t

    clusters = {}
    for n in (1, 2):
        t = time.perf_counter()
        cl = LocalCluster(n_workers=n, threads_per_worker=1, processes=True,
                          dashboard_address=None, silence_logs=40)
        clusters[n] = (cl, Client(cl), time.perf_counter() - t)
        on(clusters[n][1])  # warm-up: the workers import numpy, fmpy and load the FMUs once
    loop()  # warm-up in this process
    res = {"loop": [], 1: [], 2: []}
    for _ in range(a.repeats):  # interleaved repeats
        res["loop"].append(loop())
        for n in (1, 2):
            res[n].append(on(clusters[n][1]))
    for n, (cl, client, start) in clusters.items():
        client.close()
        cl.close()
        print(f"LocalCluster of {n}: start-up {start:.1f} s (once per study)")
    t_loop, t1, t2 = min(res["loop"]), min(res[1]), min(res[2])
    print(f"{a.cases} closed-loop cases, min of {a.repeats}: plain loop {t_loop:.2f} s "
          f"({t_loop / a.cases:.3f} s per case), dask 1 worker {t1:.2f} s, 2 workers {t2:.2f} s")
    print(f"parallel efficiency, 2 workers against 1: {t1 / (2 * t2):.3f} (asked >= 0.8)")
    print(f"per-case overhead of the dask path against the plain loop: "
          f"{100 * (t1 - t_loop) / t_loop:+.1f} % (asked <= 5 %)")


if __name__ == "__main__":
    main()
