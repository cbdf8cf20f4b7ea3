"""The same two SSPs in several FMI masters, against the monolithic
reference: the any-master table of ``hm440 reproduce`` and docs/cosim.md.

Masters: ours with the Gauss-Seidel exchange and with Jacobi, libcosim
(libcosimpy), Ecos (ecospy, needs Debian's libtbb12), and ours at a 2 ms
communication step.  Each row gives the largest deviation over the shifts
(command, torque-phase end, end), clutch energies and T_S peaks, the vehicle
speed at every whole second, the interface energy mismatch, and for the
closed loop t1, the shift end, Table 4.2.2 and |eps1|.
"""
from __future__ import annotations

import math

from ..analysis import Run, closed_loop_metrics, metrics
from ..thesis import TABLE_4_2_2

#: extra delay of every controller command, in communication steps, by
#: master kind: Ecos 0.7.2 hands each FMU at t_k the outputs its connections
#: read at t_(k-1) (it caches the values it gets after a step and transfers
#: them after the next one), so at 1 ms its throttle step reaches the engine
#: at 3.001 s.  Its shift times are compared with the reference's one step
#: later; nothing else is adjusted
COMMAND_DELAY = {"ecos": 1}
MASTERS = [("ours, Gauss-Seidel", "gauss-seidel", 1e-3), ("ours, Jacobi", "jacobi", 1e-3),
           ("libcosim", "libcosim", 1e-3), ("Ecos", "ecos", 1e-3),
           ("ours, Gauss-Seidel, 2 ms", "gauss-seidel", 2e-3),
           ("ours, Jacobi, 2 ms", "jacobi", 2e-3), ("Ecos, 2 ms", "ecos", 2e-3)]


def run_master(kind, pkg, step, stop_time=None):
    """(columns, rows) of one master on ``pkg``'s SystemStructure.ssd."""
    if kind in ("gauss-seidel", "jacobi"):
        from .master import simulate
        return simulate(pkg, schedule=kind, step_size=step, stop_time=stop_time)
    if kind == "libcosim":
        from .libcosim import simulate
        return simulate(pkg, step_size=step, stop_time=stop_time)
    from .ecos import simulate
    return simulate(pkg, step_size=step, stop_time=stop_time)


def open_loop_deviation(run: Run, ref: Run, mr: dict, delay: float = 0.0) -> dict:
    m = metrics(run)
    dt = dE = dP = 0.0
    for a, b in zip(m["shifts"], mr["shifts"]):
        for k in ("command_time", "torque_phase_end_time", "end_time"):
            dt = max(dt, abs(a[k] - b[k] - delay))
        dE = max(dE, abs(a["clutch_energy_J"] / b["clutch_energy_J"] - 1))
        dP = max(dP, abs(a["shaft_torque_peak_Nm"] / b["shaft_torque_peak_Nm"] - 1))
    dv = max(abs(run.at("driveline.vehicle_speed_mph", s) / ref.at("driveline.vehicle_speed_mph", s)
                 - 1) for s in range(1, int(min(ref.t[-1], run.t[-1])) + 1))
    return {"shifts": len(m["shifts"]), "max_time_error_s": dt, "max_energy_error": dE,
            "max_peak_error": dP, "max_speed_error": dv, **energy_mismatch(run)}


def energy_mismatch(run: Run) -> dict:
    """Relative difference of the energy each side of a boundary integrated."""
    out = {}
    for key, a, b in (("engine_energy_mismatch", "engine.engine_work", "transmission.engine_work"),
                      ("shaft_energy_mismatch", "transmission.shaft_work", "driveline.shaft_work")):
        out[key] = abs(run[b][-1] - run[a][-1]) / abs(run[a][-1])
    return out


def closed_loop_deviation(run: Run, delay: float = 0.0) -> dict:
    m = closed_loop_metrics(run)
    st = m["state_t1"]
    return {"t1_s": m["t1"], "t_end_s": m["t_end"],
            "max_table_4_2_2_error": max(abs(st[k] / v - 1) for k, v in TABLE_4_2_2.items()),
            "max_abs_eps1_rel": m["max_abs_eps1_rel"], **energy_mismatch(run)}


def compare(pkg_open, pkg_closed, ref: Run, mr: dict, masters=MASTERS, progress=None) -> dict:
    """{master name: {"open": deviations, "closed": deviations} or {"error": text}}."""
    out = {}
    for name, kind, step in masters:
        if progress:
            progress(name)
        try:
            o = Run(*run_master(kind, pkg_open, step, stop_time=float(ref.t[-1])))
            c = Run(*run_master(kind, pkg_closed, step))
        except ImportError as e:
            out[name] = {"error": f"not installed ({e})"}
            continue
        except Exception as e:  # a master that fails is reported, not hidden
            out[name] = {"error": f"{type(e).__name__}: {e}"}
            continue
        d = COMMAND_DELAY.get(kind, 0) * step
        out[name] = {"open": open_loop_deviation(o, ref, mr, d), "closed": closed_loop_deviation(c)}
    return out


def markdown(table: dict) -> str:
    head = ("| master | shift times (ms) | energies (%) | T_S peaks (%) | speed, whole s (%) | "
            "interface energy (%) | t1 (s) | end (s) | Table 4.2.2 (%) | max |eps1| (% T_S) |\n"
            "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|\n")
    lines = []
    for name, r in table.items():
        if "error" in r:
            lines.append(f"| {name} | {r['error']} |" + " |" * 9)
            continue
        o, c = r["open"], r["closed"]
        e = max(o["engine_energy_mismatch"], o["shaft_energy_mismatch"],
                c["engine_energy_mismatch"], c["shaft_energy_mismatch"])
        lines.append(
            f"| {name} | {1e3 * o['max_time_error_s']:.2f} | {100 * o['max_energy_error']:.3f} | "
            f"{100 * o['max_peak_error']:.3f} | {100 * o['max_speed_error']:.4f} | "
            f"{100 * e:.4f} | {c['t1_s']:.4f} | {c['t_end_s']:.4f} | "
            f"{100 * c['max_table_4_2_2_error']:.3f} | {100 * c['max_abs_eps1_rel']:.4f} |")
    return (head + "\n".join(lines) + "\n\nLargest deviation from the monolithic reference "
            "over the three shifts (open loop, `SystemStructure.ssd`) and the closed loop "
            "(`ClosedLoop12.ssp`); the tests' limits at 1 ms: 2 ms, 1 %, 1 %, 0.1 %, 0.1 %, 7.248 ± 0.003 s, "
            "7.548 ± 0.003 s, 0.5 %, 0.5 %.  Ecos's shift times are taken one step later "
            "(it delivers every command a step late, docs/cosim.md).\n")


def is_finite(table: dict) -> bool:
    return all(math.isfinite(v) for r in table.values() if "error" not in r
               for part in r.values() for v in part.values())
