"""Speed of the co-simulation against its physics and its masters (issue 13).

Measured in one run, repeats interleaved (A B C ... A B C ...), min and
median of wall and CPU time, printed as microseconds per 1 ms step and as
ratios of numbers measured here.  The cost per step is the difference of
runs to 2T and to T divided by the steps between: loading, extracting and
initializing (the same for every stop time) drop out.

* overhead: our master on do-nothing FMUs of the same interfaces (built
  here) against a bare batched ctypes loop over the same FMUs (one get and
  one set per FMU and type, preallocated arrays, no recording);
* the real co-simulation (our master, Gauss-Seidel, recording every output)
  against the monolithic reference run;
* our master against libcosim on the same SSP;
* the transmission per step: generated kernels against the generic solver;
* per second of simulated time (the runs report their progress each 1 s):
  the fastest of the repeats for each second, reference and co-simulation,
  and the median over the seconds of their ratio.  Noise on a shared
  machine only adds time, and each second is compared with the same second
  (the same physics: shifts, events), so this ratio is the steadiest.

Run: hm440 build && python benchmarks/cosim_speed.py [stop_time] [repeats]
No timing assertions anywhere: the tests check results, this prints speed.
"""
from __future__ import annotations

import ctypes
import math
import pathlib
import statistics
import sys
import tempfile
import time

from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave

from hm440.cosim import ssp as sspmod
from hm440.cosim.libcosim import simulate as lc_simulate
from hm440.cosim.master import Master, System
from hm440.fmu.build import FMU_SCRIPTS, ROOT, build_fmu
from hm440.models import TransmissionModel
from hm440.params import DEFAULT
from hm440.physics.transmission import TransmissionPhysics
from hm440.reference import open_loop

NULL_SCRIPT = '''"""Do-nothing {name} FMU: the interface of the real one, no model."""
import importlib

_RT = "hm440"
_slave = importlib.import_module(_RT + ".fmu.slave")
_if = importlib.import_module(_RT + ".fmu.interfaces")
_ZERO = {{"Real": 0.0, "Integer": 0, "Boolean": False, "String": ""}}


class _Null:
    t = 0.0

    def initialize(self):
        pass

    def get_state(self):
        return {{}}

    def set_state(self, s):
        pass


class {name}(_slave.Hm440Slave):
    """Do-nothing {name}."""

    fmu_name = "{name}"
    _outs = {{v.name: _ZERO[v.type] for v in _if.ALL["{name}"] if v.causality == "output"}}

    def make_model(self, params, p):
        return _Null()

    def apply_inputs(self, m, u):
        pass

    def read_outputs(self, m, u):
        return self._outs

    def commit_step(self, m, t, h):
        pass

    def live_output(self, m, name, u):
        return self._outs[name]
'''


def build_null_ssp(out: pathlib.Path) -> pathlib.Path:
    """HM440.ssp with do-nothing FMUs of the same interfaces."""
    fmus = out / "fmus"
    for name in FMU_SCRIPTS:
        build_fmu(name, fmus, script=NULL_SCRIPT.format(name=name), tag="null")
    return sspmod.package_all(out, ROOT / "ssp", fmus)[0]


class BareLoop:
    """The least a Python master can do per step over an SSD's FMUs: one
    get and one set per FMU and type straight through ctypes, preallocated
    arrays, Jacobi order, no recording."""

    CT = {"Real": ctypes.c_double, "Integer": ctypes.c_int, "Boolean": ctypes.c_int}

    def __init__(self, ssp_path):
        self.system = System(ssp_path)
        self.fmus, self.dirs, md = {}, [], {}
        for comp in self.system.components:
            path = self.system.fmu_path(comp)
            md[comp] = read_model_description(str(path))
            d = extract(str(path))
            self.dirs.append(d)
            f = FMU2Slave(guid=md[comp].guid, unzipDirectory=d,
                          modelIdentifier=md[comp].coSimulation.modelIdentifier,
                          instanceName=comp)
            f.instantiate()
            self.fmus[comp] = f
        var = {c: {v.name: v for v in m.modelVariables} for c, m in md.items()}
        gets, sets = {}, {}
        for a, b, c, d in self.system.connections:
            typ = var[a][b].type
            gets.setdefault((a, typ), []).append(var[a][b].valueReference)
            sets.setdefault((c, typ), []).append((var[c][d].valueReference,
                                                  (a, typ), len(gets[(a, typ)]) - 1))
        self.get_ops, self.bufs = [], {}
        for (comp, typ), vrs in gets.items():
            f = self.fmus[comp]
            buf = (self.CT[typ] * len(vrs))()
            self.bufs[(comp, typ)] = buf
            self.get_ops.append((getattr(f.dll, f"fmi2Get{typ}"), f.component,
                                 (ctypes.c_uint * len(vrs))(*vrs), len(vrs), buf))
        self.set_ops = []
        for (comp, typ), items in sets.items():
            f = self.fmus[comp]
            buf = (self.CT[typ] * len(items))()
            copy = [(i, self.bufs[src], j) for i, (_, src, j) in enumerate(items)]
            self.set_ops.append((getattr(f.dll, f"fmi2Set{typ}"), f.component,
                                 (ctypes.c_uint * len(items))(*[vr for vr, _, _ in items]),
                                 len(items), buf, copy))
        self.steps = [(f.dll.fmi2DoStep, f.component) for f in self.fmus.values()]

    def run(self, stop, h=1e-3, progress=None):
        for f in self.fmus.values():
            f.setupExperiment(startTime=0.0)
            f.enterInitializationMode()
            f.exitInitializationMode()
        n = int(round(stop / h))
        every = int(round(1.0 / h))
        for k in range(n):
            t = k * h
            if progress is not None and k and k % every == 0:
                progress(t)
            for fn, c, vr, nv, buf in self.get_ops:
                fn(c, vr, nv, buf)
            for fn, c, vr, nv, buf, copy in self.set_ops:
                for i, src, j in copy:
                    buf[i] = src[j]
                fn(c, vr, nv, buf)
            for fn, c in self.steps:
                fn(c, t, h, 1)

    def close(self):
        import shutil
        for f in self.fmus.values():
            f.terminate()
            f.freeInstance()
        for d in self.dirs:
            shutil.rmtree(d, ignore_errors=True)
        self.system.close()


def master_run(ssp_path, stop, schedule="gauss-seidel", progress=None):
    with System(ssp_path) as system, Master(system, schedule=schedule) as m:
        m.run(stop_time=stop, progress=progress)


class Seconds:
    """Wall time of each second of simulated time over a run, from the
    runs' progress reports (the first second, with loading, dropped)."""

    def __init__(self):
        self.last = None
        self.times = {}

    def __call__(self, t, *_):
        now = time.perf_counter()
        k = int(round(t))
        if self.last is not None and k >= 2:
            self.times[k] = now - self.last
        self.last = now


def per_second(runs, stop, repeats):
    """{second: (fastest of runs[0], fastest of runs[1])} over the repeats
    (interleaved), microseconds per 1 ms step; ``runs``: two functions of
    (stop, progress)."""
    best = ({}, {})
    for _ in range(repeats):
        for i, run in enumerate(runs):
            sec = Seconds()
            run(stop, sec)
            for k, dt in sec.times.items():
                best[i][k] = min(best[i].get(k, math.inf), dt * 1e3)
    return {k: (best[0][k], best[1][k]) for k in sorted(set(best[0]) & set(best[1]))}


def print_per_second(title, secs, target):
    ratios = sorted(b / a for a, b in secs.values())
    print(f"per second of simulated time, fastest of the repeats (us per step), {title}:")
    print("  " + "  ".join(f"{k}s {a:.0f}/{b:.0f}" for k, (a, b) in secs.items()))
    print(f"  ratio, median over the seconds: {statistics.median(ratios):.2f} "
          f"(range {ratios[0]:.2f}-{ratios[-1]:.2f}; target {target})")


def bare_run(ssp_path, stop, progress=None):
    loop = BareLoop(ssp_path)
    try:
        loop.run(stop, progress=progress)
    finally:
        loop.close()


def transmission_steps(generic: bool, n=3000):
    """n steps of 1 ms of the Transmission core in 1st gear near the 1-2
    shift (turbine driven, C1/B12 locked, C2 filling)."""
    m = TransmissionModel(DEFAULT, w0=[400.0, 369.7, 369.7, 120.6, 0.0, 126.6], T_S0=1569.8)
    m.set_inputs(T_E=200.0, w_V=44.59, pressures={"C1": 1e6, "B12": 1e6, "C2": 2e5})
    m.initialize()
    orig = TransmissionPhysics.evaluate
    if generic:
        TransmissionPhysics.evaluate = TransmissionPhysics.evaluate_generic
    try:
        for _ in range(n):
            m.advance(1e-3)
    finally:
        TransmissionPhysics.evaluate = orig


def measure(cases, repeats, stop):
    """{label: (wall per step [min, median], cpu per step [min, median])}:
    each case run to stop and to 2 stop, the cases interleaved."""
    raw = {(label, k): ([], []) for label, _, _ in cases for k in (1, 2)}
    for _ in range(repeats):
        for label, fn, _ in cases:
            for k in (1, 2):
                w0, c0 = time.perf_counter(), time.process_time()
                fn(k * stop)
                raw[(label, k)][0].append(time.perf_counter() - w0)
                raw[(label, k)][1].append(time.process_time() - c0)
    out = {}
    for label, _, steps in cases:
        per = []
        for i in (0, 1):  # wall, cpu
            a, b = raw[(label, 1)][i], raw[(label, 2)][i]
            per.append(((min(b) - min(a)) / steps * 1e6,
                        (statistics.median(b) - statistics.median(a)) / steps * 1e6))
        out[label] = per
    return out


def main():
    stop = float(sys.argv[1]) if len(sys.argv) > 1 else 10.0
    repeats = int(sys.argv[2]) if len(sys.argv) > 2 else 3
    ssp = pathlib.Path("build/HM440.ssp")
    if not ssp.exists():
        raise SystemExit("build/HM440.ssp missing: run `hm440 build` first")
    with tempfile.TemporaryDirectory(prefix="hm440-null-") as tmp:
        null = build_null_ssp(pathlib.Path(tmp))
        n_steps = stop / 1e-3
        n_tr = 1000
        cases = [
            ("reference (monolithic)", lambda T: open_loop(stop_time=T), n_steps),
            ("our master, GS", lambda T: master_run(ssp, T), n_steps),
            ("our master, Jacobi", lambda T: master_run(ssp, T, "jacobi"), n_steps),
            ("libcosim", lambda T: lc_simulate(ssp, stop_time=T), n_steps),
            ("our master, null FMUs", lambda T: master_run(null, T), n_steps),
            ("bare ctypes loop, null FMUs", lambda T: bare_run(null, T), n_steps),
            ("transmission, kernels",
             lambda T: transmission_steps(False, int(round(T / stop * n_tr))), n_tr),
            ("transmission, generic",
             lambda T: transmission_steps(True, int(round(T / stop * n_tr))), n_tr),
        ]
        res = measure(cases, repeats, stop)
    print(f"runs to {stop:g} s and {2 * stop:g} s at 1 ms, {repeats} interleaved repeats; "
          "us per 1 ms step (min / median), wall and CPU")
    per = {}
    for label, _, _ in cases:
        (wmin, wmed), (cmin, cmed) = res[label]
        per[label] = wmin
        print(f"  {label:30s} wall {wmin:7.1f} / {wmed:7.1f}   CPU {cmin:7.1f} / {cmed:7.1f}")
    print("ratios (min wall, this run):")
    print(f"  master / bare loop, null FMUs: "
          f"{per['our master, null FMUs'] / per['bare ctypes loop, null FMUs']:.2f}  (target <= 1.5)")
    print(f"  co-simulation (GS) / reference: "
          f"{per['our master, GS'] / per['reference (monolithic)']:.2f}  (target <= 1.5)")
    print(f"  libcosim / our master (GS): "
          f"{per['libcosim'] / per['our master, GS']:.2f}  (target >= 3)")
    print(f"  transmission generic / kernels: "
          f"{per['transmission, generic'] / per['transmission, kernels']:.2f}  (target >= 1.8)")
    with tempfile.TemporaryDirectory(prefix="hm440-null-") as tmp:
        null = build_null_ssp(pathlib.Path(tmp))
        print_per_second("bare loop / our master, null FMUs", per_second(
            [lambda T, p: bare_run(null, T, p), lambda T, p: master_run(null, T, progress=p)],
            2 * stop, repeats), "<= 1.5")
    print_per_second("reference / co-simulation (GS)", per_second(
        [lambda T, p: open_loop(stop_time=T, progress=p), lambda T, p: master_run(ssp, T, progress=p)],
        2 * stop, repeats), "<= 1.5")


if __name__ == "__main__":
    main()
