"""The engine's torque as the Engine FMU and the powertrain deliver it: the
air path with its induction-to-power delay (the charge history), the
starter, and the torque request (ideal actuator with lag and limits)."""
from __future__ import annotations

import bisect

from ..params import HM440
from ..physics.checks import finite, in_range
from ..physics.engine import EnginePhysics
from .base import H_MAX


class EngineCore:
    """Engine torque from the air path, delay history and torque request."""

    def _engine_init(self, params: HM440):
        self.eng = EnginePhysics(params.engine)
        self.en = params.engine
        self.hist_t: list = []
        self.hist_m: list = []
        self.throttle = 0.0
        self.spark = params.engine.spark_advance
        self.afr = params.engine.air_fuel_ratio
        self.torque_request = 0.0  # the request in effect (request_delay after it was set)
        self.req_hist: list = []  # (time set, value) while request_delay > 0
        self.request_active = False
        self.start = False

    def _request_at(self, t) -> float:
        """The request in effect at t: the last one set at or before
        t - request_delay (the first one before that)."""
        h = self.req_hist
        t_q = t - self.en.request_delay + 1e-9
        for ts, v in reversed(h):
            if ts <= t_q:
                return v
        return h[0][1] if h else self.torque_request

    def after_advance(self):
        """At each communication point: the delayed request in effect from now
        (held over the coming step, read by the outputs at this point)."""
        if self.en.request_delay > 0.0 and self.req_hist:
            self.torque_request = self._request_at(self.t)
            cut = self.t - self.en.request_delay - 1.0
            while len(self.req_hist) > 1 and self.req_hist[1][0] < cut:
                del self.req_hist[0]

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

    def _spark_at(self, N) -> float:
        """The spark fired at engine speed N (EnginePhysics.fired_spark)."""
        return self.eng.fired_spark(self.spark, N, self.throttle)

    def _air_torque(self, t, P_m, N):
        m_a = self._charge_at(t - self.eng.delay(N), P_m, N)
        T = self.eng.brake_torque(m_a, N, self._spark_at(N), self.afr, self.throttle)
        return T + self.eng.starter(N) if self.start else T

    def _air_rate(self, t, P_m, N, dP_m):
        dm = self._charge_rate_at(t - self.eng.delay(N), P_m, N, dP_m)
        return (self.eng.combustion_factor(N, self.throttle)
                * self.eng.torque_per_charge(self._spark_at(N)) * dm)

    def _lag(self) -> float:
        """The request path's lag: request_lag (ideal) or retard_lag (realizable)."""
        return self.en.retard_lag if self.en.actuator == "realizable" else self.en.request_lag

    def torque_range(self, t, P_m, N, T_air=None) -> tuple[float, float]:
        """(T_min, T_max): what the realizable actuator can deliver now.  T_max
        the air path's torque (driver's throttle, nominal spark; ``T_air`` if
        given, computed already); T_min the same with its combustion part cut
        to retard_min_fraction (the friction and pumping part stays)."""
        if T_air is None:
            T_air = self._air_torque(t, P_m, N)
        motoring = self.eng.motoring_torque(N, self._spark_at(N), self.afr)
        combustion = max(T_air - motoring, 0.0)
        return T_air - (1.0 - self.en.retard_min_fraction) * combustion, T_air

    def _requested(self, T_lag) -> float:
        T = T_lag if self._lag() > 0.0 else self.torque_request
        return min(max(T, self.en.request_min), self.en.request_max)

    def _delivered_rate(self, t, P_m, N, T_lag, dP_m):
        """d/dt of :meth:`_delivered` with the inputs held (speed included)."""
        if not self.request_active:
            return self._air_rate(t, P_m, N, dP_m)
        T = T_lag if self._lag() > 0.0 else self.torque_request
        if not self.en.request_min < T < self.en.request_max:
            return 0.0
        if self.en.actuator == "realizable":
            lo, hi = self.torque_range(t, P_m, N)
            if T >= hi:
                return self._air_rate(t, P_m, N, dP_m)
            if T <= lo:
                return self.en.retard_min_fraction * self._air_rate(t, P_m, N, dP_m)
        return self._lag_rate(T_lag)

    def _delivered(self, t, P_m, N, T_lag, T_air=None):
        """Engine torque: the air path, or the torque request when it is active
        (ideal: any value, optional lag and limits; realizable: within
        :meth:`torque_range`).  ``T_air``: the air path's torque at (t, P_m,
        N) if computed already."""
        if not self.request_active:
            return self._air_torque(t, P_m, N) if T_air is None else T_air
        T = self._requested(T_lag)
        if self.en.actuator == "realizable":
            lo, hi = self.torque_range(t, P_m, N, T_air)
            return min(max(T, lo), hi)
        return T

    def _lag_rate(self, T_lag):
        lag = self._lag()
        if lag > 0.0:
            return (self.torque_request - T_lag) / lag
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
            v = finite("torque request", torque_request)
            if self.en.request_delay > 0.0:
                t = self.t
                if self.req_hist and self.req_hist[-1][0] == t:
                    self.req_hist[-1] = (t, v)
                else:
                    self.req_hist.append((t, v))
                self.torque_request = self._request_at(t)
            else:
                self.torque_request = v
        if request_active is not None:
            self.request_active = bool(request_active)
