"""Units of the FMUs' variables and parameters: SI base-unit exponents (the
same in FMI's UnitDefinitions and SSP's ssc:Unit), display units, and the
unit of every core parameter.  Standard library only: the FMUs carry a copy."""
from __future__ import annotations

import math

from ..units import MPH, RPM

#: display units: {unit: [(display unit, factor, offset)]} (display = factor
#: x value + offset)
DISPLAY_UNITS = {"rad/s": [("rpm", 1.0 / RPM, 0.0)],
                 "Pa": [("bar", 1e-5, 0.0), ("kPa", 1e-3, 0.0)],
                 "m/s": [("km/h", 3.6, 0.0), ("mph", 1.0 / MPH, 0.0)],
                 "mph": [("km/h", MPH * 3.6, 0.0)], "rad": [("deg", 180.0 / math.pi, 0.0)],
                 "K": [("degC", 1.0, -273.15)]}
#: the display unit a variable of each unit is shown in by default
DISPLAY_DEFAULT = {"rad/s": "rpm", "Pa": "bar", "m/s": "km/h", "rad": "deg"}


#: unit name -> SI base-unit exponents (kg, m, s, rad) and factor
UNITS = {
    "rad/s": dict(s=-1, rad=1), "N.m": dict(kg=1, m=2, s=-2), "Pa": dict(kg=1, m=-1, s=-2),
    "kg.m2": dict(kg=1, m=2), "s": dict(s=1), "J": dict(kg=1, m=2, s=-2),
    "deg": dict(rad=1, factor=0.017453292519943295), "1": {}, "m/s": dict(m=1, s=-1),
    "mph": dict(m=1, s=-1, factor=MPH), "m/s2": dict(m=1, s=-2),
    "N.m/s": dict(kg=1, m=2, s=-3), "N.m/rad": dict(kg=1, m=2, s=-2, rad=-1),
    "kg": dict(kg=1), "m": dict(m=1), "m2": dict(m=2), "m3": dict(m=3), "rad": dict(rad=1),
    "K": dict(K=1), "J/(kg.K)": dict(m=2, s=-2, K=-1), "kg/s": dict(kg=1, s=-1),
    "Pa/s": dict(kg=1, m=-1, s=-3), "s/rad": dict(s=1, rad=-1), "N": dict(kg=1, m=1, s=-2),
    # N/(km/h)^2 = N / (1/3.6 m/s)^2 = 12.96 N.s2/m2 = 12.96 kg/m
    "N.h2/km2": dict(kg=1, m=-1, factor=12.96), "rad/s2": dict(s=-2, rad=1),
    "g": dict(kg=1, factor=0.001), "deg.s/rad": dict(s=1, factor=0.017453292519943295),
}

#: units of the core parameters by dotted name (flat_items(params)); tuples are
#: expanded to name[1], name[2], ...
PARAM_UNITS = {
    "inertias.": "kg.m2", "planetary.": "1", ".N": "1", ".R": "m", ".A": "m2", ".theta": "rad",
    "friction.mu_decay": "s/rad", "friction.slip_zero": "rad/s", "friction.": "1",
    "converter.": "N.m/(rad/s)2", "converter.stall_ratio": "1",
    "converter.model": "", "converter.time_constant": "s",
    "driveline.k": "N.m/rad", "driveline.c": "N.m.s/rad", "driveline.mass": "kg",
    "driveline.tire_radius": "m", "driveline.load_c0": "N", "driveline.load_c2": "N.h2/km2",
    "engine.V_d": "m3", "engine.V_m": "m3", "engine.P_amb": "Pa", "engine.T_m": "K",
    "engine.R_air": "J/(kg.K)", "engine.throttle_max_flow": "kg/s", "engine.N_eta_peak": "rad/s",
    "engine.delay_angle": "rad", "engine.delay_min_speed": "rad/s", "engine.spark_advance": "deg",
    "engine.throttle_max": "deg", "engine.request_lag": "s", "engine.request_min": "N.m",
    "engine.request_max": "N.m", "engine.retard_lag": "s", "engine.request_delay": "s", "engine.drag_speed": "rad/s", "engine.fire_speed": "rad/s",
    "engine.rev_limit": "rad/s", "engine.rev_cut": "rad/s",
    "engine.fuel_resume_speed": "rad/s", "engine.fuel_cut_speed": "rad/s",
    "engine.throttle_leak_flow": "kg/s", "engine.idle_decel_opening": "1",
    "engine.idle_decel_speed": "rad/s",
    "engine.idle_speed": "rad/s", "engine.idle_max_flow": "kg/s", "engine.idle_kp": "s/rad",
    "engine.idle_ki": "1/rad", "engine.idle_spark_retard": "deg",
    "engine.idle_spark_gain": "deg.s/rad", "engine.idle_throttle": "deg", "engine.starter_torque": "N.m", "engine.starter_speed": "rad/s",
    "engine.": "1",
    "open_loop.throttle": "deg", "open_loop.t_warmup": "s", "open_loop.t_tip_out": "s", "open_loop.t_brake": "s", "open_loop.t_release": "s",
    "open_loop.brake_torque": "N.m", "open_loop.upshift_mph": "mph",
    "open_loop.p_": "Pa", "open_loop.profile": "",
    "closed_loop.T_C2_rate": "N.m/s", "closed_loop.ddT_SD": "N.m/s2", "closed_loop.shift_time": "s",
    "closed_loop.lambda": "1/s", "closed_loop.eta1": "N.m/s2", "closed_loop.phi1": "N.m/s",
    "closed_loop.eta2": "rad/s2", "closed_loop.phi2": "rad/s", "closed_loop.p_LU": "Pa",
    "closed_loop.sample_time": "s", "closed_loop.mu_adaptation": "1",
    "closed_loop.observer": "", "closed_loop.pickup_teeth": "1", "closed_loop.pickup_seed": "1",
    "closed_loop.pickup_resolution": "s", "closed_loop.pickup_jitter": "s",
    "closed_loop.observer_pole": "1/s", "closed_loop.handover_overshoot": "1",
    "closed_loop.retard_margin": "1", "closed_loop.max_shift_time": "s",
    "closed_loop.lost_fraction": "1",
    "closed_loop.min_torque_phase": "s",
    "valves.rate": "Pa/s", "valves.resolution": "Pa",
    "shift_map.throttle": "deg", "shift_map.speeds_": "mph", "shift_map.lockup_fraction": "1",
    "shift_map.lockup_ramp": "s", "shift_map.lockup_control": "",
    "shift_map.lockup_slip_time": "s", "shift_map.lockup_slip_gain": "1/s", "shift_map.surge_damping": "s",
    "shift_map.settle_time": "s", "shift_map.settle_rate": "N.m/s",
    "driver.kp": "1/s", "driver.ki": "1/s2", "driver.rotating_mass_factor": "1",
    "driver.brake_max": "N.m", "driver.brake_hold": "N.m", "driver.stop_speed": "m/s", "driver.sample_time": "s",
    "shift_map.in_open_loop": "", "shift_map.hysteresis": "mph", "shift_map.down_release": "s",
    "shift_map.min_time_in_gear": "s", "shift_map.tcc_speeds": "mph",
    "shift_map.tcc_hysteresis": "mph", "shift_map.tcc_max_throttle": "deg",
    "shift_map.downshift_control": "", "closed_loop.upshift_slip": "", "shift_map.power_on_throttle": "deg",
    "shift_map.down_slip_time": "s", "shift_map.down_slip_gain": "1/s",
    "shift_map.down_sync_slip": "rad/s", "shift_map.down_max_time": "s",
}
UNITS["N.m/(rad/s)2"] = dict(kg=1, m=2, rad=-2)
UNITS["1/s"] = dict(s=-1)
UNITS["1/s2"] = dict(s=-2)
UNITS["N.m.s/rad"] = dict(kg=1, m=2, s=-1, rad=-1)
UNITS["1/rad"] = dict(rad=-1)
UNITS["N.m/s2"] = dict(kg=1, m=2, s=-4)


def unit_attributes(unit: str) -> dict:
    """BaseUnit attributes (exponents and factor, as strings) of a unit name:
    the same in FMI's UnitDefinitions and SSP's ssc:Unit."""
    spec = dict(UNITS[unit])
    factor = spec.pop("factor", None)
    attrs = {k: str(v) for k, v in spec.items()}
    if factor is not None:
        attrs["factor"] = repr(factor)
    return attrs


def param_unit(name: str) -> str:
    if name.startswith("open_loop.profile"):
        return "Pa/s" if name.endswith(".rate") else "Pa"
    best = ""
    for key, unit in PARAM_UNITS.items():
        if (key.endswith(".") and name.startswith(key)) or (not key.endswith(".") and (
                name.startswith(key) or name.endswith(key))):
            if len(key) > len(best):
                best, u = key, unit
    if not best:
        raise KeyError(f"no unit for parameter {name}")
    return u
