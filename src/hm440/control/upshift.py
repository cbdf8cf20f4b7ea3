"""Engine-limited sliding-mode control of every upshift (ours,
the structure of thesis chapter 4 and the engine-limited trajectory of
thesis 4.4 carried from the 1-2 shift to the 2-3 and 3-4 shifts).

The converter is locked (section 4.1).  Shift g -> g+1 (on-coming element
``on``, off-going ``off``, :data:`hm440.physics.gearbox.UPSHIFTS`):

* torque phase, gear g's elements locked and ``on`` slipping: the engine
  gives its air-path torque (it cannot raise it) and the on-coming torque
  T_on shapes T_S (the carrier equation solved for T_on, as eq. 4.1.1.14 for
  T_eng); it ends when the off-going element's reaction, predicted by the
  solver for the commands, reaches zero (a sprag overruns; the 2-3 shift's
  1-2 band has none: it is vented then, the moment its torque is zero, so
  neither a flare (released early) nor a tie-up (held late));
* inertia phase, the off-going element released: T_eng and T_on together
  keep T_S on T_SD and the on-coming slip on its plan (a 2x2 solve of the
  carrier and slip equations; for the 1-2 shift it is eqs. 4.1.2.3 and
  4.1.2.12): a quintic that starts as the cosine of eq. 4.2.4 and ends at
  rest with zero acceleration, or the cosine itself
  (closed_loop.upshift_slip); the duration is the shortest that keeps the
  planned engine torque within the engine's limits (spark retard alone
  pulls the engine down); T_S ends at the quasi-static torque of gear g+1
  under the engine's torque there, re-aimed at every decision at what the
  air path gives.

Every coefficient is a sensitivity of the gearbox solver for the locked sets
involved (never typed in).  The T_S trajectories and the phase plan are those
of :class:`hm440.control.sliding_mode.ClosedLoop12Controller`'s engine-limited
mode, written for any shift.  Standard library only.
"""
from __future__ import annotations

import math

from ..params import HM440
from ..physics import friction as fr
from ..physics.driveline import DrivelinePhysics
from ..physics.elements import SPRAG
from ..physics.engine import EnginePhysics
from ..physics.gearbox import GearboxSolver
from .plant_model import UpshiftModel, quasi_static_T_S, upshift_model
from .schedule import INERTIA_PHASE, NONE, TORQUE_PHASE
from .trajectory import (SlidingModeLaws, limited_T_SD, quintic, sat, slip_progress,
                         solve_phase)
from .upshift_state import UpshiftState


class NoHandover(ValueError):
    """No on-coming torque hands the engine's torque over from the off-going
    element now (the quasi-static reaction already of the other sign, or of
    it at any torque): the shift cannot be planned from this state."""


def _rate(c, T_eng, T_on, RT_S):
    return c[0] * T_eng + c[1] * T_on + c[2] * RT_S


class UpshiftController(SlidingModeLaws):
    """The engine-limited sliding-mode controller of one upshift.
    :meth:`step` takes the measurements at t (the Controller FMU's inputs:
    shaft_torque, shaft_torque_rate, vehicle_acceleration, turbine_speed,
    w_CR, wheel_speed, slip_X, T_X, locked_X, torque_max, torque_min) and
    returns the engine torque request (None: the engine's air path) and the
    on-coming and off-going pressures, or None for those once the shift is
    over."""

    def __init__(self, params: HM440, shift: int, model_params: HM440 | None = None,
                 slip: str | None = None):
        """``slip``: the on-coming slip's plan, "quintic" or "cosine"
        (default closed_loop.upshift_slip; the chapter-4 1-2 controller's
        planner asks for eq. 4.2.4's cosine)."""
        mp = model_params or params
        self.cl = params.closed_loop
        self.p_line = params.open_loop.p_line
        self.solver = GearboxSolver(mp)
        self.model = upshift_model(mp, shift, self.solver)
        self.R_D = mp.planetary.R_D
        self.k = mp.driveline.k
        self.c = mp.driveline.c
        self.r = mp.driveline.tire_radius
        self.elem = getattr(mp.clutches, self.model.on)
        self.limit_label = f"{shift}-{shift + 1}: "
        self.friction = mp.friction
        self.road = DrivelinePhysics(mp.driveline)
        self.I_V = self.road.I_V
        self.engine = EnginePhysics(mp.engine)
        self.retard_fraction = mp.engine.retard_min_fraction
        self.quintic_slip = (slip or params.closed_loop.upshift_slip) == "quintic"
        ol = params.open_loop
        self.p_on_line = ol.p_line_C4 if self.model.on == "C4" else ol.p_line
        self.ramp_rate = (ol.profile_12, ol.profile_23, ol.profile_34)[shift - 1].rate
        self.s = UpshiftState()

    # -- quasi-static shaft torques ------------------------------------------
    def _T_S_qs(self, c, T_eng, T_on, T_L):  # (plant_model.quasi_static_T_S of this car)
        return quasi_static_T_S(c, T_eng, T_on, T_L, self.R_D, self.I_V)

    def _reaction(self, T_eng, T_on, T_S):
        """The off-going element's reaction in gear g for these torques."""
        md = self.model
        Q = self.solver.generalized_forces(T_eng, 0.0, 0.0, T_S, {md.on: md.sign * T_on})
        _, rt = self.solver.solve(md.tp_locked, Q)
        return rt[md.off]

    # -- the plans -------------------------------------------------------------
    def _plan_torque_phase(self, m):
        """The torque phase planned at t0 (ours, after thesis 4.4; the 1-2
        controller's engine-limited mode plans with it too): the engine cannot
        raise its torque, so T_S falls to the next gear's level while the
        on-coming element takes the load over.  The handover is where the
        off-going element's reaction reaches zero with T_S quasi-static (R_D
        dw_CR = dw_V) under the engine's air-path torque at t0: T_on* by
        bisection on the solver's reaction, T_S* its T_S.  T_SD is a quintic
        from T_S's value and slope at t0 (curvature 0) to T_S* less
        handover_overshoot of the fall, with a tenth of the mean slope and
        zero curvature, over T_on* / T_C2_rate (the thesis's ramp time to the
        same torque; at least min_torque_phase): the fall crosses the
        handover, and T_on rises without a corner."""
        s, cl, md = self.s, self.cl, self.model
        T_e = m["T_max"]
        T_L = self.road.load_magnitude(m["w_V"])

        def holds(T_on):
            return self._reaction(T_e, T_on, self._T_S_qs(md.tp_CR, T_e, T_on, T_L)) * s.sign0 > 0.0

        lo, hi = 0.0, 50.0 * max(abs(T_e), 1.0)
        if not holds(lo) or holds(hi):
            raise NoHandover(f"no {md.on} torque hands the engine's {T_e:.1f} N.m over from "
                             f"{md.off}")
        for _ in range(60):
            mid = 0.5 * (lo + hi)
            if holds(mid):
                lo = mid
            else:
                hi = mid
        T_on_h = 0.5 * (lo + hi)
        T_S_h = self._T_S_qs(md.tp_CR, T_e, T_on_h, T_L)
        D = max(T_on_h / cl.T_C2_rate, cl.min_torque_phase)
        target = T_S_h - cl.handover_overshoot * (m["T_S"] - T_S_h)
        s.plan_tp = quintic(m["T_S"], m["dT_S"], 0.0, target,
                            -0.1 * (m["T_S"] - target) / D, 0.0, D)
        s.D_tp, s.T_on_h, s.T_S_h = D, T_on_h, T_S_h

    def desired_T_S(self, t):
        """(T_SD, dT_SD/dt, d2T_SD/dt2): :func:`limited_T_SD`."""
        return limited_T_SD(self.s, t)

    def desired_slip(self, t):
        """(slip_D, d/dt) for the on-coming slip (signed): the quintic plan,
        or eq. 4.2.4's cosine."""
        s, sg = self.s, self.model.sign
        if s.slip_plan:
            g, dg, _ = slip_progress(s, t - s.t1)
            return sg * s.x1 * (1.0 - g), -sg * s.x1 * dg
        theta = math.pi * (t - s.t1) / s.delta + s.phi
        if theta >= math.pi:
            return 0.0, 0.0
        return (sg * 0.5 * s.A * (1 + math.cos(theta)),
                -sg * 0.5 * s.A * math.sin(theta) * math.pi / s.delta)

    def _slip_plan_over(self, t) -> bool:
        """The slip's plan has reached zero at t."""
        s = self.s
        if s.slip_plan:
            return t - s.t1 >= s.D
        return math.pi * (t - s.t1) / s.delta + s.phi >= math.pi

    def _inertia_torques(self, T_SD, v, dslip, T_S):
        """(T_eng, T_on) that give R_D dw_CR = v and d slip/dt = dslip at T_S
        (the inertia phase's two equations)."""
        md, R = self.model, self.R_D
        a, b, c = md.ip_CR
        d, e, f = md.ip_slip
        r1 = v / R - c * R * T_S
        r2 = dslip - f * R * T_S
        det = a * e - b * d
        return (r1 * e - b * r2) / det, (a * r2 - d * r1) / det

    def _plan_inertia(self, t, m, x1, dx1):
        """The inertia phase planned at t1 (ours, after thesis 4.4): T_SD from
        the torque phase's T_SD at t1 (value and slope: a tracking error stays
        an error for the feedback) to T_S_end, the quasi-static T_S of gear
        g+1 under the engine torque after the shift, with the slope that
        torque's change with engine speed gives, in step with the slip
        removed (:func:`limited_T_SD`); the slip's cosine of eq. 4.2.4 over
        the duration D, its phase matching the slip's rate x1' at t1.  D is
        the shortest from shift_time up (10 ms steps, at most max_shift_time)
        whose planned engine torque (the inertia phase's 2x2 solve with
        errors zero) stays below the air path's torque at the planned speed
        and retard_margin of the retard range above the floor there: spark
        retard alone pulls the engine down.  The air path's torque along the
        plan is torque_max at t1 moved along the steady-state map
        (:meth:`EnginePhysics.steady_torque` at the driver's throttle); the
        car's speed is integrated along the plan."""
        md, R, s, cl = self.model, self.R_D, self.s, self.cl
        # the plan continues the torque phase's T_SD (value and slope): a
        # tracking error at t1 stays an error for the feedback, not a new plan
        T1, dT1, _ = self.desired_T_S(t)
        s.t1 = t
        w_V1 = m["w_V"]
        T_L1 = self.road.load_magnitude(w_V1)
        T_map1 = self.engine.steady_torque(m["throttle"], m["w_T"])
        f = self.retard_fraction
        margin = cl.retard_margin * (m["T_max"] - m["T_min"])

        def ceiling(N):
            return m["T_max"] + self.engine.steady_torque(m["throttle"], N) - T_map1

        D = cl.shift_time
        while True:
            phi, delta, A = solve_phase(x1, dx1, D, clip=True)
            if self.quintic_slip:  # eq. 4.2.4's start (slip, rate, acceleration), to rest
                k = math.pi / delta
                s.slip_plan = quintic(x1, -0.5 * A * math.sin(phi) * k,
                                      -0.5 * A * math.cos(phi) * k * k, 0.0, 0.0, 0.0, D)
            s.x1, s.D, s.phi, s.delta, s.A = x1, D, phi, delta, A
            T_S_end = m["T_S"]
            for _ in range(3):
                w_V_end = w_V1 + D * (0.5 * (m["T_S"] + T_S_end) - T_L1) / self.I_V
                T_E_after = ceiling(md.G_to * w_V_end / R)
                T_L_end = self.road.load_magnitude(w_V_end)
                T_S_end = self._T_S_qs(md.next_CR, T_E_after, 0.0, T_L_end)
            N_end = md.G_to * w_V_end / R
            dN = md.G_to * (T_S_end - T_L_end) / (self.I_V * R)
            dTdN = 0.5 * (ceiling(N_end + 1.0) - ceiling(N_end - 1.0))
            dT_S_end = (self._T_S_qs(md.next_CR, dTdN * dN, 0.0, 0.0)
                        - self._T_S_qs(md.next_CR, 0.0, 0.0, 0.0))
            dS = T_S_end - T1
            g0, g1 = slip_progress(s, 0.0), slip_progress(s, D)
            s.plan = quintic(0.0, dT1 - dS * g0[1], -dS * g0[2],
                             0.0, dT_S_end - dS * g1[1], -dS * g1[2], D)
            s.T_S1, s.T_S_end, s.dT_S_end = T1, T_S_end, dT_S_end
            low = high = -math.inf
            w_V, T_prev = w_V1, T1
            for i in range(41):
                tau = D * i / 40
                T_SD, _, d2 = self.desired_T_S(t + tau)
                if i:
                    w_V += (0.5 * (T_SD + T_prev) - T_L1) * D / 40 / self.I_V
                T_prev = T_SD
                v = (T_SD - T_L1) / self.I_V + d2 / self.k
                slip_D, dslip_D = self.desired_slip(t + tau)
                T_eng, _ = self._inertia_torques(T_SD, v, dslip_D, T_SD)
                hi = ceiling(md.G_to * w_V / R + md.kappa * slip_D)
                lo = m["T_min"] + f * (hi - m["T_max"]) + margin
                low, high = max(low, lo - T_eng), max(high, T_eng - hi)
            if (low <= 0.0 and high <= 1.0) or D >= cl.max_shift_time:
                break
            D = min(D + 0.01, cl.max_shift_time)
        if low > 0.0 or high > 1.0:
            self._warn(t, f"{md.shift}-{md.shift + 1}: no inertia phase up to max_shift_time "
                          f"keeps the planned engine torque within the engine's limits "
                          f"({low:.1f} N.m below, {high:.1f} N.m above): cut at the limits")
        s.T_E_after, s.N_end, s.T_L_end = T_E_after, N_end, T_L_end

    def _aim_end(self, m):
        """T_S's end re-aimed at each decision of the inertia phase (ours): the
        engine torque after the shift, T_E_after, is the air path's torque
        now (torque_max, measured) moved along the steady-state map from the
        engine speed now to the plan's end speed, and T_S_end the quasi-static
        T_S of gear g+1 under it.  Planned at t1 from the map alone it missed
        the air path's torque at the end by 0.2-0.4 N.m (T_S by 0.5-1.3 N.m):
        a swing of T_S when the shift ends."""
        s, md = self.s, self.model
        N_now = m["w_T"]  # (the converter locked: the engine speed)
        s.T_E_after = (m["T_max"] + self.engine.steady_torque(m["throttle"], s.N_end)
                       - self.engine.steady_torque(m["throttle"], N_now))
        s.T_S_end = self._T_S_qs(md.next_CR, s.T_E_after, 0.0, s.T_L_end)

    # -- the laws ------------------------------------------------------------------
    def _update_friction_estimate(self, meas, slip):
        """mu_plant / mu_model from the on-coming's measured torque under the
        last pressure (as ClosedLoop12Controller's), only while it slips."""
        s, md = self.s, self.model
        T_meas = meas.get(f"T_{md.on}")
        p_prev = s.hist_p[-1] if s.hist_p else 0.0
        if (T_meas is None or p_prev <= 1e4 or abs(slip) < 1.0
                or meas.get(f"locked_{md.on}", False) or self.cl.mu_adaptation <= 0.0):
            return
        T_model = p_prev * fr.geometry_factor(self.elem, fr.mu(slip, self.friction))
        T_abs = abs(float(T_meas))
        if T_model > 1.0 and T_abs > 0.0:
            ratio = min(max(T_abs / T_model, 0.5), 2.0)
            s.mu_ratio += self.cl.mu_adaptation * (ratio - s.mu_ratio)

    def _predict(self, m: dict, meas: dict, age: float) -> dict:
        """The measurements, ``age`` seconds old (a Jacobi master's step),
        carried forward to now with the model of the phase: the engine
        torque the transmission measured (T_E), the on-coming torque last
        commanded (second order in age for T_S)."""
        s, md, R = self.s, self.model, self.R_D
        if age <= 0.0 or s.phase not in (TORQUE_PHASE, INERTIA_PHASE):
            return m
        T_e = float(meas.get("T_E", s.T_eng))
        cCR, cslip = (md.tp_CR, md.tp_slip) if s.phase == TORQUE_PHASE else (md.ip_CR, md.ip_slip)
        dw_CR = _rate(cCR, T_e, s.T_on, R * m["T_S"])
        dslip = _rate(cslip, T_e, s.T_on, R * m["T_S"])
        p = dict(m)
        p["T_S"], p["dT_S"] = self._shaft_ahead(m, age, dw_CR)
        p["w_CR"] = m["w_CR"] + age * dw_CR
        p["slip"] = m["slip"] + age * dslip
        p["w_T"] = (md.G_from * p["w_CR"] if s.phase == TORQUE_PHASE
                    else md.G_to * p["w_CR"] + md.kappa * p["slip"])
        p["w_V"] = m["w_V"] + age * m["dw_V"]
        return p

    def _watch_loop(self, t, e1, T_S, age):
        """Poor tracking said once a shift; a lost loop given up, one warning:
        the shift completed open loop (:meth:`_completion_pressure`), a band
        off-going vented, the engine giving the driver's torque."""
        self._check_tracking(t, e1, T_S, age)
        if not self._loop_lost(e1, T_S):
            return
        self._warn(t, self.limit_label + self._lost_message(e1, T_S, age)
                   + f"; the shift is completed open loop ({self.model.on} ramped to line "
                     "pressure, the engine torque the driver's)")
        self.s.phase, self.s.done = NONE, True
        self._fall_back(t)

    def step(self, t: float, m: dict, meas: dict, age: float = 0.0) -> dict:
        """Decide at t.  ``m``: the measurements as the sliding-mode 1-2
        controller parses them (T_S, dT_S, dw_V, w_T, w_CR, w_V, T_max, T_min,
        throttle) plus slip (the on-coming's).  Returns {"T_eng": request or
        None (air path), "p_on": pressure or None (line), "p_off": pressure or
        None (as in gear g), "phase", "T_SD", "e1", "e2", "slip_D"}."""
        s, md = self.s, self.model
        s.warn = []
        if s.t_last is not None:
            s.h = t - s.t_last
            if s.phase == INERTIA_PHASE:
                s.int_e2 += s.e2_last * (t - s.t_last)
        self._update_friction_estimate(meas, m["slip"])
        self._seen_locked(bool(meas.get(f"locked_{md.on}", False)))
        m = self._predict(m, meas, age)
        slip = m["slip"]
        if s.phase == NONE and not s.done:
            s.phase, s.t0 = TORQUE_PHASE, t
            T_off = float(meas.get(f"T_{md.off}", 0.0))
            s.sign0 = SPRAG.get(md.off) or (1.0 if T_off >= 0.0 else -1.0)
            self._plan_torque_phase(m)
            s.log.append((t, "command"))
        T_eng, T_on, e2, slip_D, dslip_D = None, None, 0.0, 0.0, 0.0
        T_SD, e1 = m["T_S"], 0.0
        p_off = None
        if s.phase == TORQUE_PHASE:
            v, T_SD, e1 = self._torque_loop(t, m)
            T_e = m["T_max"]
            a, b, c = md.tp_CR
            T_on = max((v / self.R_D - a * T_e - c * self.R_D * m["T_S"]) / b, 0.0)
            released = t > s.t0 and not meas.get(f"locked_{md.off}", True)
            if self._reaction(T_e, T_on, m["T_S"]) * s.sign0 <= 0.0 or released:
                dslip = _rate(md.tp_slip, T_e, T_on, self.R_D * m["T_S"])
                x1 = md.sign * slip
                if x1 <= 0.0:
                    self._warn(t, f"{md.on} already synchronous at the handover: locked")
                    s.phase, s.done, s.t1 = NONE, True, t
                    s.log += [(t, "torque_phase_end"), (t, "end")]
                else:
                    self._plan_inertia(t, m, x1, md.sign * dslip)
                    s.phase, s.int_e2 = INERTIA_PHASE, 0.0
                    s.log.append((t, "torque_phase_end"))
        if s.phase == INERTIA_PHASE:
            # over at the trajectory's end, or where the on-coming element is
            # measured locked before it (sampled, its slip reaches zero a few
            # steps early; the law would go on driving the locked gear)
            if self._slip_plan_over(t) or meas.get(f"locked_{md.on}", False):
                s.phase, s.done = NONE, True
                s.log.append((t, "end"))
            else:
                self._aim_end(m)
                v, T_SD, e1 = self._torque_loop(t, m)
                slip_D, dslip_D = self.desired_slip(t)
                e2 = slip - slip_D
                S2 = e2 + self.cl.lambda2 * s.int_e2
                u2 = dslip_D - self.cl.lambda2 * e2 - self.cl.eta2 * sat(S2, self.cl.phi2)
                T_eng, T_on = self._inertia_torques(T_SD, v, u2, m["T_S"])
                T_on = max(T_on, 0.0)
                T_eng = self._cut_to_limits(t, T_eng, m)
            # a band without a sprag is vented the moment its torque is zero (no
            # tie-up, no flare); a sprag's clutch stays applied, overrunning
            p_off = None if md.off in SPRAG else 0.0
        if s.phase in (TORQUE_PHASE, INERTIA_PHASE):
            self._watch_loop(t, e1, m["T_S"], age)
        if s.phase == NONE:
            T_eng, T_on = None, None
            p_off = None if (md.off in SPRAG or not s.done) else 0.0
        p_on = self._completion_pressure(t) if s.fallback else None
        if T_on is not None:
            p_on = self._pressure(T_on, slip, dslip_D)
            s.T_on = T_on
        if T_eng is not None:
            s.T_eng = T_eng
        s.hist_p = (s.hist_p + [p_on if p_on is not None else self.p_line])[-4:]
        s.t_last, s.e2_last = t, e2
        return {"T_eng": T_eng, "p_on": p_on, "p_off": p_off, "phase": s.phase,
                "T_SD": T_SD, "e1": e1, "e2": e2, "slip_D": slip_D}


__all__ = ["NoHandover", "UpshiftController", "UpshiftModel", "UpshiftState", "upshift_model"]
