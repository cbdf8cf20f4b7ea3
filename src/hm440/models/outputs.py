"""The FMU contract's output names for the transmission and the
vehicle, shared by the unit models and the monolithic powertrain."""
from __future__ import annotations

from ..params import MPH
from ..physics import planetary as pl
from ..physics.elements import ELEMENTS
from ..physics.transmission import Mode, TransmissionPhysics


def dissipation(info: dict, w) -> list:
    """Heat rates T_X slip_X of the seven elements and the converter's power
    loss T_P w_P - T_T w_T (the quadrature states E_X and E_conv)."""
    slip, frc = info["slip"], info["friction"]
    return [frc.get(n, 0.0) * slip[n] for n in ELEMENTS] + [
        info["T_P"] * w[pl.P] - info["T_T"] * w[pl.T]]


def gearbox_outputs(phys: TransmissionPhysics, R_D: float, w, mode: Mode, info: dict,
                     energies, pressures) -> dict:
    """The Transmission's contract outputs for speeds w in mode (``info`` from
    TransmissionPhysics.evaluate, ``energies`` the seven E_X, ``pressures``
    the applied ones, through the valves)."""
    torque = phys.element_torque_outputs(info)
    out = {
        "engine_speed": w[pl.P], "turbine_speed": w[pl.T], "w_SI": w[pl.SI],
        "w_RR": w[pl.RR], "w_SR": w[pl.SR], "w_CR": w[pl.CR],
        "output_speed": R_D * w[pl.CR],
        "pump_torque": info["T_P"], "turbine_torque": info["T_T"],
        "gear": phys.gear(mode), "tc_mode": info["tc_mode"],
    }
    for i, n in enumerate(ELEMENTS):
        out[f"T_{n}"] = torque[n]
        out[f"slip_{n}"] = info["slip"][n]
        out[f"locked_{n}"] = n in mode.locked
        out[f"E_{n}"] = energies[i]
        out[f"p_{n}_applied"] = pressures[n]
    return out


def vehicle_outputs(w_V, dw_V, T_L, r) -> dict:
    """The Driveline's contract outputs (the vehicle side of the shaft)."""
    return {"wheel_speed": w_V, "vehicle_speed": w_V * r, "vehicle_speed_mph": w_V * r / MPH,
            "vehicle_acceleration": dw_V * r, "load_torque": T_L}
