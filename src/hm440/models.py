"""Stateful models with a fixed-step ``advance(h)``: the units the FMUs wrap
and the monolithic powertrain the reference runs on.

* :class:`TransmissionModel`: converter + gearbox + engine/pump inertia +
  output shaft spring (T_S a state); inputs engine torque, wheel speed and
  the seven pressures (held over a step).
* :class:`DrivelineModel`: vehicle and road load; input the shaft torque.
* :class:`EngineModel`: the mean-value engine; inputs throttle and speed.
* :class:`PowertrainModel`: all three coupled in one state vector (no
  sample-and-hold between them): the accuracy yardstick.

Every model integrates with RK4 in internal steps of at most ``h_max``
(1 ms, M10), the mode decided at each step start (M7).  Standard library only.
"""
from __future__ import annotations

import bisect
import copy
import math

from .integrate import IntegrationError, hybrid_step, substeps
from .params import DEFAULT, HM440, MPH, START_ENGINE_SPEED
from .physics import planetary as pl
from .physics.checks import finite, in_range, nonnegative
from .physics.driveline import DrivelinePhysics
from .physics.engine import EnginePhysics
from .physics.gearbox import ELEMENTS
from .physics.transmission import Mode, TransmissionPhysics, check_pressures

H_MAX = 1e-3
SPEED_NAMES = pl.COORDS  # w_P, w_T, w_SI, w_RR, w_SR, w_CR


def _speeds(w0) -> list:
    if isinstance(w0, dict):
        w = [finite(n, w0.get(n, 0.0)) for n in SPEED_NAMES]
    else:
        w = [finite(n, v) for n, v in zip(SPEED_NAMES, w0)]
        if len(w) != 6:
            raise ValueError("six initial speeds are needed (w_P, w_T, w_SI, w_RR, w_SR, w_CR)")
    return w


def _dissipation(info: dict, w) -> list:
    """Heat rates T_X slip_X of the seven elements and the converter's power
    loss T_P w_P - T_T w_T (the quadrature states E_X and E_conv)."""
    slip, frc = info["slip"], info["friction"]
    return [frc.get(n, 0.0) * slip[n] for n in ELEMENTS] + [
        info["T_P"] * w[pl.P] - info["T_T"] * w[pl.T]]


def _gearbox_outputs(phys: TransmissionPhysics, R_D: float, w, mode: Mode, info: dict,
                     energies) -> dict:
    """The Transmission's contract outputs for speeds w in mode (``info`` from
    TransmissionPhysics.evaluate, ``energies`` the seven E_X)."""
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
    return out


def _vehicle_outputs(w_V, dw_V, T_L, r) -> dict:
    """The Driveline's contract outputs (the vehicle side of the shaft)."""
    return {"wheel_speed": w_V, "vehicle_speed": w_V * r, "vehicle_speed_mph": w_V * r / MPH,
            "vehicle_acceleration": dw_V * r, "load_torque": T_L}


class _Hybrid:
    """Shared driver: time, state vector, mode and the fixed-step loop."""

    h_max = H_MAX
    #: state slots that are speeds (rad/s), checked against SPEED_LIMIT
    speed_slots: tuple = ()
    #: |speed| above this (95,000 rpm) is no physical state: the step fails
    SPEED_LIMIT = 1.0e4

    def advance(self, h: float):
        """Advance by h (> 0) in internal RK4 steps of at most h_max.  A step
        that fails (non-finite state, a speed beyond SPEED_LIMIT, an event
        storm) raises and leaves the model as it was before the call."""
        h = finite("communication step size", h)
        if h <= 0.0:
            raise ValueError(f"communication step size must be positive, got {h!r}")
        n = substeps(h, self.h_max)
        hs = h / n
        t0 = self.t
        self.t_in = t0  # held inputs (and their ramps) apply from the step start
        saved = (self.t, list(self.x), self.mode, len(self.events), self._extra_state())
        try:
            for i in range(n):
                t = t0 + i * hs
                self.x, self.mode, ev = hybrid_step(self, t, self.x, self.mode, hs)
                self.events.extend(ev)
            self.t = t0 + h
            if not all(math.isfinite(v) for v in self.x):
                raise IntegrationError(f"non-finite state at t = {self.t:.6f} s")
            for i in self.speed_slots:
                if abs(self.x[i]) > self.SPEED_LIMIT:
                    raise IntegrationError(
                        f"a speed of {self.x[i]:.6g} rad/s at t = {self.t:.6f} s is beyond the "
                        f"physical limit {self.SPEED_LIMIT:g} rad/s (an input out of all scale?)")
        except Exception:
            self.t, self.x, self.mode, n_ev, extra = saved
            del self.events[n_ev:]
            self._restore_extra(extra)
            raise

    def _extra_state(self):
        """Bookkeeping a failed step must not leave changed (the engine's
        charge history)."""
        if hasattr(self, "hist_t"):
            return (list(self.hist_t), list(self.hist_m))
        return None

    def _restore_extra(self, extra):
        if extra is not None:
            self.hist_t, self.hist_m = extra

    def after_step(self, t, x, mode):
        pass


class TransmissionModel(_Hybrid):
    """Converter + HM440 gearbox + engine/pump inertia + output shaft spring.

    State: the six speeds, the clutch heats E_X, the converter loss, the shaft
    torque T_S (eq. 2.3.3 as dT_S/dt = k (R_D w_CR - w_V)), and the work
    received from the engine (int T_E w_P dt) and delivered to the vehicle
    (int T_S w_V dt) through the FMU's two ports.

    Inputs over a step: engine torque T_E and the wheel speed w_V (the
    vehicle side of the shaft), each ramped from the step start with its rate
    when one is given (held when it is 0: holding a rising signal lags it by
    h/2, e.g. the engine's torque at a tip-in, or w_V under 9 rad/s2, which
    biases dT_S by k dw_V h / 2 = 33 N.m/s), and the seven pressures (held).  The cut at the
    vehicle puts the stiff shaft mode (160 rad/s) inside this model; only the
    slow 170 kg.m2 vehicle is sampled (DESIGN.md 4, docs/cosim.md).
    """

    N_E = len(ELEMENTS)
    speed_slots = tuple(range(6))
    IX_CONV = 6 + N_E
    IX_TS = IX_CONV + 1
    IX_WE = IX_CONV + 2
    IX_WS = IX_CONV + 3

    def __init__(self, params: HM440 = DEFAULT, w0=None, t0: float = 0.0,
                 T_S0: float = 0.0):
        self.params = params
        self.phys = TransmissionPhysics(params)
        self.t = finite("start time", t0)
        self.x = (_speeds(w0 or [0.0] * 6) + [0.0] * (self.N_E + 1)
                  + [finite("initial shaft torque", T_S0), 0.0, 0.0])
        self.T_E = 0.0
        self.dT_E = 0.0
        self.t_in = self.t  # time the held inputs apply from
        self.w_V = 0.0
        self.dw_V = 0.0
        self.k = params.driveline.k
        self.R_D = params.planetary.R_D
        self.pressures = {n: 0.0 for n in ELEMENTS}
        self.mode = Mode()
        self.events = []

    # -- inputs --------------------------------------------------------------
    def set_inputs(self, T_E=None, w_V=None, pressures=None, dT_E=None, dw_V=None):
        if T_E is not None:
            self.T_E = finite("engine torque", T_E)
        if dT_E is not None:
            self.dT_E = finite("engine torque rate", dT_E)
        if w_V is not None:
            self.w_V = finite("wheel speed", w_V)
        if dw_V is not None:
            self.dw_V = finite("wheel acceleration", dw_V)
        self.t_in = self.t  # the inputs apply from now
        if pressures is not None and pressures != self.pressures:  # unchanged: valid already
            merged = dict(self.pressures)
            merged.update(pressures)
            self.pressures = check_pressures(merged)

    def initialize(self):
        """Decide the initial mode (elements at zero slip with pressure lock)."""
        self.t_in = self.t
        self.mode = self.phys.select_mode(self.x[:6], self.mode, self.T_E, self.x[self.IX_TS],
                                          self.pressures)

    def engine_torque(self, t) -> float:
        """T_E over the step: the input ramped with its rate from the step
        start (rate 0: held)."""
        return self.T_E + self.dT_E * (t - self.t_in)

    def wheel_speed(self, t) -> float:
        """w_V over the step: the input ramped with the wheel acceleration
        from the step start (0: held)."""
        return self.w_V + self.dw_V * (t - self.t_in)

    # -- hybrid system protocol ---------------------------------------------
    def derivatives(self, t, x, mode):
        T_S, T_E, w_V = x[self.IX_TS], self.engine_torque(t), self.wheel_speed(t)
        acc, info = self.phys.evaluate(x[:6], mode, T_E, T_S, self.pressures)
        dT_S = self.k * (self.R_D * x[pl.CR] - w_V)  # eq. 2.3.3
        return acc + _dissipation(info, x) + [dT_S, T_E * x[pl.P], T_S * w_V]

    def select_mode(self, t, x, mode):
        return self.phys.select_mode(x[:6], mode, self.engine_torque(t), x[self.IX_TS],
                                     self.pressures)

    def guards(self, t, x, mode):
        return self.phys.guards(x[:6], mode, self.pressures)

    def guard_values(self, t, x, mode, keys):
        return self.phys.guard_values(x[:6], keys)

    def on_event(self, t, x, mode, keys):
        w, new, losses = self.phys.lock_up(x[:6], mode, self.engine_torque(t), x[self.IX_TS],
                                           self.pressures, keys)
        x = w + x[6:]
        for n, e in losses.items():
            x[6 + ELEMENTS.index(n)] += e
        return x, new

    # -- outputs -----------------------------------------------------------
    def shaft_torque_rate(self, w_V: float) -> float:
        """dT_S/dt = k (R_D w_CR - w_V) for the wheel speed w_V given now
        (eq. 2.3.3; the only output that sees an input set since the step)."""
        return self.k * (self.R_D * self.x[pl.CR] - finite("wheel speed", w_V))

    def outputs(self) -> dict:
        """Outputs at the end of the last step, with the inputs held over it."""
        w, x = self.x[:6], self.x
        acc, info = self.phys.evaluate(w, self.mode, self.engine_torque(self.t), x[self.IX_TS],
                                       self.pressures)
        out = _gearbox_outputs(self.phys, self.R_D, w, self.mode, info, x[6:self.IX_CONV])
        out.update(converter_loss=x[self.IX_CONV], shaft_torque=x[self.IX_TS],
                   engine_acceleration=acc[pl.P], T_E=self.engine_torque(self.t),
                   shaft_torque_rate=self.shaft_torque_rate(self.wheel_speed(self.t)),
                   engine_work=x[self.IX_WE], shaft_work=x[self.IX_WS])
        return out

    def stored_energy(self) -> float:
        """Kinetic energy of the six inertias plus the shaft's spring energy, J."""
        return (self.phys.solver.kinetic_energy(self.x[:6])
                + 0.5 * self.x[self.IX_TS] ** 2 / self.k)

    # -- state ---------------------------------------------------------------
    def get_state(self) -> dict:
        return {"t": self.t, "x": list(self.x), "locked": sorted(self.mode.locked),
                "signs": [list(s) for s in self.mode.signs],
                "inputs": [self.T_E, self.dT_E, self.t_in, self.w_V, self.dw_V,
                           dict(self.pressures)]}

    def set_state(self, s: dict):
        self.t = s["t"]
        self.x = list(s["x"])
        self.mode = Mode(frozenset(s["locked"]), tuple(tuple(v) for v in s["signs"]))
        self.T_E, self.dT_E, self.t_in, self.w_V, self.dw_V, p = s["inputs"]
        self.pressures = dict(p)


class DrivelineModel(_Hybrid):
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
        w = x[0]
        if abs(w) <= self.phys.eps:
            w = math.copysign(self.phys.eps, self.shaft_torque(t))
        return {"w_V": w}

    def guard_values(self, t, x, mode, keys):
        return {"w_V": x[0]}

    def on_event(self, t, x, mode, keys):
        x = list(x)
        x[0] = 0.0  # the car comes to rest; static road load from here on
        return x, self.phys.is_stuck(0.0, self.shaft_torque(t), self.brake)

    def outputs(self) -> dict:
        """Outputs for the shaft torque given now (vehicle_acceleration and,
        at rest, load_torque depend on it)."""
        w_V, T_S = self.x[0], self.shaft_torque(self.t)
        stuck = self.phys.is_stuck(w_V, T_S, self.brake)  # the mode the next step starts in
        dw, T_L = self.phys.vehicle_derivatives(T_S, w_V, stuck, brake=self.brake)
        out = _vehicle_outputs(w_V, dw, T_L, self.params.driveline.tire_radius)
        out.update(wheel_acceleration=dw, load_work=self.x[1], shaft_work=self.x[2])
        return out

    def get_state(self) -> dict:
        return {"t": self.t, "x": list(self.x), "stuck": self.mode,
                "inputs": [self.T_S, self.dT_S, self.t_in, self.brake]}

    def set_state(self, s: dict):
        self.t, self.x, self.mode = s["t"], list(s["x"]), s["stuck"]
        self.T_S, self.dT_S, self.t_in, self.brake = s["inputs"]


class _EngineCore:
    """Engine torque from the air path, delay history and torque request."""

    def _engine_init(self, params: HM440):
        self.eng = EnginePhysics(params.engine)
        self.en = params.engine
        self.hist_t: list = []
        self.hist_m: list = []
        self.throttle = 0.0
        self.spark = params.engine.spark_advance
        self.afr = params.engine.air_fuel_ratio
        self.torque_request = 0.0
        self.request_active = False
        self.start = False

    def _record(self, t, P_m, N):
        self.hist_t.append(t)
        self.hist_m.append(self.eng.charge(P_m, N))
        horizon = self.en.delay_angle / self.en.delay_min_speed + 4 * H_MAX
        cut = bisect.bisect_left(self.hist_t, t - horizon) - 1
        if cut > 0:
            del self.hist_t[:cut]
            del self.hist_m[:cut]

    def _charge_at(self, t_query, P_m, N):
        """Cylinder charge of the intake event at time t_query (history,
        linear interpolation; the current charge if t_query is not yet in
        the history)."""
        ts = self.hist_t
        if not ts or t_query >= ts[-1]:
            return self.eng.charge(P_m, N)
        i = bisect.bisect_right(ts, t_query)
        if i == 0:
            return self.hist_m[0]
        t0, t1 = ts[i - 1], ts[i]
        f = (t_query - t0) / (t1 - t0) if t1 > t0 else 1.0
        return self.hist_m[i - 1] + f * (self.hist_m[i] - self.hist_m[i - 1])

    def _charge_rate_at(self, t_query, P_m, N, dP_m):
        """d m_a/dt of the intake event at t_query: the slope of the history's
        segment there (the charge's own rate if t_query is not yet in it)."""
        ts = self.hist_t
        if not ts or t_query >= ts[-1]:
            return self.eng.charge(dP_m, N)  # the charge is linear in P_m
        i = bisect.bisect_right(ts, t_query)
        if i == 0 or ts[i] <= ts[i - 1]:
            return 0.0
        return (self.hist_m[i] - self.hist_m[i - 1]) / (ts[i] - ts[i - 1])

    def _air_torque(self, t, P_m, N):
        m_a = self._charge_at(t - self.eng.delay(N), P_m, N)
        T = self.eng.brake_torque(m_a, N, self.spark, self.afr)
        return T + self.eng.starter(N) if self.start else T

    def _delivered_rate(self, t, P_m, N, T_lag, dP_m):
        """d/dt of :meth:`_delivered` with the inputs held (speed included)."""
        if not self.request_active:
            dm = self._charge_rate_at(t - self.eng.delay(N), P_m, N, dP_m)
            return self.eng.torque_per_charge(self.spark) * dm
        T = T_lag if self.en.request_lag > 0.0 else self.torque_request
        if not self.en.request_min < T < self.en.request_max:
            return 0.0
        return self._lag_rate(T_lag)

    def _delivered(self, t, P_m, N, T_lag):
        """Engine torque: the air path, or the torque request (ideal actuator,
        optional lag and limits) when it is active."""
        if not self.request_active:
            return self._air_torque(t, P_m, N)
        T = T_lag if self.en.request_lag > 0.0 else self.torque_request
        return min(max(T, self.en.request_min), self.en.request_max)

    def _lag_rate(self, T_lag):
        if self.en.request_lag > 0.0:
            return (self.torque_request - T_lag) / self.en.request_lag
        return 0.0

    def _set_engine_inputs(self, throttle=None, spark=None, afr=None,
                           torque_request=None, request_active=None, start=None):
        if start is not None:
            self.start = bool(start)
        if throttle is not None:
            self.throttle = in_range("throttle", throttle, 0.0, self.en.throttle_max)
        if spark is not None:
            self.spark = finite("spark advance", spark)
        if afr is not None:
            self.afr = finite("air-fuel ratio", afr)
            if self.afr <= 0.0:
                raise ValueError(f"air-fuel ratio must be positive, got {self.afr!r}")
        if torque_request is not None:
            self.torque_request = finite("torque request", torque_request)
        if request_active is not None:
            self.request_active = bool(request_active)


class EngineModel(_Hybrid, _EngineCore):
    """Engine alone: state manifold pressure P_m, the request lag and the
    work delivered at the crank, int T_E w_E dt.  Input speed over a step:
    ramped from the step start with the engine acceleration when one is given
    (the engine spins up at 1300 rad/s2 at a tip-in), held when it is 0."""

    def __init__(self, params: HM440 = DEFAULT, speed0: float = START_ENGINE_SPEED,
                 throttle0: float = DEFAULT.open_loop.throttle_warmup, P_m0: float | None = None, t0: float = 0.0):
        self._engine_init(params)
        self.params = params
        self.t = finite("start time", t0)
        self.speed = finite("engine speed", speed0)
        self.acc = 0.0
        self.t_in = self.t
        self.throttle = in_range("throttle", throttle0, 0.0, params.engine.throttle_max)
        P = self.eng.steady_manifold_pressure(self.throttle, self.speed) if P_m0 is None else P_m0
        self.x = [nonnegative("manifold pressure", P), 0.0, 0.0, 0.0]
        self.mode = None
        self.events = []

    def set_inputs(self, speed=None, acc=None, **kw):
        if speed is not None:
            self.speed = finite("engine speed", speed)
        if acc is not None:
            self.acc = finite("engine acceleration", acc)
        self._set_engine_inputs(**kw)
        self.t_in = self.t  # the inputs apply from now

    def speed_at(self, t) -> float:
        return self.speed + self.acc * (t - self.t_in)

    def initialize(self):
        self.x[1] = self.torque_request
        self.t_in = self.t
        self._record(self.t, self.x[0], self.speed)

    def derivatives(self, t, x, mode):
        N = self.speed_at(t)
        T_E = self._delivered(t, x[0], N, x[1])
        u = self.eng.idle_opening(x[3], N, self.throttle)
        return [self.eng.dP_m(max(x[0], 0.0), self.throttle, N, u),
                self._lag_rate(x[1]), T_E * N, self.eng.idle_rate(x[3], N, self.throttle)]

    def select_mode(self, t, x, mode):
        return None

    def guards(self, t, x, mode):
        return {}

    def guard_values(self, t, x, mode, keys):
        return {}

    def on_event(self, t, x, mode, keys):
        return x, mode

    def after_step(self, t, x, mode):
        self._record(t, x[0], self.speed_at(t))

    def outputs(self) -> dict:
        P_m, N = self.x[0], self.speed_at(self.t)
        u = self.eng.idle_opening(self.x[3], N, self.throttle)
        dP = self.eng.dP_m(max(P_m, 0.0), self.throttle, N, u)
        return {"engine_torque": self._delivered(self.t, P_m, N, self.x[1]),
                "engine_torque_rate": self._delivered_rate(self.t, P_m, N, self.x[1], dP),
                "manifold_pressure": P_m,
                "air_charge": self.eng.charge(P_m, N),
                "engine_work": self.x[2], "idle_air": u,
                "stalled": N < 0.5 * self.en.fire_speed}

    def get_state(self) -> dict:
        return {"t": self.t, "x": list(self.x), "hist_t": list(self.hist_t),
                "hist_m": list(self.hist_m), "speed": self.speed, "acc": [self.acc, self.t_in],
                "inputs": [self.throttle, self.spark, self.afr, self.torque_request,
                           self.request_active, self.start]}

    def set_state(self, s: dict):
        self.t, self.x, self.speed = s["t"], list(s["x"]), s["speed"]
        self.acc, self.t_in = s["acc"]
        self.hist_t, self.hist_m = list(s["hist_t"]), list(s["hist_m"])
        (self.throttle, self.spark, self.afr, self.torque_request,
         self.request_active, self.start) = s["inputs"]


# -- the monolithic powertrain ----------------------------------------------
IX_TS, IX_WV, IX_PM, IX_LAG = 6, 7, 8, 9
IX_E = 10
IX_CONV = IX_E + len(ELEMENTS)
IX_WE = IX_CONV + 1
IX_WL = IX_CONV + 2
IX_IDLE = IX_CONV + 3


class PowertrainModel(_Hybrid, _EngineCore):
    """Engine + transmission + driveline in one state vector.

    x = (w_P, w_T, w_SI, w_RR, w_SR, w_CR, T_S, w_V, P_m, T_lag,
         E_C1 ... E_LU, E_conv, W_E, W_L, x_I)  (x_I: the idle controller's integral)
    mode = (transmission Mode, vehicle at rest)
    """

    speed_slots = tuple(range(6)) + (IX_WV,)

    def __init__(self, params: HM440 = DEFAULT, w0=None, T_S0: float = 0.0,
                 w_V0: float = 0.0, throttle0: float = 0.0, P_m0: float | None = None,
                 t0: float = 0.0, h_max: float = H_MAX):
        h_max = finite("internal step h_max", h_max)
        if h_max <= 0.0:
            raise ValueError(f"internal step h_max must be positive, got {h_max!r}")
        self.h_max = h_max  # this model's (not the class's)
        self._engine_init(params)
        self.params = params
        self.trans = TransmissionPhysics(params)
        self.drive = DrivelinePhysics(params.driveline)
        self.t = finite("start time", t0)
        w = _speeds(w0 or [0.0] * 6)
        self.throttle = in_range("throttle", throttle0, 0.0, params.engine.throttle_max)
        P = self.eng.steady_manifold_pressure(self.throttle, w[pl.P]) if P_m0 is None else P_m0
        self.x = w + [finite("initial shaft torque", T_S0), finite("initial wheel speed", w_V0),
                      nonnegative("manifold pressure", P), 0.0] + [0.0] * (len(ELEMENTS) + 4)
        self.pressures = {n: 0.0 for n in ELEMENTS}
        self.brake = 0.0
        self.direction = 1.0
        self.mode = (Mode(), False)
        self.events = []

    def set_inputs(self, pressures=None, brake=None, **kw):
        if pressures is not None and pressures != self.pressures:  # unchanged: valid already
            merged = dict(self.pressures)
            merged.update(pressures)
            self.pressures = check_pressures(merged)
        if brake is not None:
            self.brake = nonnegative("brake torque", brake)
        self._set_engine_inputs(**kw)

    def initialize(self):
        self.x[IX_LAG] = self.torque_request
        self._record(self.t, self.x[IX_PM], self.x[pl.P])
        self.mode = self.select_mode(self.t, self.x, self.mode)

    def engine_torque(self, t, x) -> float:
        return self._delivered(t, x[IX_PM], x[pl.P], x[IX_LAG])

    def derivatives(self, t, x, mode):
        tm, stuck = mode
        w = x[:6]
        T_E = self.engine_torque(t, x)
        T_S, w_V = x[IX_TS], x[IX_WV]
        acc, info = self.trans.evaluate(w, tm, T_E, T_S, self.pressures)
        dT_S, dw_V, T_L = self.drive.derivatives(
            T_S, w_V, self.params.planetary.R_D * w[pl.CR], stuck, self.brake, self.direction)
        u = self.eng.idle_opening(x[IX_IDLE], w[pl.P], self.throttle)
        dP = self.eng.dP_m(max(x[IX_PM], 0.0), self.throttle, w[pl.P], u)
        return (acc + [dT_S, dw_V, dP, self._lag_rate(x[IX_LAG])] + _dissipation(info, w)
                + [T_E * w[pl.P], T_L * w_V,
                   self.eng.idle_rate(x[IX_IDLE], w[pl.P], self.throttle)])

    def select_mode(self, t, x, mode):
        tm = self.trans.select_mode(x[:6], mode[0], self.engine_torque(t, x), x[IX_TS],
                                    self.pressures)
        # the road load's direction, frozen for the step (see DrivelineModel)
        self.direction = math.copysign(1.0, x[IX_WV] if x[IX_WV] != 0.0 else x[IX_TS])
        return (tm, self.drive.is_stuck(x[IX_WV], x[IX_TS], self.brake))

    def guards(self, t, x, mode):
        g = self.trans.guards(x[:6], mode[0], self.pressures)
        if not mode[1]:
            w = x[IX_WV]
            if abs(w) <= self.drive.eps:
                w = math.copysign(self.drive.eps, x[IX_TS])
            g["w_V"] = w
        return g

    def guard_values(self, t, x, mode, keys):
        g = self.trans.guard_values(x[:6], [k for k in keys if k != "w_V"])
        if "w_V" in keys:
            g["w_V"] = x[IX_WV]
        return g

    def on_event(self, t, x, mode, keys):
        x = list(x)
        tm, stuck = mode
        if "w_V" in keys:
            x[IX_WV] = 0.0
            stuck = self.drive.is_stuck(0.0, x[IX_TS], self.brake)
        tkeys = [k for k in keys if k != "w_V"]
        if tkeys:
            w, tm, losses = self.trans.lock_up(x[:6], tm, self.engine_torque(t, x),
                                               x[IX_TS], self.pressures, tkeys)
            x[:6] = w
            for n, e in losses.items():
                x[IX_E + ELEMENTS.index(n)] += e
        return x, (tm, stuck)

    def after_step(self, t, x, mode):
        self._record(t, x[IX_PM], x[pl.P])

    # -- outputs -------------------------------------------------------------
    def outputs(self) -> dict:
        x, (tm, stuck) = self.x, self.mode
        w = x[:6]
        T_E = self.engine_torque(self.t, x)
        T_S, w_V = x[IX_TS], x[IX_WV]
        _, info = self.trans.evaluate(w, tm, T_E, T_S, self.pressures)
        dT_S, dw_V, T_L = self.drive.derivatives(
            T_S, w_V, self.params.planetary.R_D * w[pl.CR], stuck, self.brake)
        out = _gearbox_outputs(self.trans, self.params.planetary.R_D, w, tm, info,
                               x[IX_E:IX_E + len(ELEMENTS)])
        out.update(_vehicle_outputs(w_V, dw_V, T_L, self.params.driveline.tire_radius),
                   shaft_torque=T_S, shaft_torque_rate=dT_S)
        out.update(engine_torque=T_E, manifold_pressure=x[IX_PM], converter_loss=x[IX_CONV],
                   engine_work=x[IX_WE], load_work=x[IX_WL],
                   idle_air=self.eng.idle_opening(x[IX_IDLE], w[pl.P], self.throttle),
                   stalled=w[pl.P] < 0.5 * self.en.fire_speed)
        return out

    def stored_energy(self) -> float:
        """Kinetic energy of all inertias plus the shaft's spring energy, J."""
        x = self.x
        ke = self.trans.solver.kinetic_energy(x[:6])
        return ke + 0.5 * self.drive.I_V * x[IX_WV] ** 2 + 0.5 * x[IX_TS] ** 2 / self.params.driveline.k

    def get_state(self) -> dict:
        tm, stuck = self.mode
        return copy.deepcopy({
            "t": self.t, "x": self.x, "locked": sorted(tm.locked),
            "signs": [list(s) for s in tm.signs], "stuck": stuck,
            "hist_t": self.hist_t, "hist_m": self.hist_m, "pressures": self.pressures,
            "brake": self.brake,
            "inputs": [self.throttle, self.spark, self.afr, self.torque_request,
                       self.request_active, self.start]})

    def set_state(self, s: dict):
        s = copy.deepcopy(s)
        self.t, self.x = s["t"], s["x"]
        self.mode = (Mode(frozenset(s["locked"]), tuple(tuple(v) for v in s["signs"])),
                     s["stuck"])
        self.hist_t, self.hist_m, self.pressures = s["hist_t"], s["hist_m"], s["pressures"]
        self.brake = s["brake"]
        (self.throttle, self.spark, self.afr, self.torque_request,
         self.request_active, self.start) = s["inputs"]
