"""Closed-loop 1-2-3-4 upshifts (ours): the driver of the open loop, a shift
map, the converter locked before the first shift, each upshift under an
:class:`hm440.control.upshift.UpshiftController` with the realizable
engine's limits, and a surge damper between shifts.  Standard library only.
"""
from __future__ import annotations

import copy
import math
from dataclasses import asdict

from ..params import HM440
from ..physics.checks import finite
from ..physics.elements import ELEMENTS, SPRAG
from ..physics.gearbox import APPLIED
from .lockup import LockupSlipControl
from .schedule import NONE, OpenLoopController, SampledController, map_speed
from .upshift import NoHandover, UpshiftController, UpshiftState


def measurements(meas: dict, r: float) -> dict:
    """The controller's view of the FMU inputs (checked finite)."""
    return {"T_S": finite("shaft_torque", meas["shaft_torque"]),
            "dT_S": finite("shaft_torque_rate", meas["shaft_torque_rate"]),
            "dw_V": finite("vehicle_acceleration", meas["vehicle_acceleration"]) / r,
            "w_T": finite("turbine_speed", meas["turbine_speed"]),
            "w_CR": finite("w_CR", meas["w_CR"]),
            "w_V": finite("wheel_speed", meas["wheel_speed"])}


class ClosedLoopUpshifts(SampledController):
    """Closed-loop 1-2-3-4 upshifts: the driver of the open loop
    (OpenLoop's throttle profile, tip-out included), a shift map (upshift
    speed against throttle, :class:`hm440.params.ShiftMap`), the converter
    locked before the first shift (lock-up applied from lockup_fraction of
    the 1-2 speed, ramped), and each upshift under an
    :class:`UpshiftController` with the realizable engine's limits.  An
    upshift starts only once the converter has been locked settle_time;
    between shifts the surge damper retards the engine on a rising T_S."""

    def __init__(self, params: HM440, model_params: HM440 | None = None):
        self.params, self.model_params = params, model_params
        self.ol, self.map, self.cl = params.open_loop, params.shift_map, params.closed_loop
        self.r = params.driveline.tire_radius
        self.driver = OpenLoopController(params)
        self.gear = 1
        self.up: UpshiftController | None = None
        self.t_lockup: float | None = None  #: s, when the lock-up was applied
        #: the lock-up by slip control (ShiftMap.lockup_control "slip")
        self.lockup = (LockupSlipControl(params, model_params)
                       if self.map.lockup_control == "slip" else None)
        self.t_done: float | None = None
        #: s, since when the converter is locked and T_S's rate below settle_rate
        self.t_locked: float | None = None
        self.log: list = []  # (time, event, gear)
        self.warn: list = []
        self.note: list = []
        #: an upshift due but not plannable from the state (NoHandover): tried
        #: again at every decision, said once
        self.postponed = False

    def shift_speed(self, gear: int, throttle: float) -> float:
        """mph: the upshift from ``gear`` at ``throttle`` (the map)."""
        return map_speed(self.map, gear, throttle)

    def step(self, t: float, meas: dict, age: float = 0.0) -> dict:
        t = finite("time", t)
        v = finite("vehicle_speed_mph", meas["vehicle_speed_mph"])
        theta = self.driver.throttle(t)
        self.warn, self.note = [], []
        g = self.gear
        if self.t_lockup is None and (g > 1 or v >= self.map.lockup_fraction
                                      * self.shift_speed(1, theta)):
            self.t_lockup = t
            self.log.append((t, "lockup", g))
        settled = self._settled(t, meas)  # (tracked at every decision)
        fresh = self.up is None and g < 4 and v >= self.shift_speed(g, theta) and settled
        if fresh:
            self.up = UpshiftController(self.params, g, self.model_params)
            self.t_done = None
            self.log.append((t, "command", g))
        try:
            cmd_up = self._upshift(t, g, theta, meas, age) if self.up is not None else None
        except NoHandover as err:
            if not fresh:
                raise
            # not plannable now (T_S swinging through the handover, a surge):
            # the gear is kept and the shift tried again at the next decision
            self.up, cmd_up = None, None
            self.log.pop()
            if not self.postponed:
                self.note.append(f"t = {t:.4f} s: {g}-{g + 1} postponed: {err} now; tried "
                                 "again at every decision")
            self.postponed = True
        else:
            if fresh:
                self.postponed = False
        return self._commands(t, g, theta, cmd_up, meas)

    def _settled(self, t, meas) -> bool:
        """The converter locked and T_S's rate below settle_rate throughout
        the last settle_time."""
        calm = meas.get("locked_LU", False) and abs(
            finite("shaft_torque_rate", meas["shaft_torque_rate"])) <= self.map.settle_rate
        if not calm:
            self.t_locked = None
        elif self.t_locked is None:
            self.t_locked = t
        return self.t_locked is not None and t - self.t_locked >= self.map.settle_time - 1e-9

    def _upshift(self, t, g, theta, meas, age):
        """The running upshift's decision (None once it is over and the
        on-coming element has locked: the next gear is then engaged)."""
        on = self.up.model.on
        m = measurements(meas, self.r)
        m["slip"] = finite(f"slip_{on}", meas[f"slip_{on}"])
        m["throttle"] = theta
        lo = finite("torque_min", meas.get("torque_min", math.nan))
        hi = finite("torque_max", meas.get("torque_max", math.nan))
        if not hi > lo:
            raise ValueError("the closed-loop upshifts need the engine's torque limits "
                             "(connect the Engine FMU's torque_max and torque_min), got "
                             f"torque_min {lo!r}, torque_max {hi!r}")
        m["T_min"], m["T_max"] = lo, hi
        cmd_up = self.up.step(t, m, meas, age)
        self.warn += self.up.s.warn
        for _ in self.up.s.warn:
            self.log.append((t, "warning", g))
        if self.up.s.done:
            if self.t_done is None:
                self.t_done = t
                self.log.append((t, "end", g))
            # (once over, the gear is engaged when the on-coming element is
            # seen locked, or 0.2 s on; after a lost loop 0.2 s after its
            # pressure's ramp has reached line pressure)
            if meas.get(f"locked_{on}", False) or t - self.t_done > 0.2 + self._ramp_left():
                self.gear = g + 1
                self.log.append((t, "gear", g + 1))
                self.up, cmd_up = None, None
        return cmd_up

    def _ramp_left(self) -> float:
        """s, from the end of the running upshift to its on-coming pressure
        at line pressure (0 but after a lost loop, whose completion ramps)."""
        u = self.up
        if not u.s.fallback or u.ramp_rate <= 0.0:
            return 0.0
        return max(u.p_on_line - u.s.p_fb, 0.0) / u.ramp_rate

    def _commands(self, t, g, theta, cmd_up, meas) -> dict:
        """The pressures of the gear (or the shift), the lock-up's (slip
        control or ramp), and the engine torque: the upshift's, else the
        lock-up's and the surge damper's."""
        g_p = self.gear if self.up is None else g
        p = {n: 0.0 for n in ELEMENTS}
        for n in APPLIED[g_p]:
            p[n] = self.ol.p_line_C4 if n == "C4" else self.ol.p_line
        if self.t_lockup is not None and self.lockup is not None:
            p["LU"] = self.lockup.pressure(t, g_p, meas)
        elif self.t_lockup is not None:
            p["LU"] = self.cl.p_LU * min((t - self.t_lockup) / self.map.lockup_ramp, 1.0) \
                if self.map.lockup_ramp > 0 else self.cl.p_LU
        phase = NONE
        T_req, active = float(meas.get("torque_max", 0.0)), False
        if self.up is None and self.lockup is not None and self.t_lockup is not None:
            cut = self.lockup.torque_request(t, T_req, float(meas.get("torque_min", T_req)))
            if cut is not None:
                T_req, active = cut, True
        if self.up is None and meas.get("locked_LU", False) and self.map.surge_damping > 0.0:
            # the anti-jerk damper (ShiftMap.surge_damping): retard on a rising T_S
            dT_S = finite("shaft_torque_rate", meas["shaft_torque_rate"])
            lo = float(meas.get("torque_min", T_req))
            cut = self.map.surge_damping * max(dT_S, 0.0)
            if cut > 0.0 and T_req > lo:
                T_req, active = max(T_req - cut, lo), True
        out = {"T_SD": 0.0, "eps1": 0.0, "eps2": 0.0, "dw_tD": 0.0}
        if self.up is not None:
            md = self.up.model
            if md.shift == 2:
                p["C1"] = 0.0  # not applied in 3rd (Table 2.2.1); shares C3's constraint
            p[md.on] = (self.ol.p_line_C4 if md.on == "C4" else self.ol.p_line) \
                if cmd_up is None or cmd_up["p_on"] is None else cmd_up["p_on"]
            if cmd_up is not None:
                if cmd_up["p_off"] is not None:
                    p[md.off] = cmd_up["p_off"]
                phase = cmd_up["phase"]
                if cmd_up["T_eng"] is not None:
                    T_req, active = cmd_up["T_eng"], True
                out = {"T_SD": cmd_up["T_SD"], "eps1": cmd_up["e1"], "eps2": cmd_up["e2"],
                       "dw_tD": cmd_up["slip_D"]}
            elif self.up.s.done and md.off not in SPRAG:
                p[md.off] = 0.0
        return {"throttle": theta, "pressures": p, "shift_phase": phase,
                "gear_command": g, "torque_request": T_req, "torque_request_active": active,
                "brake_torque": self.driver.brake(t), **out}

    def brake(self, t: float) -> float:
        return self.driver.brake(t)

    def get_state(self) -> dict:
        return {"gear": self.gear, "t_lockup": self.t_lockup, "t_done": self.t_done,
                "t_locked": self.t_locked,
                "lockup": None if self.lockup is None else self.lockup.get_state(),
                "log": [list(e) for e in self.log], "warn": list(self.warn),
                "note": list(self.note), "postponed": self.postponed,
                "up": None if self.up is None else (self.up.model.shift,
                                                    asdict(self.up.s))}

    def set_state(self, st: dict):
        self.gear, self.t_lockup, self.t_done = st["gear"], st["t_lockup"], st["t_done"]
        self.t_locked = st["t_locked"]
        if self.lockup is not None:
            self.lockup.set_state(st["lockup"])
        self.log = [tuple(e) for e in st["log"]]
        self.warn = list(st.get("warn", ()))
        self.note = list(st.get("note", ()))
        self.postponed = st["postponed"]
        if st["up"] is None:
            self.up = None
        else:
            shift, s = st["up"]
            if self.up is None or self.up.model.shift != shift:
                self.up = UpshiftController(self.params, shift, self.model_params)
            u = UpshiftState(**copy.deepcopy(s))
            u.log = [tuple(e) for e in u.log]
            self.up.s = u
