"""Mean-value engine of docs/modelling.md, "Engine" (3.8 L V6, peak 262 N.m near 2000 rpm).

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
        deg, 0-90): MAX TC(theta) (Cho-Hedrick) or f(theta) (Crossley-Cook),
        and at least the closed plate's leakage, throttle_leak_flow (ours)."""
        th = in_range("throttle angle", theta, 0.0, self.en.throttle_max)
        if self.en.throttle_model == "cho_hedrick":
            if th >= 79.46:
                f = self.en.throttle_max_flow
            else:
                f = self.en.throttle_max_flow * (1.0 - math.cos(math.radians(1.14459 * th - 1.06)))
        else:
            c = self.en.throttle_flow
            f = 1e-3 * (c[0] + th * (c[1] + th * (c[2] + th * c[3])))
        return max(f, self.en.throttle_leak_flow)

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

    def fuel_rate(self, P_m: float, N: float, afr: float, theta: float) -> float:
        """kg/s of fuel: the port air flow over the air-fuel ratio, times
        :meth:`fuel_factor` (the rev limiter and the closed-throttle cut-off)."""
        return self.port_flow(P_m, N) / afr * self.fuel_factor(N, theta)

    def charge(self, P_m: float, N: float) -> float:
        """m_a, g of air per cylinder per intake event."""
        en = self.en
        return 1e3 * self.eta_v(max(N, 0.0)) * en.V_d / en.n_cyl * P_m / (en.R_air * en.T_m)

    def dP_m(self, P_m: float, theta: float, N: float, idle_air: float = 0.0) -> float:
        """Manifold pressure derivative, Pa/s; ``idle_air`` the bypass valve's
        opening (0-1), whose flow idle_max_flow follows the throttle's
        pressure-ratio law."""
        nonnegative("manifold pressure", P_m)
        finite("engine speed", N)
        inflow = self.throttle_flow(theta) + idle_air * self.en.idle_max_flow
        return self.k_m * (inflow * self.pressure_factor(P_m) - self.port_flow(P_m, N))

    def _idle_u(self, x_I, N, theta):
        en = self.en
        base = en.idle_base if theta <= en.idle_throttle else 0.0
        return base + en.idle_kp * (en.idle_speed - N) + x_I

    def decel_opening(self, N: float, theta: float) -> float:
        """The throttle follower's floor of the bypass opening: with the
        throttle closed, idle_decel_opening from idle_decel_speed, linearly
        less to none at idle_speed (none at all with the throttle open)."""
        en = self.en
        if theta > en.idle_throttle or N <= en.idle_speed:
            return 0.0
        if N >= en.idle_decel_speed:
            return en.idle_decel_opening
        return en.idle_decel_opening * (N - en.idle_speed) / (en.idle_decel_speed - en.idle_speed)

    def idle_opening(self, x_I: float, N: float, theta: float) -> float:
        """Bypass opening u = clamp(max(base + kp (N_idle - N) + x_I, follower),
        0, 1) of the idle-speed controller, base = idle_base with the throttle
        closed, follower :meth:`decel_opening`."""
        u = max(self._idle_u(x_I, N, theta), self.decel_opening(N, theta))
        return min(max(u, 0.0), 1.0)

    def idle_rate(self, x_I: float, N: float, theta: float) -> float:
        """dx_I/dt = ki (N_idle - N), stopped while the valve is saturated in
        the direction the error pushes, or held by the throttle follower
        (conditional-integration anti-windup: the PI does not wind down while
        it is not in control)."""
        en = self.en
        e = en.idle_speed - N
        u = self._idle_u(x_I, N, theta)
        if (u >= 1.0 and e > 0.0) or (u <= max(0.0, self.decel_opening(N, theta)) and e < 0.0):
            return 0.0
        return en.idle_ki * e

    def fired_spark(self, spark: float, N: float, theta: float) -> float:
        """The spark advance fired, deg: ``spark`` with the throttle open;
        with it closed (at or below idle_throttle) the idle spark reserve,
        spark + clamp(k (N_idle - N), -R, 2 R) - R (R idle_spark_retard, k
        idle_spark_gain), the idle-speed control's fast torque path, times
        :meth:`fuel_factor` (no fuel, no firing: under the deceleration
        cut-off the regression's spark terms stay at the input spark)."""
        en = self.en
        if theta > en.idle_throttle:
            return spark
        R = en.idle_spark_retard
        offset = min(max(en.idle_spark_gain * (en.idle_speed - N), -R), 2.0 * R) - R
        return spark + self.fuel_factor(N, theta) * offset

    def combustion_factor(self, N: float, theta: float) -> float:
        """0 at standstill (and backwards), 1 from fire_speed: smoothstep;
        times the fuel factor."""
        x = N / self.en.fire_speed
        if x <= 0.0:
            return 0.0
        if x >= 1.0:
            return self.fuel_factor(N, theta)
        return x * x * (3.0 - 2.0 * x)

    @staticmethod
    def _fade(N: float, lo: float, hi: float) -> float:
        """1 up to lo, 0 from hi, linear between (a step at lo when hi <= lo)."""
        if N <= lo:
            return 1.0
        if N >= hi:
            return 0.0
        return (hi - N) / (hi - lo)

    def fuel_factor(self, N: float, theta: float) -> float:
        """The fraction of intake events fuelled: the rev limiter's cut-off
        (rev_limit to rev_cut) and, with the throttle closed (at or below
        idle_throttle), the deceleration cut-off (fuel_resume_speed to
        fuel_cut_speed)."""
        en = self.en
        f = self._fade(N, en.rev_limit, en.rev_cut)
        if theta <= en.idle_throttle:
            f *= self._fade(N, en.fuel_resume_speed, en.fuel_cut_speed)
        return f

    def brake_torque(self, m_a: float, N: float, spark: float, afr: float, theta: float) -> float:
        """Engine torque at the crank at throttle ``theta``: the regression
        split into its air part (dT/dm_a m_a, scaled by
        :meth:`combustion_factor`) and its air-free part
        (friction and pumping, negative, evaluated at |N| and scaled by
        tanh(N / drag_speed): opposes rotation, zero at standstill).  Equal to
        the regression (:meth:`indicated_torque`) within 1e-5 N.m above 400 rpm."""
        n = finite("engine speed", N)
        motoring = self.indicated_torque(0.0, abs(n), spark, afr)
        air = self.indicated_torque(m_a, abs(n), spark, afr) - motoring
        return (self.combustion_factor(n, theta) * air
                + math.tanh(n / self.en.drag_speed) * motoring)

    def motoring_torque(self, N: float, spark: float, afr: float) -> float:
        """:meth:`brake_torque` without air (friction and pumping), to the
        bit: its air part is exactly zero then."""
        n = finite("engine speed", N)
        return math.tanh(n / self.en.drag_speed) * self.indicated_torque(0.0, abs(n), spark, afr)

    def starter(self, N: float) -> float:
        """Starter torque at speed N (while ``start`` is on), N.m."""
        en = self.en
        return en.starter_torque * max(0.0, 1.0 - N / en.starter_speed)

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

    def steady_manifold_pressure(self, theta: float, N: float, idle_air: float | None = None) -> float:
        """P_m where throttle (and idle air) flow equals port flow (bisection);
        idle_air default: the idle controller's opening at N with x_I = 0."""
        u = self.idle_opening(0.0, N, theta) if idle_air is None else idle_air
        f = self.throttle_flow(theta) + u * self.en.idle_max_flow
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
