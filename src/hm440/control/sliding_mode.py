"""Sliding-mode control of the 1-2 upshift (thesis chapter 4).

The converter is locked through the shift (section 4.1): engine, pump and
turbine are one inertia and the engine torque is a control input (the
engine delivers ``torque_request``).  The model coefficients are those of
:func:`hm440.control.plant_model.shift_model_12`, i.e. of the plant's own
gearbox solver.

Torque phase (4.1.1): T_C2 ramps at 1000 N.m/s; the engine torque of eq.
4.1.1.14 makes T_S follow T_SD with d2T_SD/dt2 = 278.5 and T_SD, dT_SD/dt
continuous at t0 (4.2.1-3).  It ends when the C1 sprag's reaction torque,
predicted by the solver for the commands about to be applied, reaches zero.

Inertia phase (4.1.2): T_C2 from eq. 4.1.2.3 keeps T_S on T_SD of 4.2.5-7;
the engine torque of eq. 4.1.2.12 makes dw_t = w_T - G2 w_CR follow dw_tD of
4.2.4, whose phase phi and period Delta are solved at t1 from 4.1.2.13-19
and the 0.3 s shift time.  At t_f = t1 + 0.3 s the engine torque is held and
C2 goes to line pressure (it locks); the shift is over.  The torque held is
the one at which 2nd gear holds the shaft's twist rate at the measured T_S
(:func:`~hm440.control.plant_model.holding_torque`, ours): where the
continuous law ends, so the undamped driveline is left still.

Garbled equations, as implemented (derivations in docs/modelling.md):
* 4.1.1.8: Sat(S) = S/phi for |S| < phi, else Sgn(S) (|S| missing in print);
* 4.2.4: the amplitude A with (A/2)(1 + cos phi) = dw_t(t1) (4.1.2.13; the
  print shows dw_t(t1)/2, which satisfies 4.1.2.13 only for phi = 0);
* 4.2.5: T = -2 dT_S(t1) / d2T_S(t1), the time in which d2T_SD falls
  linearly to zero and brings dT_SD to zero (the print's 2 dT_S/T_S has the
  dimension 1/s and the wrong sign).

Standard library only.
"""
from __future__ import annotations

import copy
import math
from dataclasses import asdict

from ..params import HM440
from ..physics import friction as fr
from ..physics.checks import finite
from ..physics.driveline import DrivelinePhysics
from ..physics.elements import ELEMENTS
from ..physics.gearbox import GearboxSolver
from .delay_compensation import DelayCompensation
from .observer import ShaftTorqueObserver, SpeedPickup
from .plant_model import FIRST_LOCKED, holding_torque, shift_model_12
from .schedule import INERTIA_PHASE, NONE, TORQUE_PHASE, SampledController
from .trajectory import PhaseError, SlidingModeLaws, limited_T_SD, sat, solve_phase
from .engine_limited_12 import EngineLimited12
from .sliding_mode_state import SlidingModeState
from .upshift import UpshiftController




class ClosedLoop12Controller(DelayCompensation, EngineLimited12, SlidingModeLaws,
                             SampledController):
    """The chapter-4 controller, sampled: :meth:`step` takes the measurements
    at t and returns the commands held over the next step."""

    def __init__(self, params: HM440, model_params: HM440 | None = None):
        mp = model_params or params
        self.cl = params.closed_loop
        self.p_line = self.p_on_line = params.open_loop.p_line
        self.ramp_rate = params.open_loop.profile_12.rate
        self.solver = GearboxSolver(mp)
        self.model = shift_model_12(mp, self.solver)
        self.R_D = mp.planetary.R_D
        self.k = mp.driveline.k
        self.c = mp.driveline.c
        self.r = mp.driveline.tire_radius
        self.C2 = self.elem = mp.clutches.C2  # the on-coming clutch (SlidingModeLaws)
        self.friction = mp.friction
        self.s = SlidingModeState()
        self.throttle = params.open_loop.throttle  # the driver's 70 deg of section 4.2
        self.engine_limited = self.cl.trajectory == "engine_limited"
        # the engine-limited plan: the upshift planner for shift 1 (one home
        # for the plan of every upshift, control/upshift.py)
        self.planner = (UpshiftController(params, 1, model_params, slip="cosine")
                        if self.engine_limited else None)
        self.observer = None
        if self.cl.observer:
            cl = self.cl
            self.road = DrivelinePhysics(mp.driveline)
            self.pickup = SpeedPickup(cl.pickup_teeth, cl.pickup_resolution, cl.pickup_jitter,
                                      cl.pickup_seed)
            self.pickup_V = SpeedPickup(cl.pickup_teeth, cl.pickup_resolution, cl.pickup_jitter,
                                        cl.pickup_seed + 1)
            md = self.model
            self.g = {TORQUE_PHASE: md.a_S * self.R_D / md.G_1, INERTIA_PHASE: md.c_S * self.R_D}
            self.observer = ShaftTorqueObserver(self.k, self.R_D, self.road.I_V,
                                                self.g[TORQUE_PHASE], cl.observer_pole)

    # -- desired trajectories ---------------------------------------------
    def desired_T_S(self, t):
        """(T_SD, dT_SD, d2T_SD) of 4.2.1-3 (torque phase) and 4.2.5-7."""
        s = self.s
        if self.engine_limited:
            return limited_T_SD(s, t)
        if s.t1 is None or t < s.t1:
            tau = t - s.t0
            dd = self.cl.ddT_SD
            return (s.T_S0 + s.dT_S0 * tau + 0.5 * dd * tau * tau,
                    s.dT_S0 + dd * tau, dd)
        tau = min(t - s.t1, s.T)
        dd1, T = s.dd1, s.T
        if T <= 0.0:
            return s.T_S1 + s.dT_S1 * (t - s.t1), s.dT_S1, 0.0
        T_SD = s.T_S1 + s.dT_S1 * tau + dd1 * (tau * tau / 2 - tau ** 3 / (6 * T))
        dT_SD = s.dT_S1 + dd1 * (tau - tau * tau / (2 * T))
        d2 = dd1 * (1 - tau / T) if t - s.t1 < T else 0.0
        return T_SD, dT_SD, d2

    def desired_dw_t(self, t):
        """(dw_tD, d/dt, d2/dt2) of eq. 4.2.4."""
        s = self.s
        theta = math.pi * (t - s.t1) / s.delta + s.phi
        if theta >= math.pi:
            return 0.0, 0.0, 0.0
        w = math.pi / s.delta
        return (0.5 * s.A * (1 + math.cos(theta)), -0.5 * s.A * math.sin(theta) * w,
                -0.5 * s.A * math.cos(theta) * w * w)

    # -- control laws -----------------------------------------------------
    def _first_gear(self, t, m):
        md = self.model
        if self.engine_limited:
            return self._first_gear_limited(t, m)
        T_C2 = self.cl.T_C2_rate * (t - self.s.t0)
        v, T_SD, e1 = self._torque_loop(t, m)
        # eq. 4.1.1.14
        T_eng = (md.a_C2 * T_C2 + md.a_S * self.R_D * m["T_S"] + md.G_1 / self.R_D * v) / md.a_E
        return T_eng, T_C2, T_SD, e1

    def _rt_C1(self, T_eng, T_C2, T_S):
        """C1's reaction in 1st gear (converter locked) for these torques."""
        Q = self.solver.generalized_forces(T_eng, 0.0, 0.0, T_S, {"C2": T_C2})
        _, rt = self.solver.solve(FIRST_LOCKED, Q)
        return rt["C1"]

    def _inertia(self, t, m):
        md, s = self.model, self.s
        v, T_SD, e1 = self._torque_loop(t, m)
        # eq. 4.1.2.3
        T_C2 = (md.c_S * self.R_D * m["T_S"] + v / self.R_D) / md.c_C2
        dw_tD, ddw_tD, _ = self.desired_dw_t(t)
        dw_t = m["w_T"] - md.G_2 * m["w_CR"]  # eq. 4.1.2.6
        e2 = dw_t - dw_tD  # eq. 4.1.2.8
        S2 = e2 + self.cl.lambda2 * s.int_e2  # eq. 4.1.2.7
        dw_CR = md.c_C2 * T_C2 - md.c_S * self.R_D * m["T_S"]  # eq. 4.1.2.2
        # eq. 4.1.2.12
        T_eng = T_C2 + (md.G_2 * dw_CR + ddw_tD - self.cl.lambda2 * e2
                        - self.cl.eta2 * sat(S2, self.cl.phi2)) / md.b_E
        return T_eng, T_C2, T_SD, e1, dw_tD, e2

    def _update_friction_estimate(self, meas, slip, age=0.0):
        """mu_plant / mu_model from the measured C2 torque under the pressure of
        the last sample (beyond the thesis: with lambda and eta alone a 10 %
        friction error on the small carrier inertia needs gains the 1 ms
        sampling cannot carry).  Filtered; only while C2 slips."""
        T_meas = meas.get("T_C2")
        # T_C2 is measured under the pressure held over the step before the
        # measurement: the last command, the one before it if the measurement
        # is a step old (or less), and so on
        h = self.s.h or self.cl.sample_time
        k = max(int(round(age / h)) if h > 0.0 else 0, 1) if age > 0.0 else 0
        hp = self.s.hist_p
        p_prev = hp[-(k + 1)] if len(hp) > k else 0.0
        if (T_meas is None or p_prev <= 1e4 or abs(slip) < 1.0
                or meas.get("locked_C2", False) or self.cl.mu_adaptation <= 0.0):
            return
        T_model = p_prev * fr.geometry_factor(self.C2, fr.mu(slip, self.friction))
        if T_model > 1.0 and T_meas > 0.0:
            r = min(max(T_meas / T_model, 0.5), 2.0)
            a = self.cl.mu_adaptation
            self.s.mu_ratio += a * (r - self.s.mu_ratio)

    # -- the sampled controller ---------------------------------------------
    def _rates(self, m, T_eng, T_C2):
        """(dw_T, dw_CR) of the model (4.1.1.13 or 4.1.2.1-2) in the current phase."""
        md = self.model
        if self.s.phase == TORQUE_PHASE:
            dw_T = md.a_E * T_eng - md.a_C2 * T_C2 - md.a_S * self.R_D * m["T_S"]
            return dw_T, dw_T / md.G_1
        dw_T = md.b_E * (T_eng - T_C2)  # eq. 4.1.2.1
        return dw_T, md.c_C2 * T_C2 - md.c_S * self.R_D * m["T_S"]  # eq. 4.1.2.2

    def _start_inertia_phase(self, t, m):
        """t1: the C1 sprag lets go; the inertia-phase trajectory (4.1.2.13-19,
        4.2.4-7) from the model's turbine deceleration under the commands in
        effect (not from a difference of samples)."""
        s, md = self.s, self.model
        _, _, d2m = self.desired_T_S(t)
        dw_T1 = self._rates(m, s.T_eng, s.T_C2)[0]  # eq. 4.1.1.13, still 1st gear
        dw_t1 = m["w_T"] - md.G_2 * m["w_CR"]
        ddw_t1 = (1 - md.G_2 / md.G_1) * dw_T1
        if dw_t1 <= 0.0:
            self._warn(t, f"turbine already at its 2nd-gear speed at t1 (dw_t = {dw_t1:.3g} "
                          "rad/s): C2 to line pressure, engine torque held")
            s.update(phase=NONE, done=True, t1=t, t_f=t, T_hold=s.T_eng)
            s.log.append((t, "torque_phase_end"))
            s.log.append((t, "end"))
            return
        if self.engine_limited:
            _, phi, delta, A = self._plan_inertia(t, m, dw_t1, ddw_t1)
        else:
            try:
                phi, delta, A = solve_phase(dw_t1, ddw_t1, self.cl.shift_time)
            except PhaseError as e:
                phi, delta, A = solve_phase(dw_t1, ddw_t1, self.cl.shift_time, clip=True)
                self._warn(t, f"{e}; phi = {phi:.4f} rad (the steepest start) instead")
        T = -2.0 * m["dT_S"] / d2m if d2m != 0.0 else 0.0  # eq. 4.2.5 as corrected
        T_S1 = s.T_S1 if self.engine_limited else m["T_S"]
        s.update(phase=INERTIA_PHASE, t1=t, T_S1=T_S1, dT_S1=m["dT_S"], dd1=d2m,
                 T=T, phi=phi, delta=delta, A=A, int_e2=0.0,
                 state_t1={"w_T": m["w_T"], "w_CR": m["w_CR"], "T_S": m["T_S"],
                           "dT_S": m["dT_S"], "w_V": m["w_V"]})
        s.log.append((t, "torque_phase_end"))

    def step(self, t: float, meas: dict, age: float = 0.0) -> dict:
        """Decide at t from ``meas`` taken ``age`` seconds earlier (carried
        forward with :meth:`_predict`); commit; return the commands held over
        the next sample.  Where a target cannot be met the controller logs a
        warning (``state["warn"]``) and keeps a safe command; it raises only
        for bad input."""
        t = finite("time", t)
        age = finite("measurement age", age)
        m = {"T_S": finite("shaft_torque", meas["shaft_torque"]),
             "dT_S": finite("shaft_torque_rate", meas["shaft_torque_rate"]),
             "dw_V": finite("vehicle_acceleration", meas["vehicle_acceleration"]) / self.r,
             "w_T": finite("turbine_speed", meas["turbine_speed"]),
             "w_CR": finite("w_CR", meas["w_CR"]),
             "slip_C2": finite("slip_C2", meas["slip_C2"]),
             "w_V": float(meas.get("wheel_speed", math.nan))}
        if self.engine_limited:
            self._limits(meas, m)
        s = self.s
        s.warn, s.note = [], []
        if s.t_last is not None:
            s.h = t - s.t_last
        if self.observer is not None:
            m["T_S"], m["dT_S"] = self._observe(t, m)
        self._estimate_delay(t, meas, age)
        self._seen_locked(bool(meas.get("locked_C2", False)))
        m_now = self._predict(m, t, age) if (age > 0.0 or s.d_T) else m
        m_lead = self._predict(m, t, age, s.d_T) if s.d_T else m_now
        m = m_now
        if s.t_last is not None and s.phase == INERTIA_PHASE:
            s.int_e2 += s.e2_last * (t - s.t_last)
        self._update_friction_estimate(meas, float(meas["slip_C2"]), age)
        if s.phase == NONE and not s.done:
            s.update(phase=TORQUE_PHASE, t0=t, T_S0=m["T_S"], dT_S0=m["dT_S"],
                     T_E0=float(meas.get("T_E", math.nan)))
            if self.engine_limited:
                self._plan_torque_phase(t, m)
            s.log.append((t, "command"))
        T_eng, T_C2, T_SD, e1, dw_tD, e2 = self._phase_law(t, m, m_lead, meas)
        if s.phase in (TORQUE_PHASE, INERTIA_PHASE):
            self._check_tracking(t, e1, m["T_S"], age)
            self._check_loop(t, e1, m["T_S"], age, T_eng)
        if s.phase == NONE:  # after the shift: engine torque held, C2 at line pressure
            # (engine-limited: the engine's air-path torque, its own again)
            T_eng, T_C2 = (m["T_max"] if self.engine_limited else s.T_hold), None
            T_SD, e1 = m["T_S"], 0.0
        return self._commit_commands(t, m, T_eng, T_C2, e2, {
            "T_SD": T_SD, "dw_tD": dw_tD, "eps1": e1, "eps2": e2})

    def _phase_law(self, t, m, m_lead, meas):
        """(T_eng, T_C2, T_SD, e1, dw_tD, e2) of the phase at t, moving to the
        inertia phase at t1 and to the end at t_f (T_eng, T_C2 None after)."""
        s = self.s
        T_eng = T_C2 = T_SD = None
        e1 = dw_tD = e2 = 0.0
        if s.phase == TORQUE_PHASE:
            T_eng, T_C2, T_SD, e1 = self._first_gear(t, m)
            if s.d_T and not self.engine_limited:  # the engine torque acts d_T samples from now
                T_eng = self._first_gear(t + s.d_T * (s.h or 0.0), m_lead)[0]
            measured_release = t > s.t0 and not meas.get("locked_C1", True)
            if self._rt_C1(T_eng, T_C2, m["T_S"]) <= 0.0 or measured_release:
                self._start_inertia_phase(t, m)
        if s.phase == INERTIA_PHASE:
            theta = math.pi * (t - s.t1) / s.delta + s.phi
            # over at t_f, or where C2 is seen locked first (not run into a locked
            # gear); held: the torque holding 2nd gear's twist rate at T_S
            if theta >= math.pi or meas.get("locked_C2", False):
                T_hold = holding_torque(self.model.second_CR, m["T_S"], m["dw_V"], self.R_D)
                s.update(phase=NONE, done=True, t_f=t, T_hold=T_hold)
                s.log.append((t, "end"))
            else:
                T_eng, T_C2, T_SD, e1, dw_tD, e2 = self._inertia(t, m)
                if self.engine_limited:
                    T_eng = self._cut_to_limits(t, T_eng, m)
        return T_eng, T_C2, T_SD, e1, dw_tD, e2

    def _delays(self, age) -> str:
        return f"measurements {1e3 * age:g} ms old, engine torque {self.s.d_T} sample(s) late"

    def _check_loop(self, t, e1, T_S, age, T_eng):
        """The shift completed open loop (one warning) when |eps1| has stayed
        beyond closed_loop.lost_fraction of T_S for LOST_SAMPLES decisions
        (:meth:`SlidingModeLaws._loop_lost`)."""
        s = self.s
        if not self._loop_lost(e1, T_S):
            return
        self._warn(t, self._lost_message(e1, T_S, age)
                   + "; the shift is completed open loop (C2 ramped to line pressure, engine "
                     "torque held at its value at the shift command)")
        # held: the engine torque measured at the command, else the first commanded
        held = s.T_E0 if math.isfinite(s.T_E0) else (s.hist[0] if s.hist else T_eng)
        s.update(phase=NONE, done=True, t_f=t, T_hold=held)
        self._fall_back(t)

    def _commit_commands(self, t, m, T_eng, T_C2, e2, signals) -> dict:
        """The pressures for T_C2 (None: line pressure), the commands kept in
        the histories, and the decision's outputs."""
        s = self.s
        p = {n: 0.0 for n in ELEMENTS}
        p.update(C1=self.p_line, B12=self.p_line, LU=self.cl.p_LU)
        _, rate, acc = self.desired_dw_t(t) if s.phase == INERTIA_PHASE else (0, 0, 0)
        p["C2"] = (self._completion_pressure(t) if T_C2 is None
                   else self._pressure(T_C2, m["slip_C2"], rate, acc))
        if not (math.isfinite(T_eng) and math.isfinite(p["C2"])):
            self._warn(t, f"non-finite command (T_eng {T_eng!r}, p_C2 {p['C2']!r}): the last "
                          "commands are kept")
            T_eng, p["C2"], T_C2 = s.T_eng, (s.hist_p[-1] if s.hist_p else 0.0), s.T_C2
        s.T_eng, s.T_C2 = T_eng, (T_C2 if T_C2 is not None else s.T_C2)
        s.hist = (s.hist + [T_eng])[-12:]
        s.hist_C2 = (s.hist_C2 + [s.T_C2])[-8:]
        s.t_last, s.e2_last = t, e2
        s.hist_p = (s.hist_p + [p["C2"]])[-8:]
        return {"throttle": self.throttle, "pressures": p, "shift_phase": s.phase,
                "gear_command": 2 if s.done else 1, "torque_request": T_eng,
                # engine-limited: the engine's own torque (its air path) but in
                # the inertia phase, where the request retards it
                "torque_request_active": not self.engine_limited or s.phase == INERTIA_PHASE,
                # section 4.2's trajectory, fixed at t1: what a run in any master
                # is checked against (the thesis's phi and Delta)
                "t1": s.t1 or 0.0, "phi": s.phi, "Delta": s.delta, **signals}

    def law(self, t: float, meas: dict):
        """(T_eng, p_C2) of the current phase for measurements ``meas`` at t,
        without any decision or state change: the control law evaluated
        continuously (the reference run evaluates it at every RK4 stage, as
        the thesis's simulation did)."""
        s = self.s
        m = {"T_S": meas["shaft_torque"], "dT_S": meas["shaft_torque_rate"],
             "dw_V": meas["vehicle_acceleration"] / self.r, "w_T": meas["turbine_speed"],
             "w_CR": meas["w_CR"], "slip_C2": meas["slip_C2"]}
        if self.engine_limited:
            self._limits(meas, m)
        if s.phase == TORQUE_PHASE:
            T_eng, T_C2, _, _ = self._first_gear(t, m)
        elif s.phase == INERTIA_PHASE:
            T_eng, T_C2 = self._inertia(t, m)[:2]
            if self.engine_limited:
                T_eng = min(max(T_eng, m["T_min"]), m["T_max"])
        else:
            return (m["T_max"] if self.engine_limited else s.T_hold), self._completion_pressure(t)
        return T_eng, self._pressure(T_C2, m["slip_C2"])  # sample time 0: mu at the slip

    # a decision works on a copy of the typed state (no dict round trip)
    def decide(self, t: float, meas: dict, age: float = 0.0, state=None):
        saved = self.s
        self.s = (saved if state is None else state).copy()
        try:
            cmd = self.step(t, meas, age)
            return cmd, self.s
        finally:
            self.s = saved

    def commit(self, state):
        self.s = state.copy()

    @staticmethod
    def warnings(state) -> list:
        return list(state.warn)

    @staticmethod
    def notes(state) -> list:
        return list(state.note)

    def get_state(self) -> dict:
        """The state as plain data (an FMU state serializes it)."""
        return asdict(self.s)

    def set_state(self, st: dict):
        s = SlidingModeState()
        s.update(**copy.deepcopy(dict(st)))
        s.log = [tuple(e) for e in s.log]
        self.s = s
