"""The physics-core numbers beside the thesis's: Table 2.2.1, the equivalent
inertias and resonances of section 3.1, the section 4.1 coefficients, the
converter and the engine curve."""
from __future__ import annotations

import math

from .control.plant_model import shift_model_12
from .params import HM440, RPM
from .physics import planetary as pl
from .physics import torque_converter as tc
from .physics.engine import EnginePhysics
from .physics.gearbox import GEARS, GearboxSolver
from .thesis import PRINTED

GEAR_NAMES = {1: "1st", 2: "2nd", 3: "3rd", 4: "4th", -1: "Rev"}
THESIS_RATIOS = {1: 8.32, 2: 4.46, 3: 2.84, 4: 1.99, -1: 6.76}


def comparison_rows(params: HM440) -> list[dict]:
    """Rows {quantity, thesis, ours, unit, note}."""
    s = GearboxSolver(params)
    rows = []
    for g, thesis in THESIS_RATIOS.items():
        note = ""
        if g == 4:
            note = "table uses the nominal 0.70 ratio; Appendix I R_RI = 0.7045 gives 2.001"
        rows.append(dict(quantity=f"Table 2.2.1 overall ratio, {GEAR_NAMES[g]}",
                         thesis=thesis, ours=abs(s.overall_ratio(GEARS[g])), unit="-",
                         note=note))
    I_ip = s.effective_inertia({"B12"}, pl.CR)
    I_2 = s.effective_inertia(GEARS[2], pl.T)
    k, R_D = params.driveline.k, params.planetary.R_D
    G2 = s.overall_ratio(GEARS[2])
    rows += [
        dict(quantity="I_EQ inertia phase (III.5.11)", thesis=0.0367, ours=I_ip,
             unit="kg.m2", note=""),
        dict(quantity="I_EQ 2nd gear (III.8.11)", thesis=0.0712, ours=I_2, unit="kg.m2",
             note=""),
        dict(quantity="analytic shaft resonance, inertia phase", thesis=160.5,
             ours=math.sqrt(k * R_D ** 2 / I_ip), unit="rad/s", note=""),
        dict(quantity="analytic shaft resonance, 2nd gear", thesis=73.37,
             ours=math.sqrt(k / (I_2 * G2 ** 2)), unit="rad/s",
             note="solver ratio 4.452 vs the table's 4.46"),
    ]
    m = shift_model_12(params, s)
    extra = "thesis lumps ~0.0004 kg.m2 more inertia than Appendix I sums to"
    for name, thesis, ours, eq in [
            ("1st gear ratio w_T/w_CR", 2.92, m.G_1, "4.1.1.13"),
            ("2nd gear ratio w_T/w_CR", 1.57, m.G_2, "4.1.2.5"),
            ("a_E (T_eng)", 4.8558, m.a_E, "4.1.1.13"),
            ("a_C2 (T_C2)", 2.2498, m.a_C2, "4.1.1.13"),
            ("a_S (R_D T_S)", 1.6624, m.a_S, "4.1.1.13"),
            ("b_E (T_eng - T_C2)", 4.9593, m.b_E, "4.1.2.1"),
            ("c_C2 (T_C2)", 42.7438, m.c_C2, "4.1.2.2"),
            ("c_S (R_D T_S)", 27.2663, m.c_S, "4.1.2.2")]:
        rows.append(dict(quantity=f"{name}, eq. {eq}", thesis=thesis, ours=ours, unit="-",
                         note=extra if name[:3] in ("a_E", "b_E", "a_C", "a_S") else ""))
    cv = params.converter
    w = 2000 * RPM
    T_P, T_T, _ = tc.torques(cv, w, 0.0)
    rows.append(dict(quantity="converter stall torque ratio (derived, not printed: eq. "
                              "2.2.4.2 / 2.2.4.1 at w_T = 0)", thesis=(PRINTED["converter.turbine[1]"].value
                                                       / PRINTED["converter.pump[1]"].value),
                     ours=T_T / T_P, unit="-", note="a check of the coefficients' transcription"))
    e = EnginePhysics(params.engine)
    curve = [(e.steady_torque(90.0, r * RPM), r) for r in range(800, 6001, 25)]
    T_max, r_max = max(curve)
    rows.append(dict(quantity="engine peak torque (full throttle)", thesis=262.0, ours=T_max,
                     unit="N.m", note="our engine's calibration"))
    rows.append(dict(quantity="engine speed at peak torque", thesis=2000.0, ours=float(r_max),
                     unit="rpm", note="our engine's calibration"))
    return rows


def engine_curve(params: HM440, throttles=(12.0, 30.0, 70.0, 90.0),
                 rpms=range(800, 6001, 400)) -> list[list[float]]:
    """Steady-state torque table: rows rpm, columns the throttles."""
    e = EnginePhysics(params.engine)
    return [[float(r)] + [e.steady_torque(th, r * RPM) for th in throttles] for r in rpms]


def markdown(params: HM440) -> str:
    lines = ["| quantity | thesis | ours | difference | unit | note |",
             "|---|---:|---:|---:|---|---|"]
    for r in comparison_rows(params):
        d = 100.0 * (r["ours"] - r["thesis"]) / abs(r["thesis"])
        lines.append(f"| {r['quantity']} | {r['thesis']:.6g} | {r['ours']:.6g} | "
                     f"{d:+.2f} % | {r['unit']} | {r['note']} |")
    lines += ["", "Steady-state engine torque (N.m):", "",
              "| rpm | 12 deg | 30 deg | 70 deg | 90 deg |", "|---:|---:|---:|---:|---:|"]
    for row in engine_curve(params):
        lines.append("| " + " | ".join(f"{v:.0f}" if i == 0 else f"{v:.1f}"
                                       for i, v in enumerate(row)) + " |")
    return "\n".join(lines) + "\n"
