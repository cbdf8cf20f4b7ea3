"""Shaft-torque observer and speed pickups (chapter 5: where torque
transducers are impractical, estimate T_S and dT_S/dt from speed
measurements).  Standard library only: the Controller FMU carries it.

:class:`SpeedPickup` models a toothed wheel with a pickup whose edges are
time-stamped by a timer: the speed is 2 pi / teeth over the last tooth
period, so it is quantized by the timer, averaged over a tooth and as old as
the last edge; optional timing noise (seeded).

:class:`ShaftTorqueObserver` estimates (w_CR, T_S, w_V) from the measured
w_CR and w_V with the controller's own model: eq. 2.3.3 for the shaft,
dT_S/dt = k (R_D w_CR - w_V), the carrier's equation of the current phase
(4.1.1.13 in the torque phase, 4.1.2.2 in the inertia phase, through the
controller's ``rates``) and the vehicle (I_V dw_V/dt = T_S - T_L).  T_S is
strongly observable from w_CR's dynamics (c_S R_D = 9.6 rad/s^2 per N.m),
not from the twist rate alone (R_D w_CR - w_V is 1e-4 of either speed).
The gains place the error poles of the carrier-shaft pair at -p (double)
and correct w_V at rate q.
"""
from __future__ import annotations

import math
import random


class SpeedPickup:
    """A toothed wheel: ``teeth`` per revolution, edges time-stamped to
    ``resolution`` s, each edge's time off by a Gaussian ``jitter`` s
    (seeded per edge, so the pickup's state is plain data).
    ``update(state, t, w)`` gives it the true speed at t (linear since the
    last update) and returns the measured speed; ``state`` (a dict, from
    :meth:`new_state`) is the controller's to save."""

    def __init__(self, teeth: int, resolution: float = 1e-6, jitter: float = 0.0, seed: int = 0):
        if teeth < 1 or resolution <= 0.0 or jitter < 0.0:
            raise ValueError(f"speed pickup: teeth >= 1, resolution > 0, jitter >= 0 "
                             f"(got {teeth}, {resolution}, {jitter})")
        self.pitch = 2.0 * math.pi / teeth
        self.res = resolution
        self.jitter = jitter
        self.seed = seed

    @staticmethod
    def new_state() -> dict:
        return {"t": None, "w": 0.0, "phase": 0.0, "edges": [], "n": 0, "value": None,
                "t_value": None}

    def _stamp(self, t, n):
        if self.jitter:
            t += random.Random(self.seed * 1000003 + n).gauss(0.0, self.jitter)
        return round(t / self.res) * self.res

    def update(self, st: dict, t: float, w: float) -> float:
        if st["t"] is None:
            st.update(t=t, w=w, value=w, t_value=t)
            return w
        t0 = st["t"]
        h = t - t0
        if h > 0.0:
            a = st["w"]
            b = (w - a) / h  # speed linear over the interval
            angle = a * h + 0.5 * b * h * h
            phase = st["phase"]
            while phase + angle >= self.pitch and angle > 0.0:
                need = self.pitch - phase  # angle to the next edge
                if abs(b) < 1e-12:
                    tau = need / a if a > 0.0 else h
                else:  # a tau + b tau^2 / 2 = need
                    tau = (-a + math.sqrt(max(a * a + 2.0 * b * need, 0.0))) / b
                tau = min(max(tau, 0.0), h)
                st["n"] += 1
                st["edges"] = (st["edges"] + [self._stamp(t0 + tau, st["n"])])[-2:]
                angle -= need
                phase = 0.0
                t0 += tau
                h -= tau
                a += b * tau
            st["phase"] = phase + max(angle, 0.0)
        st["t"], st["w"] = t, w
        e = st["edges"]
        if len(e) == 2 and e[1] > e[0]:
            st["value"] = self.pitch / (e[1] - e[0])
            st["t_value"] = 0.5 * (e[0] + e[1])  # the mean speed of that tooth period
        return st["value"]

    @staticmethod
    def age(st: dict, t: float) -> float:
        """How old the measured speed is at t: from the middle of the tooth
        period it averages, s."""
        return t - st["t_value"] if st["t_value"] is not None else 0.0


class ShaftTorqueObserver:
    """(w_CR, T_S, w_V) estimated from measured w_CR and w_V and the
    commands (see the module).  ``rates(T_S, T_eng, T_C2) -> dw_CR`` is the
    controller's model of the current phase."""

    def __init__(self, k: float, R_D: float, I_V: float, g: float, p: float = 300.0,
                 q: float = 50.0):
        self.k, self.R_D, self.I_V = k, R_D, I_V
        self.set_gains(g, p, q)

    def set_gains(self, g: float, p: float = None, q: float = None):
        """Gains for the carrier's sensitivity g = -d(dw_CR/dt)/dT_S of the
        phase: the error of (w_CR, T_S) has the double pole -p."""
        self.p = p if p is not None else self.p
        self.q = q if q is not None else self.q
        self.l1 = 2.0 * self.p
        self.l2 = self.k * self.R_D - self.p * self.p / g  # T_S correction per rad/s

    def step(self, x: list, h: float, dw_CR_model: float, T_L: float, y_CR: float,
             y_V: float) -> list:
        """One sample from the estimate ``x`` = [w_CR, T_S, w_V]: predict with
        the model over h, correct with the measured speeds; the new estimate.
        ``dw_CR_model`` the carrier's acceleration at x under the commands in
        effect."""
        w_CR, T_S, w_V = x
        e_CR, e_V = y_CR - w_CR, y_V - w_V
        dT_S = self.k * (self.R_D * w_CR - w_V)
        w_CR += h * (dw_CR_model + self.l1 * e_CR)
        T_S += h * (dT_S + self.l2 * e_CR)
        w_V += h * ((x[1] - T_L) / self.I_V + self.q * e_V)
        return [w_CR, T_S, w_V]

    def rate(self, x: list) -> float:
        """dT_S/dt of the estimate (eq. 2.3.3)."""
        return self.k * (self.R_D * x[0] - x[2])
