"""The converter's lock-up by slip control (ours; the thesis locks the
converter before its shift and says no more).

A lock-up clutch applied by a pressure ramp closes on whatever slip rate the
ramp gives: the engine and pump inertia is stopped relative to the turbine in
one step, and its torque step rings in the undamped driveline of section 2.3
(a peak jerk above any controlled shift's).  Production controllers close
the lock-up on the measured converter slip instead; so does this one.

From the command the slip s = w_P - w_T (the LU element's slip) follows

    s_D(tau) = s_0 (1 - 10 x^3 + 15 x^4 - 6 x^5),   x = tau / D in [0, 1],

from its measured value s_0 to zero with zero rate and zero acceleration at
both ends (D = ``ShiftMap.lockup_slip_time``).  The engine's inertia torque
(I_E + I_P) ds/dt reaches the shaft multiplied by the gear; a slip
acceleration left at the lock (a cosine's ends at s_0 pi^2 / 2 D^2, 840
rad/s^2 for 43 rad/s over 0.5 s) is a kink of T_S, about 1000 N.m/s of
rate the locked driveline cannot follow, and rings.  The engine side of the
converter (engine and pump one inertia I_E + I_P: eq. 2.2.4.4 with the
lock-up torque) gives

    (I_E + I_P) (dw_T/dt + ds/dt) = T_E - T_P(w_P, w_T) - T_LU

so the lock-up torque that makes ds/dt = ds_D/dt - lambda e - (lambda^2 / 4)
int e dt, e = s - s_D (a critically damped error), is

    T_LU = T_E - T_P - (I_E + I_P) (dw_T/dt + ds_D/dt - lambda e - (lambda^2 / 4) int e dt),

with T_E the measured engine torque, T_P the converter's pump torque
(eq. 2.2.4.1 or 2.2.4.3, :mod:`hm440.physics.torque_converter`, the plant's
own curve), dw_T/dt = G_g dw_V/dt / R_D the turbine's acceleration in the
locked gear g from the measured vehicle acceleration, and lambda =
``ShiftMap.lockup_slip_gain``; the integral carries what the model gets wrong
(the clutch's friction 10 % off is 20 N.m the proportional term alone would
leave as a slip that never closes), and stops while the pressure is at 0 or
at p_LU.  The pressure is T_LU over the clutch's torque per pascal at the
measured slip (eq. 2.2.3.1).  Once the clutch has locked, the pressure goes
to ``closed_loop.p_LU`` (a locked clutch's torque does not depend on its
pressure while it holds).

The inertia torque the engine and pump give up as they slow to the
turbine's speed, -(I_E + I_P) ds_D/dt, would reach the shaft multiplied by
the gear (a hump of T_S, 120 N.m for 43 rad/s over 0.5 s, that rings in the
undamped driveline of section 2.3).  The engine's torque is lowered by just
that much while the slip closes (:meth:`torque_request`, spark retard within
the engine's torque_min): the turbine sees the engine's air-path torque
throughout.  Standard library only.
"""
from __future__ import annotations

from dataclasses import asdict, dataclass

from ..params import HM440
from ..physics import friction as fr
from ..physics import torque_converter as tc
from ..physics.checks import finite
from ..physics.gearbox import GEARS, GearboxSolver


@dataclass
class LockupState:
    t0: float | None = None  #: s, the lock-up command
    s0: float = 0.0  #: rad/s, the converter slip at the command
    t_lock: float | None = None  #: s, the first decision that saw the clutch locked
    t_last: float | None = None  #: s, the last decision
    int_e: float = 0.0  #: rad, the integral of the slip error s - s_D
    p_last: float = 0.0  #: Pa, the last pressure commanded


class LockupSlipControl:
    """The lock-up clutch's pressure from the measured converter slip."""

    def __init__(self, params: HM440, model_params: HM440 | None = None):
        mp = model_params or params
        self.converter, self.friction = mp.converter, mp.friction
        self.LU = mp.clutches.LU
        self.I = mp.inertias.I_E + mp.inertias.I_P
        self.R_D = mp.planetary.R_D
        self.r = mp.driveline.tire_radius
        solver = GearboxSolver(mp)
        self.G = {g: solver.gear_ratio(GEARS[g]) for g in (1, 2, 3, 4)}
        self.D = params.shift_map.lockup_slip_time
        self.lam = params.shift_map.lockup_slip_gain
        self.p_LU = params.closed_loop.p_LU
        self.s = LockupState()

    def desired_slip(self, t: float):
        """(s_D, ds_D/dt) at t."""
        s = self.s
        x = (t - s.t0) / self.D
        if x >= 1.0:
            return 0.0, 0.0
        return (s.s0 * (1.0 - x * x * x * (10.0 - 15.0 * x + 6.0 * x * x)),
                -s.s0 * 30.0 * x * x * (1.0 - x) * (1.0 - x) / self.D)

    def pressure(self, t: float, gear: int, meas: dict) -> float:
        """p_LU at t in gear ``gear`` for the measurements ``meas`` (slip_LU,
        turbine_speed, T_E, vehicle_acceleration, locked_LU)."""
        s = self.s
        slip = finite("slip_LU", meas["slip_LU"])
        if s.t0 is None:
            s.t0, s.s0 = t, slip
        if s.t_lock is None and meas.get("locked_LU", False):
            s.t_lock = t
        if s.t_lock is not None:
            return self.p_LU
        w_T = finite("turbine_speed", meas["turbine_speed"])
        T_E = finite("T_E", meas["T_E"])
        dw_V = finite("vehicle_acceleration", meas["vehicle_acceleration"]) / self.r
        s_D, ds_D = self.desired_slip(t)
        sign = 1.0 if s.s0 >= 0.0 else -1.0  # the slip's sign: the clutch's torque opposes it
        if sign * slip < 0.5 * sign * s_D and s.p_last == 0.0:
            # the slip fell below half the plan by itself, the clutch not yet
            # applied (a tip-out: the engine's torque gone, the converter
            # nearly coupled): the plan restarts from the slip as it is,
            # rather than hold the clutch open to raise it
            s.t0, s.s0, s.int_e = t, slip, 0.0
            sign = 1.0 if slip >= 0.0 else -1.0
            s_D, ds_D = self.desired_slip(t)
        e = slip - s_D
        h = 0.0 if s.t_last is None else t - s.t_last
        s.t_last = t
        T_P = tc.torques(self.converter, w_T + slip, w_T)[0]
        dw_T = self.G[gear] * dw_V / self.R_D
        g = fr.geometry_factor(self.LU, fr.mu(slip, self.friction))

        def p_of(int_e):
            T_LU = T_E - T_P - self.I * (dw_T + ds_D - self.lam * e
                                         - 0.25 * self.lam * self.lam * int_e)
            return sign * T_LU / g

        p = p_of(s.int_e + e * h)
        if 0.0 < p < self.p_LU:  # (anti-windup: no integration while saturated)
            s.int_e += e * h
        else:
            p = p_of(s.int_e)
        s.p_last = min(max(p, 0.0), self.p_LU)
        return s.p_last

    def torque_request(self, t: float, T_max: float, T_min: float):
        """The engine torque while the slip closes: the air-path torque
        ``T_max`` less the inertia torque the engine and pump give up, (I_E +
        I_P) |ds_D/dt|, not below ``T_min``; None before the command, once
        locked and after the trajectory (the engine's own torque)."""
        s = self.s
        if s.t0 is None or s.t_lock is not None:
            return None
        ds_D = self.desired_slip(t)[1]
        if ds_D == 0.0:
            return None
        # (an engine slower than its turbine takes inertia torque up instead:
        # that would need more than its air-path torque, so it is left alone)
        return max(T_max + self.I * min(ds_D, 0.0), T_min)

    def get_state(self) -> dict:
        return asdict(self.s)

    def set_state(self, st: dict):
        self.s = LockupState(**st)
