"""The Driveline FMU's model."""
from __future__ import annotations

import math

from ..params import DEFAULT, HM440, MPH
from ..physics.checks import finite, nonnegative
from ..physics.driveline import DrivelinePhysics
from .base import Hybrid
from .outputs import vehicle_outputs


class DrivelineModel(Hybrid):
    """The vehicle side of the output shaft: vehicle inertia I_V = m r^2 and
    road load (eqs. 2.3.1, 2.3.2, 2.3.4), driven by the shaft torque T_S (an
    input, ramped over a step with its rate dT_S when one is given, held when
    it is 0).  State: w_V, the road-load work W_L and the work received
    through the shaft, int T_S w_V dt."""

    speed_slots = (0,)

    def __init__(self, params: HM440 = DEFAULT, w_V0: float = 0.0, t0: float = 0.0):
        self.params = params
        self.phys = DrivelinePhysics(params.driveline)
        self.t = finite("start time", t0)
        self.x = [finite("initial wheel speed", w_V0), 0.0, 0.0]
        self.T_S = 0.0
        self.dT_S = 0.0
        self.brake = 0.0
        self.t_in = self.t
        self.mode = False  # stuck at rest
        self.direction = 1.0  # sign of motion, frozen per step (select_mode)
        self.events = []

    def set_inputs(self, T_S=None, dT_S=None, brake=None):
        if T_S is not None:
            self.T_S = finite("shaft torque", T_S)
        if dT_S is not None:
            self.dT_S = finite("shaft torque rate", dT_S)
        if brake is not None:
            self.brake = nonnegative("brake torque", brake)
        self.t_in = self.t  # the inputs apply from now

    def shaft_torque(self, t) -> float:
        return self.T_S + self.dT_S * (t - self.t_in)

    def initialize(self):
        self.t_in = self.t
        self.mode = self.select_mode(self.t, self.x, self.mode)

    def derivatives(self, t, x, mode):
        T_S = self.shaft_torque(t)
        dw, T_L = self.phys.vehicle_derivatives(T_S, x[0], mode, self.direction, self.brake)
        return [dw, T_L * x[0], T_S * x[0]]

    def select_mode(self, t, x, mode):
        T_S = self.shaft_torque(t)
        self.direction = math.copysign(1.0, x[0] if x[0] != 0.0 else T_S)
        return self.phys.is_stuck(x[0], T_S, self.brake)

    def guards(self, t, x, mode):
        if mode:
            return {}
        return {"w_V": self.phys.stop_guard(x[0], self.shaft_torque(t))}

    def guard_values(self, t, x, mode, keys):
        return {"w_V": x[0]}

    def on_event(self, t, x, mode, keys):
        x = list(x)
        x[0] = 0.0  # the car comes to rest; static road load from here on
        return x, self.phys.is_stuck(0.0, self.shaft_torque(t), self.brake)

    def state_outputs(self) -> dict:
        """wheel_speed, vehicle_speed, vehicle_speed_mph, load_work and
        shaft_work now: the state's, as :meth:`outputs` gives them (no
        evaluation of the rest)."""
        w_V, r = self.x[0], self.params.driveline.tire_radius
        return {"wheel_speed": w_V, "vehicle_speed": w_V * r, "vehicle_speed_mph": w_V * r / MPH,
                "load_work": self.x[1], "shaft_work": self.x[2]}

    def outputs(self) -> dict:
        """Outputs for the shaft torque given now (vehicle_acceleration and,
        at rest, load_torque depend on it)."""
        w_V, T_S = self.x[0], self.shaft_torque(self.t)
        stuck = self.phys.is_stuck(w_V, T_S, self.brake)  # the mode the next step starts in
        dw, T_L = self.phys.vehicle_derivatives(T_S, w_V, stuck, brake=self.brake)
        out = vehicle_outputs(w_V, dw, T_L, self.params.driveline.tire_radius)
        out.update(wheel_acceleration=dw, load_work=self.x[1], shaft_work=self.x[2])
        return out

    def get_state(self) -> dict:
        return {"t": self.t, "x": list(self.x), "stuck": self.mode,
                "inputs": [self.T_S, self.dT_S, self.t_in, self.brake]}

    def set_state(self, s: dict):
        self.t, self.x, self.mode = s["t"], list(s["x"]), s["stuck"]
        self.T_S, self.dT_S, self.t_in, self.brake = s["inputs"]
