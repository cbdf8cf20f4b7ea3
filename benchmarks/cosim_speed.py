"""Speed of the co-simulation: the native plant FMUs against the Python ones.

Everything in one run, contenders interleaved (A B C ... A B C ...) and the
minimum of the repeats reported (noise on a shared machine only adds time),
CPU time of this process (or of the child for the C driver), the load
average printed with the results:

* the three native plant models stepped alone in C (benchmarks/plant_step.c:
  the FMU's own fmi2DoStep, no master): microseconds of CPU per 1 ms step;
* our master, the 30 s open loop, Gauss-Seidel, recording every output of
  every step into a CSV: native plant + Python Controller against all four
  Python FMUs;
* libcosim and Ecos on the same two SSPs;
* what recording costs in our master: the native run to CSV, to Arrow IPC
  and recording nothing; and the same for the native plant alone in our
  master (no Controller: its inputs held, 70 deg in 1st gear), where no
  Python runs between the stepper's calls, so the recording's cost stands
  against the native physics it records;
* the monolithic Python reference run (no FMI) to the same stop time, the
  yardstick of the Python-FMU co-simulation;
* libcosim's and Ecos's own work per step (their native-plant step less our
  master's whole one) and the ratio it caps them at;
* (``--long``) 1000 s of the open loop at ``--output-interval 0.1``, once,
  native plant.

Run: python benchmarks/cosim_speed.py [--stop 30] [--repeats 3] [--long]
No timing assertions anywhere: the tests check results, this prints speed.
"""
from __future__ import annotations

import argparse
import os
import pathlib
import subprocess
import sys
import tempfile
import time
import zipfile

import numpy as np
from fmpy import read_model_description
from lxml import etree

from hm440.cosim import ssp as sspmod
from hm440.fmu.build import ROOT, build_all, c_compiler
from hm440.fmu.native import NATIVE

HERE = pathlib.Path(__file__).resolve().parent
#: inputs for each plant FMU stepped alone: a 70 deg engine at 2500 rpm
#: accelerating; the transmission in 1st gear under engine torque; the car
#: pushed by the shaft
PLANT_INPUTS = {
    "Engine": {"throttle": 70.0, "engine_speed": 260.0, "engine_acceleration": 20.0},
    "Transmission": {"engine_torque": 180.0, "p_C1": 1e6, "p_B12": 1e6, "wheel_speed": 2.0,
                     "wheel_acceleration": 3.0},
    "Driveline": {"shaft_torque": 900.0},
}


def build(out: pathlib.Path) -> dict:
    """Both builds and their SSPs: {"native": {...}, "python": {...}}."""
    res = {}
    for kind in ("native", "python"):
        d = out / kind
        build_all(d / "fmus", progress=lambda *a: None, python=kind == "python")
        res[kind] = {p.name: p for p in sspmod.package_all(d, ROOT / "ssp", d / "fmus")}
        res[kind]["fmus"] = d / "fmus"
    return res


def plant_alone(fmus: pathlib.Path, tmp: pathlib.Path, steps: int) -> dict:
    """{name: us per 1 ms step} of each native plant FMU stepped alone in C."""
    cc = c_compiler()
    exe = tmp / "plant_step"
    subprocess.run([cc, "-O2", "-std=c99", f"-I{NATIVE}", "-o", str(exe),
                    str(HERE / "plant_step.c"), "-ldl"], check=True)
    args = []
    for name, inputs in PLANT_INPUTS.items():
        d = tmp / "alone" / name
        zipfile.ZipFile(fmus / f"{name}.fmu").extractall(d)
        md = read_model_description(str(d))
        vr = {v.name: v.valueReference for v in md.modelVariables}
        sets = ",".join(f"{vr[k]}={x!r}" for k, x in inputs.items())
        args.append(f"{d}:{md.guid}:{sets}")
    out = subprocess.run([str(exe), str(steps)] + args, capture_output=True, text=True,
                         check=True).stdout
    return {line.split()[0]: float(line.split()[1]) for line in out.splitlines()}


#: the Controller's plant inputs, held when the plant runs alone in our master
HELD = {"engine.throttle": 70.0, "transmission.p_C1": 1e6, "transmission.p_B12": 1e6}
_SSD = "{http://ssp-standard.org/SSP1/SystemStructureDescription}"


def plant_package(pkg: pathlib.Path, out: pathlib.Path) -> pathlib.Path:
    """``pkg`` without its Controller: the component and its connections
    removed from the main SSD."""
    with zipfile.ZipFile(pkg) as z, zipfile.ZipFile(out, "w") as w:
        for info in z.infolist():
            data = z.read(info)
            if info.filename == "SystemStructure.ssd":
                root = etree.fromstring(data)
                for el in list(root.iter(f"{_SSD}Component", f"{_SSD}Connection")):
                    if "controller" in (el.get("name"), el.get("startElement"),
                                        el.get("endElement")):
                        el.getparent().remove(el)
                data = etree.tostring(root, xml_declaration=True, encoding="UTF-8")
            w.writestr(info, data)
    return out


class Discard:
    """A sink that lends the master a block and never writes it: the rows are
    read (the outputs evaluated, the values moved into the block), not
    written."""

    def __init__(self, columns):
        self.block, self.offered = np.empty((len(columns), 2048)), 0

    def free(self):
        return self.block, self.offered, 1

    def took(self, offered, rows):
        self.offered += offered

    def row(self, values):  # (the master's path without its C stepper)
        self.offered += 1


def plant_recording(pkg, tmp, stop) -> tuple[dict, int]:
    """({what: fn}, columns) of the native plant alone in our master to
    ``stop``: recording nothing, every step read but not written
    (:class:`Discard`), to Arrow, to CSV; fn() returns the CPU seconds of the
    run alone (loading the FMUs, a fixed cost, left out: here it would be a
    large part of the whole); columns: how many a recorded row has."""
    from hm440.cosim.master import Master, System
    from hm440.results import result_sink

    with System(pkg) as system, Master(system, overrides=HELD) as m:
        columns = len(m.columns())

    def run(path):
        def go():
            with System(pkg) as system, Master(system, overrides=HELD) as m:
                t = time.process_time()
                if path is None:
                    m.run(stop_time=stop, record=False)
                elif path == "read":
                    m.run(stop_time=stop, sink=Discard(m.columns()))
                else:
                    with result_sink(path, m.columns()) as s:
                        m.run(stop_time=stop, sink=s)
                return time.process_time() - t
        return go
    return {"none": run(None), "read": run("read"), "arrow": run(tmp / "plant.arrow"),
            "csv": run(tmp / "plant.csv")}, columns


def cpu_of(fn) -> tuple[float, float]:
    """(CPU, wall) seconds of fn(): CPU counts every thread of this process
    (libcosim and Ecos step FMUs in threads of their own)."""
    t, w = time.process_time(), time.perf_counter()
    fn()
    return time.process_time() - t, time.perf_counter() - w


def our_master(pkg, stop, path, every=1, record=True):
    """Our master to ``stop``, every ``every``-th row into a result file (CSV,
    or Arrow for a name ending .arrow; as hm440 simulate does), read but not
    written (``path`` "read": :class:`Discard`), or nothing recorded."""
    from hm440.cosim.master import Master, System
    from hm440.results import result_sink

    def run():
        made = {}

        def sink(columns):
            made["s"] = Discard(columns) if path == "read" else result_sink(path, columns, every)
            return made["s"]

        with System(pkg) as system, Master(system) as m:
            if not record:
                m.run(stop_time=stop, record=False)
                return
            m.run(stop_time=stop, sink=sink)
            if path != "read":
                made["s"].close()
    return run


def libcosim(pkg, stop):
    from hm440.cosim.libcosim import simulate
    return lambda: simulate(pkg, stop_time=stop)


def ecos(pkg, stop):
    from hm440.cosim.ecos import simulate
    return lambda: simulate(pkg, stop_time=stop)


def available(kind) -> bool:
    try:
        __import__({"libcosim": "libcosimpy", "Ecos": "ecospy"}[kind])
        return True
    except (ImportError, OSError):
        return False


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--stop", type=float, default=30.0, help="simulated seconds (default 30)")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--alone-steps", type=int, default=200_000)
    ap.add_argument("--long", action="store_true", help="also 1000 s at --output-interval 0.1")
    args = ap.parse_args(argv)
    with tempfile.TemporaryDirectory(prefix="hm440-bench-") as t:
        tmp = pathlib.Path(t)
        print("building both builds ...", flush=True)
        b = build(tmp)
        masters = ["ours"] + [k for k in ("libcosim", "Ecos") if available(k)]
        make = {"ours": lambda pkg, kind: our_master(pkg, args.stop, tmp / f"{kind}.csv"),
                "libcosim": lambda pkg, kind: libcosim(pkg, args.stop),
                "Ecos": lambda pkg, kind: ecos(pkg, args.stop)}
        cpu, wall = {}, {}
        alone, plant = {}, {}
        plant_fns, plant_columns = plant_recording(plant_package(b["native"]["HM440.ssp"], tmp / "plant.ssp"),
                                    tmp, args.stop)
        ref_cpu = float("inf")
        for r in range(args.repeats):
            from hm440.reference import open_loop

            c, _ = cpu_of(lambda: open_loop(stop_time=args.stop))
            ref_cpu = min(ref_cpu, c)
            print(f"  repeat {r + 1}: reference (monolithic Python) {c:7.2f} s CPU", flush=True)
            for name, us in plant_alone(b["native"]["fmus"], tmp, args.alone_steps).items():
                alone[name] = min(alone.get(name, float("inf")), us)
            for master in masters:
                for kind in ("native", "python"):
                    key = (master, kind)
                    c, w = cpu_of(make[master](b[kind]["HM440.ssp"], kind))
                    cpu[key] = min(cpu.get(key, float("inf")), c)
                    wall[key] = min(wall.get(key, float("inf")), w)
                    print(f"  repeat {r + 1}: {master:8s} {kind:6s} {c:7.2f} s CPU, {w:7.2f} s "
                          "wall", flush=True)
            # what recording costs: the same native run to Arrow, read but not
            # written, and recording nothing
            pkg = b["native"]["HM440.ssp"]
            for key, fn in ((("ours", "arrow"), our_master(pkg, args.stop, tmp / "native.arrow")),
                            (("ours", "read"), our_master(pkg, args.stop, "read")),
                            (("ours", "none"), our_master(pkg, args.stop, None, record=False))):
                c, _ = cpu_of(fn)
                cpu[key] = min(cpu.get(key, float("inf")), c)
                print(f"  repeat {r + 1}: ours     native, {key[1]:5s} {c:7.2f} s CPU", flush=True)
            for key, fn in plant_fns.items():
                c = fn()
                plant[key] = min(plant.get(key, float("inf")), c)
                print(f"  repeat {r + 1}: ours     plant alone, {key:5s} {c:7.2f} s CPU",
                      flush=True)
        long_cpu = None
        if args.long:
            long_cpu = cpu_of(our_master(b["native"]["HM440.ssp"], 1000.0, tmp / "long.csv",
                                         every=100))[0]
    load = os.getloadavg()
    print(f"\nload average {load[0]:.2f} {load[1]:.2f} {load[2]:.2f} on {os.cpu_count()} cores; "
          f"min of {args.repeats} interleaved repeats; CPU time")
    print("\nnative plant models stepped alone in C (fmi2DoStep, no master), per 1 ms step:")
    for name, us in alone.items():
        print(f"  {name:12s} {us:7.3f} us")
    print(f"  {'all three':12s} {sum(alone.values()):7.3f} us")
    n = int(round(args.stop / 1e-3))
    print(f"\nthe open loop to {args.stop:g} s at 1 ms (Gauss-Seidel where ours), "
          "every output of every step recorded:")
    print(f"  {'master':10s} {'native plant':>14s} {'Python FMUs':>14s} {'ratio':>7s}")
    for master in masters:
        a, p = cpu[(master, "native")], cpu[(master, "python")]
        print(f"  {master:10s} {a:11.2f} s  {p:11.2f} s  {p / a:6.1f}x   "
              f"({1e6 * a / n:.1f} vs {1e6 * p / n:.1f} us per step)")
    print(f"  {'reference':10s} {ref_cpu:11.2f} s  (the monolithic Python model, no FMI; "
          f"Python-FMU co-simulation / reference {cpu[('ours', 'python')] / ref_cpu:.2f})")
    ours = cpu[("ours", "native")]
    for master in masters[1:]:
        # our master's whole native step (the four FMUs, the exchange, the
        # recording) bounds what our side costs in any master: the rest is
        # the master's own work, which no FMU can make faster
        own = (cpu[(master, "native")] - ours) / n
        if own > 0:
            print(f"  {master}'s own work: at least {1e6 * own:.0f} us per step, so its ratio "
                  f"could not pass {cpu[(master, 'python')] / n / own:.1f}x even with FMUs "
                  "that cost nothing")
    none, read = cpu[("ours", "none")], cpu[("ours", "read")]
    print(f"  recording every output of every step, our master, native plant, per step: "
          f"reading the rows {1e6 * (read - none) / n:.1f} us (the Python Controller "
          f"evaluates the outputs no FMU reads), writing them as Arrow IPC "
          f"{1e6 * (cpu[('ours', 'arrow')] - read) / n:.1f} us, as CSV "
          f"{1e6 * (cpu[('ours', 'native')] - read) / n:.1f} us (nothing recorded: "
          f"{none:.2f} s; the native physics: {sum(alone.values()):.2f} us per step)")
    p0, rd = plant["none"], plant["read"]
    print(f"  the native plant alone in our master (no Python between the stepper's calls), "
          f"per step: nothing recorded {1e6 * p0 / n:.2f} us; its "
          f"{plant_columns} columns every step read (outputs evaluated, rows "
          f"filled) {1e6 * (rd - p0) / n:.2f} us more; written as Arrow IPC "
          f"{1e6 * (plant['arrow'] - rd) / n:.2f} us more, as CSV "
          f"{1e6 * (plant['csv'] - rd) / n:.2f} us more")
    print("  wall time:")
    for master in masters:
        a, p = wall[(master, "native")], wall[(master, "python")]
        print(f"  {master:10s} {a:11.2f} s  {p:11.2f} s  {p / a:6.1f}x")
    if long_cpu is not None:
        print(f"\n1000 s of the open loop at --output-interval 0.1, native plant, our master: "
              f"{long_cpu:.1f} s CPU (real time x{1000.0 / long_cpu:.0f})")


if __name__ == "__main__":
    sys.exit(main())
