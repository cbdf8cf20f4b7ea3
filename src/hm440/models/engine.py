"""The Engine FMU's model."""
from __future__ import annotations

from ..params import DEFAULT, HM440, START_ENGINE_SPEED
from ..physics.checks import finite, in_range, nonnegative
from ..integrate import Continuous
from .base import Hybrid
from .engine_core import EngineCore


class EngineModel(Hybrid, EngineCore, Continuous):
    """Engine alone: state manifold pressure P_m, the request lag, the
    work delivered at the crank, int T_E w_E dt, the idle PI's integral and
    the fuel burnt, int fuel_rate dt.  Input speed over a step:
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
        self.x = [nonnegative("manifold pressure", P), 0.0, 0.0, 0.0, 0.0]
        self.mode = None
        self.events = []

    def set_inputs(self, speed=None, acc=None, throttle=None, spark=None, afr=None,
                   torque_request=None, request_active=None, start=None):
        # (the engine's inputs named here, not collected as **kw: a call with
        # a keyword dict unpacked again costs six times a plain call)
        if speed is not None:
            self.speed = finite("engine speed", speed)
        if acc is not None:
            self.acc = finite("engine acceleration", acc)
        self._set_engine_inputs(throttle, spark, afr, torque_request, request_active, start)
        self.t_in = self.t  # the inputs apply from now

    def limits_at(self, N, spark, afr, start) -> tuple[float, float]:
        """(torque_min, torque_max) now for inputs not yet applied (engine
        speed, spark, air-fuel ratio, starter): what :meth:`outputs` gives
        once they are, without evaluating the other outputs."""
        held = self.spark, self.afr, self.start
        self.spark, self.afr, self.start = spark, afr, bool(start)
        try:
            return self.torque_range(self.t, self.x[0], N)
        finally:
            self.spark, self.afr, self.start = held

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
        P_m = max(x[0], 0.0)
        dP = self.eng.dP_m(P_m, self.throttle, N, u)
        return [dP, self._lag_rate(x[1]), T_E * N, self.eng.idle_rate(x[3], N, self.throttle),
                self.eng.fuel_rate(P_m, N, self.afr, self.throttle)]

    def after_step(self, t, x, mode):
        self._record(t, x[0], self.speed_at(t))

    def outputs(self, limits=None) -> dict:
        """The contract outputs; ``limits``: (torque_min, torque_max) as
        :meth:`limits_at` gave them for the inputs now applied (not evaluated
        again; torque_max is the air path's torque, the same number)."""
        P_m, N = self.x[0], self.speed_at(self.t)
        u = self.eng.idle_opening(self.x[3], N, self.throttle)
        dP = self.eng.dP_m(max(P_m, 0.0), self.throttle, N, u)
        if limits is None:
            T_air = self._air_torque(self.t, P_m, N)
            lo, hi = self.torque_range(self.t, P_m, N, T_air)
        else:
            lo, hi = limits
            T_air = hi
        T_E = self._delivered(self.t, P_m, N, self.x[1], T_air)
        return {"engine_torque": T_E, "torque_max": hi, "torque_min": lo,
                "request_limited": self.request_active and T_E != (
                    self.x[1] if self._lag() > 0.0 else self.torque_request),
                "engine_torque_rate": self._delivered_rate(self.t, P_m, N, self.x[1], dP),
                "manifold_pressure": P_m,
                "air_charge": self.eng.charge(P_m, N),
                "fuel_rate": self.eng.fuel_rate(P_m, N, self.afr, self.throttle),
                "engine_work": self.x[2], "fuel_used": self.x[4], "idle_air": u,
                "stalled": N < 0.5 * self.en.fire_speed}

    def get_state(self) -> dict:
        return {"t": self.t, "x": list(self.x), "hist_t": list(self.hist_t),
                "hist_m": list(self.hist_m), "speed": self.speed, "acc": [self.acc, self.t_in],
                "inputs": [self.throttle, self.spark, self.afr, self.torque_request,
                           self.request_active, self.start],
                "req_hist": [list(e) for e in self.req_hist]}

    def set_state(self, s: dict):
        self.t, self.x, self.speed = s["t"], list(s["x"]), s["speed"]
        self.acc, self.t_in = s["acc"]
        self.hist_t, self.hist_m = list(s["hist_t"]), list(s["hist_m"])
        (self.throttle, self.spark, self.afr, self.torque_request,
         self.request_active, self.start) = s["inputs"]
        self.req_hist = [tuple(e) for e in s.get("req_hist", ())]
