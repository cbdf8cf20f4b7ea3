"""The engine-limited variant of the chapter-4 1-2 shift (ours, after the
thesis's section 4.4; closed_loop.trajectory = "engine_limited"): the engine
gives its air-path torque in the torque phase, C2 carries the shaft-torque
loop, and both phases are planned by the upshift planner for shift 1.
:class:`hm440.control.sliding_mode.ClosedLoop12Controller` mixes this in.
Standard library only."""
from __future__ import annotations

from ..physics.checks import finite
from .upshift import UpshiftState


class EngineLimited12:
    """Uses the controller's ``s``, ``model``, ``R_D``, ``planner``,
    ``throttle``, ``_torque_loop`` and ``_warn``."""

    def _first_gear_limited(self, t, m):
        """Engine-limited torque phase (ours, after thesis 4.4): the engine
        cannot raise its torque, so it gives its air-path torque (torque_max)
        and C2 is the actuator of the T_S loop: eq. 4.1.1.14 solved for T_C2,
        T_C2 = (a_E T_eng - a_S R_D T_S - (G_1/R_D) v) / a_C2, at least 0."""
        md = self.model
        T_eng = m["T_max"]
        v, T_SD, e1 = self._torque_loop(t, m)
        T_C2 = (md.a_E * T_eng - md.a_S * self.R_D * m["T_S"] - md.G_1 / self.R_D * v) / md.a_C2
        return T_eng, max(T_C2, 0.0), T_SD, e1

    def _plan_torque_phase(self, t, m):
        """The engine-limited torque phase planned at t0 by the upshift
        planner for shift 1 (:meth:`UpshiftController._plan_torque_phase`:
        the handover where C1's reaction reaches zero, a quintic to just
        beyond it)."""
        p = self.planner
        p.s = UpshiftState(t0=t)
        p._plan_torque_phase(dict(m, throttle=self.throttle))
        self.s.update(plan_tp=p.s.plan_tp, D_tp=p.s.D_tp, T_C2_h=p.s.T_on_h, T_S_h=p.s.T_S_h)

    def _plan_inertia(self, t, m, dw_t1, ddw_t1):
        """The engine-limited inertia phase planned at t1 by the upshift
        planner for shift 1 (:meth:`UpshiftController._plan_inertia`).
        Returns (D, phi, Delta, A)."""
        s, p = self.s, self.planner
        p.s = UpshiftState(t0=s.t0, plan_tp=list(s.plan_tp), D_tp=s.D_tp)
        p._plan_inertia(t, dict(m, throttle=self.throttle), dw_t1, ddw_t1)
        q = p.s
        for msg in q.warn:
            self._warn(t, msg.split(": ", 1)[1])
        s.update(plan=q.plan, D=q.D, dw_t1=q.x1, T_S1=q.T_S1, T_S_end=q.T_S_end,
                 dT_S_end=q.dT_S_end, T_E_after=q.T_E_after)
        return q.D, q.phi, q.delta, q.A

    @staticmethod
    def _limits(meas: dict, m: dict):
        """The engine's limits (its torque_min, torque_max outputs) into m;
        the engine-limited trajectory cannot plan without them."""
        hint = ("(connect the Engine FMU's torque_max and torque_min to the controller's "
                "inputs)")
        if "torque_max" not in meas or "torque_min" not in meas:
            raise ValueError(f"the engine-limited trajectory needs the engine's torque limits "
                             f"{hint}")
        lo, hi = finite("torque_min", meas["torque_min"]), finite("torque_max", meas["torque_max"])
        if not hi > lo:
            raise ValueError(
                f"the engine-limited trajectory needs the engine's torque limits with "
                f"torque_max > torque_min {hint}, got torque_min {lo!r}, torque_max {hi!r}")
        m["T_min"], m["T_max"] = lo, hi
