"""Regression pins: what the thesis does not give but a change should not
move silently: every open-loop shift's command, torque-phase end
and end time, clutch energy, shaft-torque peak and turbine speed at the end;
the vehicle speed at every whole second of the open-loop reference run; the
closed loop's t1, end, phi, Delta and tracking errors.

These are our own results, pinned, not thesis values.  The pinned file
(tests/regression_pins.json) is written by ``python -m hm440.pins --write``
and reviewed like code; tests/test_regression_pins.py fails, naming every
value that moved, when a change moves one beyond its tolerance.
"""
from __future__ import annotations

import json
import math
import pathlib
import sys

#: tolerances: a moved value is one outside |x - pin| <= abs + rel |pin|
#: (far above floating-point noise, far below what any physical change does:
#: removing the aerodynamic road load moves the 2-3 command by 0.36 s)
TOL = {"time": (2e-4, 0.0), "speed": (0.0, 1e-5), "energy": (0.0, 1e-5),
       "torque": (0.0, 1e-5), "angle": (0.0, 1e-5), "state": (0.0, 1e-5),
       "error": (1e-4, 1e-3)}

PIN_FILE = pathlib.Path(__file__).resolve().parents[2] / "tests" / "regression_pins.json"


def compute(params=None) -> dict:
    """{name: (value, kind)} from the monolithic reference runs (with
    ``params``, default: the model's)."""
    from .analysis import Run, closed_loop_metrics, metrics
    from .params import DEFAULT
    from .reference import closed_loop, open_loop

    params = params or DEFAULT
    cols, rows, _ = open_loop(params)
    run = Run(cols, rows)
    out = {}
    for s in metrics(run)["shifts"]:
        k = s["shift"]
        out[f"open_loop.{k}.command_time"] = (s["command_time"], "time")
        out[f"open_loop.{k}.torque_phase_end_time"] = (s["torque_phase_end_time"], "time")
        out[f"open_loop.{k}.end_time"] = (s["end_time"], "time")
        out[f"open_loop.{k}.clutch_energy_J"] = (s["clutch_energy_J"], "energy")
        out[f"open_loop.{k}.shaft_torque_peak_Nm"] = (s["shaft_torque_peak_Nm"], "torque")
        out[f"open_loop.{k}.turbine_speed_rpm_at_end"] = (s["turbine_speed_rpm_at_end"], "speed")
    t_end = float(run.t[-1])
    for sec in range(1, int(math.floor(t_end)) + 1):
        out[f"open_loop.vehicle_speed_mph_at_{sec:02d}s"] = (
            float(run.at("driveline.vehicle_speed_mph", float(sec))), "speed")
    cols, rows, st = closed_loop(params)
    m = closed_loop_metrics(Run(cols, rows), st)
    for key, kind in (("t1", "time"), ("t_end", "time"), ("t_lock_C2", "time"),
                      ("phi_rad", "angle"), ("Delta_s", "time"),
                      ("max_abs_eps1_Nm", "error"), ("max_abs_eps2_rad_s", "error"),
                      ("T_S_peak_to_peak_after_Nm", "torque"), ("T_S_ringing_Nm", "torque")):
        out[f"closed_loop.{key}"] = (float(m[key]), kind)
    for key in ("w_T", "w_CR", "T_S", "dT_S", "w_V"):
        out[f"closed_loop.state_t1.{key}"] = (float(m["state_t1"][key]), "state")
    return {k: (float(v), kind) for k, (v, kind) in out.items()}


def moved(pins: dict, now: dict) -> list[str]:
    """The pins that moved beyond their tolerance (or disappeared, or are new)."""
    out = []
    for name, pin in sorted(pins.items()):
        if name not in now:
            out.append(f"{name}: pinned {pin['value']!r}, now missing")
            continue
        x = now[name][0]
        a, r = TOL[pin["kind"]]
        if not abs(x - pin["value"]) <= a + r * abs(pin["value"]):
            out.append(f"{name}: pinned {pin['value']!r}, now {x!r} "
                       f"(moved {x - pin['value']:+.6g}, tolerance {a:g} + {r:g} x |pin|)")
    for name in sorted(set(now) - set(pins)):
        out.append(f"{name}: new ({now[name][0]!r}), not pinned")
    return out


def write(path=PIN_FILE):
    now = compute()
    lines = ['{"note": "regression pins of our own results (not thesis values); written by '
             '`python -m hm440.pins --write`, reviewed like code; tolerances in hm440.pins.TOL",',
             ' "pins": {']
    items = sorted(now.items())
    for i, (k, (v, kind)) in enumerate(items):
        comma = "," if i < len(items) - 1 else ""
        lines.append(f'  {json.dumps(k)}: {{"value": {v!r}, "kind": "{kind}"}}{comma}')
    lines.append(" }}")
    path.write_text("\n".join(lines) + "\n")
    json.loads(path.read_text())  # it parses
    return path


def main(argv=None):
    argv = sys.argv[1:] if argv is None else argv
    if argv == ["--write"]:
        print(f"wrote {write()}")
        return 0
    pins = json.loads(PIN_FILE.read_text())["pins"]
    bad = moved(pins, compute())
    print("\n".join(bad) if bad else f"all {len(pins)} pins hold")
    return 1 if bad else 0


if __name__ == "__main__":
    raise SystemExit(main())
