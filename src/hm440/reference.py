"""Monolithic reference runs (no FMI): the accuracy yardstick.

The open-loop run of chapter 3: vehicle at rest, engine at 800 rpm, C1 and
B12 applied (1st gear), throttle 12 deg for 3 s then 70 deg, upshifts at 32.3,
52.8 and 70.5 mph, until 3 s after the 3-4 shift has ended.  The whole
powertrain is one state vector (:class:`hm440.models.PowertrainModel`); the
controller is sampled every step (1 ms) like the Controller FMU.

Results have the columns of a co-simulation: ``time`` and
``<component>.<variable>`` with the FMU variable names of DESIGN.md 4.
"""
from __future__ import annotations

import csv
import math
import sys

from .control.schedule import OpenLoopController
from .models import PowertrainModel
from .params import DEFAULT, HM440, RPM
from .physics.gearbox import ELEMENTS

ENGINE_OUT = ("engine_torque", "manifold_pressure")
TRANSMISSION_OUT = (
    ("engine_speed", "turbine_speed", "w_SI", "w_RR", "w_SR", "w_CR", "output_speed",
     "pump_torque", "turbine_torque")
    + tuple(f"{q}_{n}" for n in ELEMENTS for q in ("T", "slip", "locked", "E"))
    + ("gear", "tc_mode"))
DRIVELINE_OUT = ("shaft_torque", "shaft_torque_rate", "wheel_speed", "vehicle_speed",
                 "vehicle_speed_mph", "vehicle_acceleration", "load_torque")
CONTROLLER_OUT = ("throttle",) + tuple(f"p_{n}" for n in ELEMENTS) + ("shift_phase",)

COLUMNS = (["time"] + [f"engine.{v}" for v in ENGINE_OUT]
           + [f"transmission.{v}" for v in TRANSMISSION_OUT]
           + [f"driveline.{v}" for v in DRIVELINE_OUT]
           + [f"controller.{v}" for v in CONTROLLER_OUT])


def _row(t, out, cmd):
    row = [t] + [out[v] for v in ENGINE_OUT] + [out[v] for v in TRANSMISSION_OUT]
    row += [out[v] for v in DRIVELINE_OUT]
    row += [cmd["throttle"]] + [cmd["pressures"][n] for n in ELEMENTS] + [cmd["shift_phase"]]
    return [float(v) for v in row]


def open_loop(params: HM440 = DEFAULT, h: float = 1e-3, stop_time: float | None = None,
              after_last_shift: float = 3.0, max_time: float = 60.0, progress=None):
    """Run the chapter-3 scenario.  Returns (columns, rows, controller log)."""
    ctl = OpenLoopController(params)
    m = PowertrainModel(params, w0=[800 * RPM, 0.0, 0.0, 0.0, 0.0, 0.0],
                        throttle0=ctl.throttle(0.0))
    meas = {"vehicle_speed_mph": 0.0, **{f"locked_{n}": False for n in ELEMENTS},
            **{f"T_{n}": 0.0 for n in ELEMENTS}}
    cmd = ctl.step(0.0, meas)
    m.set_inputs(pressures=cmd["pressures"], throttle=cmd["throttle"])
    m.initialize()
    rows = []
    k = 0
    t_stop = stop_time if stop_time is not None else max_time
    n_stop = int(round(t_stop / h))
    next_report = 1.0
    while True:
        t = k * h
        out = m.outputs()
        cmd = ctl.step(t, out)
        rows.append(_row(t, out, cmd))
        if stop_time is None and ctl.gear == 4 and ctl.phase == 0:
            t_end4 = next(e[0] for e in ctl.log if e[1] == "end" and e[2] == 3)
            n_stop = min(n_stop, int(round((t_end4 + after_last_shift) / h)))
        if k >= n_stop:
            break
        m.set_inputs(pressures=cmd["pressures"], throttle=cmd["throttle"])
        m.advance(h)
        k += 1
        if progress and t >= next_report:
            progress(t, ctl.gear)
            next_report += 1.0
    return list(COLUMNS), rows, ctl.log


def write_csv(path, columns, rows):
    with open(path, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(columns)
        for r in rows:
            w.writerow([repr(float(v)) for v in r])


def read_csv(path):
    """(columns, list of float rows)."""
    with open(path, newline="") as f:
        rd = csv.reader(f)
        cols = next(rd)
        rows = [[float(v) for v in r] for r in rd]
    return cols, rows


def _progress(t, gear):
    print(f"  t = {t:5.1f} s, gear {gear}", file=sys.stderr, flush=True)
