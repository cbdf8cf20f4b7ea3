"""What the sliding-mode controllers share (chapter 4 and the engine-limited
plans, :mod:`hm440.control.sliding_mode` and :mod:`hm440.control.upshift`):
the boundary-layer saturation of eq. 4.1.1.8, the phase of eq. 4.2.4,
quintic segments, the engine-limited T_SD, and the law pieces both apply
(:class:`SlidingModeLaws`).  Standard library only."""
from __future__ import annotations

import math

from ..physics import friction as fr
from ..physics.checks import finite


def sat(s: float, phi: float) -> float:
    """Sat of eq. 4.1.1.8 with the boundary layer phi."""
    return s / phi if abs(s) < phi else math.copysign(1.0, s)


def quintic(y0, dy0, ddy0, y1, dy1, ddy1, D):
    """Coefficients c0..c5 of y(tau) = sum c_i tau^i that meets value, slope
    and curvature at tau = 0 and tau = D (the engine-limited inertia phase's
    T_SD; ours)."""
    c0, c1, c2 = y0, dy0, 0.5 * ddy0
    h = y1 - (c0 + c1 * D + c2 * D * D)
    hd = dy1 - (c1 + 2.0 * c2 * D)
    hdd = ddy1 - 2.0 * c2
    c3 = (20.0 * h - 8.0 * hd * D + hdd * D * D) / (2.0 * D ** 3)
    c4 = (-30.0 * h + 14.0 * hd * D - 2.0 * hdd * D * D) / (2.0 * D ** 4)
    c5 = (12.0 * h - 6.0 * hd * D + hdd * D * D) / (2.0 * D ** 5)
    return [c0, c1, c2, c3, c4, c5]


def _progress(tau, phi, delta, A, dw_t1):
    """(g, dg/dtau, d2g/dtau2) of g = 1 - dw_tD/dw_t1, the fraction of the
    slip dw_t1 removed tau after t1 along eq. 4.2.4 (0 at t1, 1 at the end)."""
    theta = math.pi * tau / delta + phi
    if theta >= math.pi:
        return 1.0, 0.0, 0.0
    k = math.pi / delta
    a = 0.5 * A / dw_t1
    return 1.0 - a * (1.0 + math.cos(theta)), a * math.sin(theta) * k, a * math.cos(theta) * k * k


def slip_progress(s, tau):
    """(g, dg/dtau, d2g/dtau2) of the fraction of the slip s.x1 removed tau
    after t1: along the polynomial s.slip_plan (in tau; all removed from s.D
    on) where the state has one, else eq. 4.2.4's cosine (s.phi, s.delta,
    s.A)."""
    if s.slip_plan:
        if tau >= s.D:
            return 1.0, 0.0, 0.0
        y, dy, ddy = poly3(s.slip_plan, tau)
        return 1.0 - y / s.x1, -dy / s.x1, -ddy / s.x1
    return _progress(tau, s.phi, s.delta, s.A, s.x1)


def poly3(c, tau):
    """(y, dy/dtau, d2y/dtau2) of the polynomial sum c_i tau^i."""
    y = dy = ddy = 0.0
    for i in range(len(c) - 1, -1, -1):
        ddy = ddy * tau + 2.0 * dy
        dy = dy * tau + y
        y = y * tau + c[i]
    return y, dy, ddy


class PhaseError(ValueError):
    """No phase phi meets the turbine deceleration at t1 (eq. 4.1.2.18)."""


def solve_phase(dw_t1: float, ddw_t1: float, shift_time: float, clip: bool = False):
    """phi, Delta and the amplitude A of eq. 4.2.4 such that
    dw_tD(t1) = dw_t1 (4.1.2.13), d(dw_tD)/dt(t1) = ddw_t1 (4.1.2.18) and
    dw_tD reaches zero with zero slope after shift_time (4.1.2.14, 4.1.2.19).

    With theta = pi (t - t1)/Delta + phi: zero at theta = pi gives
    Delta = shift_time / (1 - phi/pi); A = 2 dw_t1 / (1 + cos phi); the slope
    at t1 is -(A/2) sin(phi) pi/Delta = -dw_t1 (pi - phi) tan(phi/2) / shift_time.

    The slope spans (-dw_t1 pi / (2 shift_time), +inf) over phi in
    (-pi, pi/2]: no phi meets a steeper deceleration.  Then PhaseError, or with
    ``clip`` phi = pi/2, the steepest start (the shift still ends at
    shift_time with zero slope; only the start slope differs).
    """
    if dw_t1 <= 0.0:
        raise ValueError(f"turbine speed above its 2nd-gear value must be positive at t1, "
                         f"got {dw_t1!r}")

    def slope(phi):
        return -dw_t1 * (math.pi - phi) * math.tan(0.5 * phi) / shift_time

    lo, hi = -math.pi + 1e-9, math.pi / 2
    f_lo, f_hi = slope(lo) - ddw_t1, slope(hi) - ddw_t1
    if f_lo * f_hi > 0:
        if not clip:
            raise PhaseError(f"no phase phi meets the turbine deceleration {ddw_t1!r} at t1")
        phi = hi
    else:
        for _ in range(200):
            mid = 0.5 * (lo + hi)
            f = slope(mid) - ddw_t1
            if (f > 0) == (f_lo > 0):
                lo, f_lo = mid, f
            else:
                hi = mid
        phi = 0.5 * (lo + hi)
    delta = shift_time / (1.0 - phi / math.pi)
    A = 2.0 * dw_t1 / (1.0 + math.cos(phi))
    return phi, delta, A


def limited_T_SD(s, t):
    """The engine-limited T_SD (ours, after thesis 4.4) at t from a
    controller state ``s`` (t0, t1, plan_tp, D_tp; plan, D, T_S1, T_S_end,
    dT_S_end, phi, delta, A and x1, the slip to remove at t1): the torque
    phase's quintic, then from T_S1 to T_S_end in step with the slip removed,
    T_S1 + (T_S_end - T_S1) g with g = 1 - slip_D/x1 (:func:`slip_progress`; the
    engine's torque rises as its speed falls), plus a quintic that vanishes
    at both ends (it matches the torque phase's slope at t1 and the end slope
    with zero curvature); each continued beyond its end with its end slope.
    Returns (T_SD, dT_SD/dt, d2T_SD/dt2)."""
    if s.t1 is None or t < s.t1:
        tau = t - s.t0
        if tau >= s.D_tp:
            y, dy, _ = poly3(s.plan_tp, s.D_tp)
            return y + dy * (tau - s.D_tp), dy, 0.0
        return poly3(s.plan_tp, tau)
    tau = t - s.t1
    if tau >= s.D:
        return s.T_S_end + s.dT_S_end * (tau - s.D), s.dT_S_end, 0.0
    g = slip_progress(s, tau)
    e = poly3(s.plan, tau)
    dS = s.T_S_end - s.T_S1
    return s.T_S1 + dS * g[0] + e[0], dS * g[1] + e[1], dS * g[2] + e[2]


#: the shaft-torque loop counts as lost when |eps1| exceeds
#: closed_loop.lost_fraction of T_S at LOST_SAMPLES decisions in a row: the
#: measurements or commands are delayed beyond what the predictor carries, or
#: the plant is beyond what the controller can steer (an engine at its limits,
#: an open converter), and feedback would only drive the plant further off.
#: The shift is then completed open loop (the on-coming pressure ramped to
#: line pressure as the open-loop profile ramps it; the engine torque the
#: driver's, or for the 1-2 controller held), with one warning; the shift is
#: never left half done.
LOST_SAMPLES = 3
#: a shift's loop is said to track poorly (one warning a shift) when |eps1|
#: exceeds this fraction of T_S at LOST_SAMPLES decisions in a row: every run
#: within the controllers' margin stays below 0.2 %
POOR_FRACTION = 0.01
#: a cut of the engine torque to its limits is warned of beyond this fraction
#: of the engine's range (torque_max - torque_min); every cut is counted
CUT_TOLERANCE = 0.01


class SlidingModeLaws:
    """The pieces of the sliding-mode laws both controllers apply.  The
    controller provides ``s`` (its state: warn, log, n_clipped, h, mu_ratio),
    ``cl`` (closed_loop parameters), ``k`` and ``c`` (shaft stiffness and
    damping), ``R_D``, ``elem`` (the
    on-coming clutch), ``friction``, ``p_line``, :meth:`desired_T_S` and
    ``limit_label`` (its warnings' prefix), ``p_on_line`` (the on-coming
    element's line pressure) and ``ramp_rate`` (its open-loop profile's).
    The state also holds ``n_lost``, ``fallback``, ``t_fb`` and ``p_fb``."""

    limit_label = ""

    def _warn(self, t, msg):
        self.s.warn.append(f"t = {t:.4f} s: {msg}")
        self.s.log.append((t, "warning"))

    def _loop_lost(self, e1, T_S) -> bool:
        """|eps1| beyond closed_loop.lost_fraction of |T_S| at LOST_SAMPLES
        decisions in a row (counted in the state's ``n_lost``)."""
        s = self.s
        s.n_lost = s.n_lost + 1 if abs(e1) > self.cl.lost_fraction * abs(T_S) else 0
        return s.n_lost >= LOST_SAMPLES

    def _delays(self, age) -> str:
        """What the controller assumes of the measurements' age and the
        commands' delay, for its warnings."""
        return f"measurements {1e3 * age:g} ms old"

    def _check_tracking(self, t, e1, T_S, age):
        """One warning a shift when |eps1| has stayed beyond POOR_FRACTION of
        |T_S| for LOST_SAMPLES decisions (counted in ``n_poor``): the loop
        holds but does not track as designed."""
        s = self.s
        s.n_poor = s.n_poor + 1 if abs(e1) > POOR_FRACTION * abs(T_S) else 0
        if s.n_poor < LOST_SAMPLES or s.poor_warned:
            return
        s.poor_warned = True
        self._warn(t, f"{self.limit_label}the shaft-torque loop tracks poorly (|eps1| = "
                      f"{abs(e1):.1f} N.m, {100 * abs(e1) / max(abs(T_S), 1e-9):.1f} % of T_S, "
                      f"{s.n_poor} decisions in a row; {self._delays(age)}): the measurements or "
                      "commands arrive later than the controller carries, or the plant is off its model "
                      "(an engine at its limits, a clutch or valve slower than modelled); the "
                      "loop stays closed")

    def _lost_message(self, e1, T_S, age) -> str:
        """The warning's account of a lost loop."""
        return (f"the shaft-torque loop is lost (|eps1| = {abs(e1):.0f} N.m, "
                f"{100 * abs(e1) / max(abs(T_S), 1e-9):.0f} % of T_S, {self.s.n_lost} "
                f"decisions in a row; {self._delays(age)}): the measurements or commands arrive "
                "later than the controller's margin, or the plant does not follow its "
                "model (an engine at its limits, an open converter)")

    def _fall_back(self, t):
        """The closed loop given up at t: from here the shift is completed on
        the open-loop profile (:meth:`_completion_pressure`)."""
        s = self.s
        s.fallback, s.t_fb = True, t
        s.p_fb = s.hist_p[-1] if s.hist_p else 0.0
        s.log += [(t, "fallback"), (t, "end")]

    def _completion_pressure(self, t) -> float:
        """The on-coming pressure once the shift is over: line pressure
        (``p_on_line``); after a lost loop, as the open-loop profile: a ramp
        (``ramp_rate``, open_loop.profile_12/23/34.rate) from the last
        command at the fallback up to line pressure, and line pressure once
        the element has been seen locked (:meth:`_seen_locked`; a step to
        line pressure at a large slip is a jerk the loop was there to avoid;
        a profile without a ramp, rate 0: line pressure at once)."""
        s = self.s
        if not s.fallback or self.ramp_rate <= 0.0:
            return self.p_on_line
        return min(self.p_on_line, s.p_fb + self.ramp_rate * (t - s.t_fb))

    def _seen_locked(self, locked: bool):
        """At a decision after a lost loop: the on-coming element measured
        ``locked`` holds line pressure from here on (the ramp restarted there)."""
        if self.s.fallback and locked:
            self.s.p_fb = self.p_on_line

    def _torque_loop(self, t, m):
        """The T_S tracking term of 4.1.1.12: w_V' + (1/k)(d2T_SD - l1 e1' - n1 Sat(S1)).
        Returns (v, T_SD, e1), e1 = T_S - T_SD.

        On a damped shaft (``c`` > 0: T_S = T_k + c x, T_k' = k x, x = R_D
        w_CR - w_V, docs/modelling.md "Damped vehicle") T_S follows the
        commands at once through c x' (its relative degree is one, and a
        second-order law on it, sampled, is unstable); the law then tracks
        the spring's torque T_k = T_S - c x, whose relative degree stays two
        (T_k'' = k (R_D w_CR' - w_V')), along T_kD with T_kD + (c/k) T_kD' =
        T_SD (to second order in c/k): T_kD = T_SD - (c/k) T_SD' + (c/k)^2
        T_SD'', T_kD' = T_SD' - (c/k) T_SD'', T_kD'' = T_SD''.  Undamped (c
        = 0) T_k is T_S: the thesis's law."""
        T_SD, dT_SD, d2 = self.desired_T_S(t)
        e1 = m["T_S"] - T_SD
        if self.c > 0.0:
            tau = self.c / self.k
            x = self._twist_rate(m)
            ek = m["T_S"] - self.c * x - (T_SD - tau * dT_SD + tau * tau * d2)
            dek = self.k * x - (dT_SD - tau * d2)
        else:
            ek, dek = e1, m["dT_S"] - dT_SD
        S1 = dek + self.cl.lambda1 * ek
        v = m["dw_V"] + (d2 - self.cl.lambda1 * dek - self.cl.eta1 * sat(S1, self.cl.phi1)) / self.k
        return v, T_SD, e1

    def _twist_rate(self, m) -> float:
        """x = R_D w_CR - w_V, the shaft's twist rate, from the measurements."""
        return self.R_D * finite("w_CR", m["w_CR"]) - finite("wheel_speed", m["w_V"])

    def _shaft_ahead(self, m, dt, dw_CR):
        """(T_S, dT_S/dt) dt ahead of the measurements ``m`` with the carrier
        accelerating at dw_CR (the model's, for the commands acting over dt),
        second order in dt.  Undamped, T_S'' = k (R_D dw_CR - w_V'') (eq.
        2.3.3 differentiated).  Damped (c > 0) the spring's torque T_k = T_S
        - c x and the twist rate x = R_D w_CR - w_V are carried forward
        (T_k' = k x, x' = R_D dw_CR - w_V''), not the measured dT_S: that one
        holds c x' of the commands before, which dt later no longer act."""
        dx = self.R_D * dw_CR - m["dw_V"]
        if self.c > 0.0:
            x = self._twist_rate(m)
            T_k = m["T_S"] - self.c * x
            x1 = x + dt * dx
            return T_k + dt * self.k * (x + 0.5 * dt * dx) + self.c * x1, self.k * x1 + self.c * dx
        ddT_S = self.k * dx
        return m["T_S"] + dt * (m["dT_S"] + 0.5 * dt * ddT_S), m["dT_S"] + dt * ddT_S

    def _pressure(self, T_on, slip, slip_rate=0.0, slip_acc=0.0):
        """The on-coming pressure for T_on (eq. 2.2.3.1 with "Clutch torque"): mu(slip)
        averaged over the coming sample along slip + slip_rate tau + slip_acc
        tau^2 / 2 (Simpson, 4 intervals), the friction estimate applied.  Near
        the end of the inertia phase the slip falls by 1 rad/s per sample while
        mu rises by 1e-3 per rad/s, and the small carrier inertia turns each
        N.m of T_C2 error into 160 kN.m/s^2 of d2T_S/dt2: holding mu(slip(t))
        over the sample is a bias the thesis's continuous controller did not
        have.  Continuous (sample time 0): mu at the slip itself.  The
        result is capped at 4 line pressures."""
        # the sample interval seen (a 2 ms master), else the nominal; 0: continuous
        h = self.cl.sample_time and (self.s.h or self.cl.sample_time)
        if not h:
            g = fr.geometry_factor(self.elem, fr.mu(slip, self.friction)) * self.s.mu_ratio
            return min(max(T_on, 0.0) / g, 4.0 * self.p_line)
        g = 0.0
        for i, wi in enumerate((1, 4, 2, 4, 1)):
            tau = h * i / 4
            s_tau = slip + slip_rate * tau + 0.5 * slip_acc * tau * tau
            g += wi * fr.geometry_factor(self.elem, fr.mu(s_tau, self.friction))
        g *= self.s.mu_ratio / 12.0
        return min(max(T_on, 0.0) / g, 4.0 * self.p_line)

    def _cut_to_limits(self, t, T_eng, m):
        """The engine-limited commands stay within what the engine can do now
        (torque_min, torque_max as measured): a law asking beyond is cut there
        (counted; a warning at the first cut of a shift beyond CUT_TOLERANCE
        of the engine's range: a plan that ends on the air path's torque has
        its feedback ask a fraction of a N.m beyond it, which is no news)."""
        lo, hi = m["T_min"], m["T_max"]
        if lo <= T_eng <= hi:
            return T_eng
        cut = min(max(T_eng, lo), hi)
        s = self.s
        s.n_clipped += 1
        if not s.cut_warned and abs(T_eng - cut) > CUT_TOLERANCE * (hi - lo):
            s.cut_warned = True
            self._warn(t, f"{self.limit_label}engine torque {T_eng:.1f} N.m outside the "
                          f"engine's [{lo:.1f}, {hi:.1f}] N.m: cut to the limit")
        return cut
