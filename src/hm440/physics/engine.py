"""Mean-value engine of decision M8 (3.8 L V6, peak 262 N.m near 2000 rpm).

Air path: throttle mass flow m_ai = f(theta) g(P_m) (the throttle
characteristic of the Crossley-Cook / Moskwa-Hedrick model), manifold filling
dP_m/dt = (R T_m / V_m)(m_ai - m_ao), speed-density breathing
m_ao = eta_v(N) V_d N P_m / (4 pi R T_m) and cylinder charge per intake event
m_a = eta_v(N) (V_d / n_cyl) P_m / (R T_m).  The charge reaches the crank after
the induction-to-power delay of 180 deg crank angle, pi / N.

Torque: the regression of Crossley & Cook (1991), also in the Modelica
Standard Library (Clocked.Examples.Systems.Utilities.ComponentsThrottleControl)::

    T = -181.3 + 379.36 m_a + 21.91 AF - 0.85 AF^2 + 0.26 s - 0.0028 s^2
        + 0.027 N - 0.000107 N^2 + 0.00048 N s + 2.55 s m_a - 0.05 s^2 m_a

with m_a in g, N in rad/s, s the spark advance in deg.  Below zero speed the
engine does not breathe (documented model limit).
"""
from __future__ import annotations

import math

from ..params import Engine
from .checks import finite, in_range, nonnegative


class EnginePhysics:
    def __init__(self, en: Engine):
        self.en = en
        self.k_m = en.R_air * en.T_m / en.V_m  # Pa per kg

    def throttle_flow(self, theta: float) -> float:
        """Throttle characteristic at ambient-to-vacuum flow, kg/s (theta in
        deg, 0-90): MAX TC(theta) (Cho-Hedrick) or f(theta) (Crossley-Cook)."""
        th = in_range("throttle angle", theta, 0.0, self.en.throttle_max)
        if self.en.throttle_model == "cho_hedrick":
            if th >= 79.46:
                return self.en.throttle_max_flow
            return self.en.throttle_max_flow * (1.0 - math.cos(math.radians(1.14459 * th - 1.06)))
        c = self.en.throttle_flow
        return 1e-3 * (c[0] + th * (c[1] + th * (c[2] + th * c[3])))

    def pressure_factor(self, P_m: float) -> float:
        """Pressure-ratio factor: PRI = 1 - exp(9 (P_m/P_amb - 1)) (Cho-Hedrick),
        or g(P_m), choked below P_amb/2 (Crossley-Cook); none above P_amb."""
        Pa = self.en.P_amb
        if P_m >= Pa:
            return 0.0
        if self.en.throttle_model == "cho_hedrick":
            return -math.expm1(9.0 * (P_m / Pa - 1.0))
        if P_m <= 0.5 * Pa:
            return 1.0
        return 2.0 / Pa * math.sqrt(P_m * Pa - P_m * P_m)

    def eta_v(self, N: float) -> float:
        """Volumetric efficiency (our calibration, see params.Engine)."""
        en = self.en
        x = N / en.N_eta_peak - 1.0
        return max(en.eta_min, en.eta_peak - en.eta_curv * x * x)

    def port_flow(self, P_m: float, N: float) -> float:
        """m_ao, kg/s: speed-density breathing of a four-stroke engine."""
        if N <= 0.0:
            return 0.0
        en = self.en
        return self.eta_v(N) * en.V_d * N * P_m / (4.0 * math.pi * en.R_air * en.T_m)

    def charge(self, P_m: float, N: float) -> float:
        """m_a, g of air per cylinder per intake event."""
        en = self.en
        return 1e3 * self.eta_v(max(N, 0.0)) * en.V_d / en.n_cyl * P_m / (en.R_air * en.T_m)

    def dP_m(self, P_m: float, theta: float, N: float) -> float:
        """Manifold pressure derivative, Pa/s."""
        nonnegative("manifold pressure", P_m)
        finite("engine speed", N)
        return self.k_m * (self.throttle_flow(theta) * self.pressure_factor(P_m)
                           - self.port_flow(P_m, N))

    def delay(self, N: float) -> float:
        """Induction-to-power delay, s."""
        return self.en.delay_angle / max(N, self.en.delay_min_speed)

    def indicated_torque(self, m_a: float, N: float, spark: float, afr: float) -> float:
        """The torque regression (module docstring), N.m."""
        en = self.en
        m = finite("cylinder air charge", m_a)
        n = max(finite("engine speed", N), 0.0)
        s = finite("spark advance", spark)
        af = finite("air-fuel ratio", afr)
        return (en.c0 + en.c_ma * m + en.c_af * af + en.c_af2 * af * af
                + en.c_sa * s + en.c_sa2 * s * s + en.c_n * n + en.c_n2 * n * n
                + en.c_nsa * n * s + en.c_sama * s * m + en.c_sa2ma * s * s * m)

    def torque_per_charge(self, spark: float) -> float:
        """dT/dm_a of the torque regression at spark advance ``spark``, N.m/g."""
        en = self.en
        return en.c_ma + en.c_sama * spark + en.c_sa2ma * spark * spark

    def steady_manifold_pressure(self, theta: float, N: float) -> float:
        """P_m where throttle flow equals port flow (bisection)."""
        f = self.throttle_flow(theta)
        lo, hi = 0.0, self.en.P_amb
        for _ in range(200):
            mid = 0.5 * (lo + hi)
            if f * self.pressure_factor(mid) - self.port_flow(mid, N) > 0.0:
                lo = mid
            else:
                hi = mid
        return 0.5 * (lo + hi)

    def steady_torque(self, theta: float, N: float, spark: float | None = None,
                      afr: float | None = None) -> float:
        """Steady-state engine torque at throttle theta (deg) and speed N
        (rad/s), N.m."""
        P_m = self.steady_manifold_pressure(theta, N)
        return self.indicated_torque(
            self.charge(P_m, N), N,
            self.en.spark_advance if spark is None else spark,
            self.en.air_fuel_ratio if afr is None else afr)
