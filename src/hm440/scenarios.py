"""The thesis's scenarios as data: the start of section 4.2 from Table
4.2.1, the closed-loop gains of the sampled controller, and the parameter
sets the SSP packages bind (the SSP writer, :mod:`hm440.cosim.ssp`, only
writes them).  No FMI, no simulation here."""
from __future__ import annotations

from .params import DEFAULT, HM440, START_ENGINE_SPEED
from .thesis import TABLE_4_2_1


def closed_loop_start(params: HM440 = DEFAULT):
    """The start of section 4.2 from Table 4.2.1.  The table over-determines
    it (w_T and w_CR are tied by the 1st-gear ratio; dT_S = k (R_D w_CR - w_V)):
    we honour w_CR, T_S and dT_S, so that w_V = R_D w_CR - dT_S/k = 44.5953
    (table 44.596, 0.001 % off) and w_T = G_1 w_CR = 369.82 (table 369.71,
    0.03 % off); the converter is locked, w_P = w_T."""
    from .physics.gearbox import GEARS, GearboxSolver

    s = GearboxSolver(params)
    tb = TABLE_4_2_1
    w = s.kinematic_speeds(GEARS[1], tb["w_CR"] * s.gear_ratio(GEARS[1]))
    w[0] = w[1]
    w_V = params.planetary.R_D * tb["w_CR"] - tb["dT_S"] / params.driveline.k
    return {"t0": tb["t0"], "w": w, "T_S": tb["T_S"], "w_V": w_V}


#: the closed-loop controller's robustness terms when sampled at 1 ms (the
#: thesis's continuous controller had lambda = eta = 0); see docs/modelling.md
SAMPLED_GAINS = {"lambda1": 300.0, "eta1": 6.0e6, "phi1": 2.0e4, "lambda2": 100.0,
                 "eta2": 400.0, "phi2": 4.0, "mu_adaptation": 0.3}


#: the cycle DriveCycle.ssd drives (its controller's drive_cycle)
DRIVE_CYCLE = "FTP-75"


def _damp(params: dict):
    """The damped vehicle's values (profile ``damped``) into a parameter
    set, in every component whose FMU carries the parameter."""
    from .cosim.ssp import COMPONENTS
    from .fmu.interfaces import ALL
    from .profiles import PROFILES

    for comp, fmu in COMPONENTS.items():
        names = {v.name for v in ALL[fmu] if v.causality == "parameter"}
        params[comp].update({k: v for k, v in PROFILES["damped"].items() if k in names})


def parameter_sets() -> dict:
    """The SSP's parameter sets {ssd: {name, start, stop, params: {component:
    {parameter: value}}, description}}, written by :mod:`hm440.cosim.ssp`."""
    st = closed_loop_start(DEFAULT)  # Table 4.2.1 as the reference run honours it
    w = st["w"]
    closed = {
        "transmission": {**{f"initial_{c}": v for c, v in
                            zip(("w_P", "w_T", "w_SI", "w_RR", "w_SR", "w_CR"), w)},
                         "initial_shaft_torque": st["T_S"]},
        "driveline": {"initial_wheel_speed": st["w_V"]},
        # sampled at 1 ms: the robustness terms the thesis could leave at zero
        "controller": {"control_mode": 1, **{f"closed_loop.{k}": v
                                             for k, v in SAMPLED_GAINS.items()}},
        "engine": {"initial_engine_speed": w[0], "initial_throttle": DEFAULT.open_loop.throttle},
    }
    # the FMUs' defaults are this scenario: a master that applies no parameter
    # set (Ecos's init() without a name) runs it all the same (a test checks)
    open_ = {
        "transmission": {"initial_w_P": START_ENGINE_SPEED, "initial_shaft_torque": 0.0},
        "engine": {"initial_engine_speed": START_ENGINE_SPEED,
                   "initial_throttle": DEFAULT.open_loop.throttle_warmup},
        "controller": {"control_mode": 0, "initial_gear": 1},
        "driveline": {"initial_wheel_speed": 0.0},
    }
    # the chapter-3 drive with every upshift closed loop (the
    # realizable engine, the engine-limited controllers, the shift map), on
    # the damped vehicle
    upshifts = {k: dict(v) for k, v in open_.items()}
    upshifts["controller"] = {"control_mode": 2, **{f"closed_loop.{k}": v
                                                    for k, v in SAMPLED_GAINS.items()}}
    upshifts["engine"]["engine.actuator"] = "realizable"
    _damp(upshifts)
    # what these scenarios fix against a calibration (cosim.ssp.source_files)
    from .profiles import PROFILES
    damped = tuple(PROFILES["damped"])
    # a drive cycle: from rest on a closed throttle, the driver in the loop,
    # the damped vehicle
    from .cycles import load

    cycle = {k: dict(v) for k, v in open_.items()}
    cycle["engine"]["initial_throttle"] = 0.0
    cycle["controller"] = {"control_mode": 3, "initial_gear": 1, "drive_cycle": DRIVE_CYCLE}
    _damp(cycle)
    return {
        "DriveCycle": {"name": "HM440_DriveCycle", "start": 0.0,
                       "stop": load(DRIVE_CYCLE)[1][-1], "params": cycle,
                       "fixed": damped,
                       "description": f"The driver following {DRIVE_CYCLE} from rest, up- and "
                                      "downshifts by the shift map, the damped vehicle"},
        "ClosedLoopUpshifts": {"name": "HM440_ClosedLoopUpshifts", "start": 0.0, "stop": 25.0,
                               "params": upshifts, "fixed": damped,
                               "description": "The 1-4 drive of chapter 3 with every upshift "
                                              "closed loop within the engine's limits, the "
                                              "damped vehicle"},
        "SystemStructure": {"name": "HM440_OpenLoop", "start": 0.0, "stop": 25.0,
                            "params": open_,
                            "description": "Open-loop 1-4 upshifts of thesis chapter 3"},
        "ClosedLoop12": {"name": "HM440_ClosedLoop12", "start": 6.9, "stop": 8.5,
                         "params": closed,
                         "description": "Closed-loop 1-2 shift of thesis section 4.2, from "
                                        "Table 4.2.1"},
    }
