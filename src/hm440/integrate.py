"""Fixed-step RK4 for hybrid (mode-switching) systems, docs/modelling.md, "Integration".

The mode is decided at the start of each step (thesis chapter 3: "at the
start of each time step, a check is performed to determine the mode of
operation").  Within the step the mode is frozen.  A guard function (a slip
speed) that changes sign inside the step is an event: the step is cut at the
crossing, located by the Illinois variant of regula falsi on the RK4 step
length, the system's event handler runs there (lock-up with a
momentum-preserving projection), the mode is decided again and the rest of
the step is taken.

A system provides the protocol :class:`HybridSystem` (the models of
:mod:`hm440.models` do; the integrator owns it).  Standard library only.
"""
from __future__ import annotations

import math
from typing import Protocol

#: the crossing is located to this fraction of a second
EVENT_TIME_TOL = 1e-13
MAX_EVENTS_PER_STEP = 64


class HybridSystem(Protocol):
    """What :func:`hybrid_step` needs of a system."""

    def derivatives(self, t: float, x: list, mode) -> list:
        """dx/dt with the mode frozen."""

    def select_mode(self, t: float, x: list, mode):
        """The mode at a step start."""

    def guards(self, t: float, x: list, mode) -> dict:
        """{key: value}: a sign change within the step is an event."""

    def guard_values(self, t: float, x: list, mode, keys) -> dict:
        """The guards ``keys`` at (t, x)."""

    def on_event(self, t: float, x: list, mode, keys):
        """(x, mode) after the events ``keys`` at t."""

    def after_step(self, t: float, x: list, mode) -> None:
        """Bookkeeping at each (sub)step end."""


class Continuous:
    """The discrete half of :class:`HybridSystem` for a system without modes
    or events (the engine alone): mode None, no guards."""

    def select_mode(self, t, x, mode):
        return None

    def guards(self, t, x, mode):
        return {}

    def guard_values(self, t, x, mode, keys):
        return {}

    def on_event(self, t, x, mode, keys):
        return x, mode

    def after_step(self, t, x, mode):
        pass


class IntegrationError(RuntimeError):
    """The step could not be completed (non-finite state, event storm)."""


def rk4(sys: HybridSystem, t: float, x: list, mode, h: float) -> list:
    """One classical fourth-order Runge-Kutta step of length h."""
    k1 = sys.derivatives(t, x, mode)
    x2 = [a + 0.5 * h * b for a, b in zip(x, k1)]
    k2 = sys.derivatives(t + 0.5 * h, x2, mode)
    x3 = [a + 0.5 * h * b for a, b in zip(x, k2)]
    k3 = sys.derivatives(t + 0.5 * h, x3, mode)
    x4 = [a + h * b for a, b in zip(x, k3)]
    k4 = sys.derivatives(t + h, x4, mode)
    return [a + h / 6.0 * (b + 2.0 * c + 2.0 * d + e)
            for a, b, c, d, e in zip(x, k1, k2, k3, k4)]


def all_finite(x) -> bool:
    """Every value of x finite: their sum is (one C loop; the value by value
    test only when the sum is not, e.g. it overflowed)."""
    s = sum(x)
    return s - s == 0.0 or all(math.isfinite(v) for v in x)


def _crossed(g0: float, g1: float) -> bool:
    return g1 == 0.0 or (g0 > 0.0) != (g1 > 0.0)


def _locate(sys, t, x, mode, h, key, g0, g1):
    """Fraction tau in (0, 1] of the step just past the zero of guard
    ``key`` (Illinois regula falsi on the RK4 step length)."""
    lo, hi, f_lo, f_hi = 0.0, 1.0, g0, g1
    side = 0
    for _ in range(200):
        if (hi - lo) * h <= EVENT_TIME_TOL or f_hi == 0.0:
            break
        tau = hi - f_hi * (hi - lo) / (f_hi - f_lo) if f_hi != f_lo else 0.5 * (lo + hi)
        if not lo < tau < hi:
            tau = 0.5 * (lo + hi)
        xt = rk4(sys, t, x, mode, tau * h)
        f = sys.guard_values(t + tau * h, xt, mode, (key,))[key]
        if _crossed(g0, f):
            hi, f_hi = tau, f
            if side == -1:
                f_lo *= 0.5
            side = -1
        else:
            lo, f_lo = tau, f
            if side == 1:
                f_hi *= 0.5
            side = 1
    return hi


def hybrid_step(sys: HybridSystem, t: float, x: list, mode, h: float):
    """Advance the hybrid system by h.  Returns (x, mode, events) with
    events the list of (time, keys) handled inside the step."""
    if not (h > 0.0 and math.isfinite(h)):
        raise IntegrationError(f"step size must be positive and finite, got {h!r}")
    t_end = t + h
    events = []
    for _ in range(MAX_EVENTS_PER_STEP):
        rem = t_end - t
        mode = sys.select_mode(t, x, mode)
        g0 = sys.guards(t, x, mode)
        x1 = rk4(sys, t, x, mode, rem)
        if not all_finite(x1):
            raise IntegrationError(f"non-finite state at t = {t + rem:.6f} s")
        if not g0:  # no guard: no event
            sys.after_step(t_end, x1, mode)
            return x1, mode, events
        g1 = sys.guard_values(t + rem, x1, mode, tuple(g0))
        crossed = [k for k, a in g0.items() if _crossed(a, g1[k])]
        if not crossed:
            sys.after_step(t_end, x1, mode)
            return x1, mode, events
        taus = {k: _locate(sys, t, x, mode, rem, k, g0[k], g1[k]) for k in crossed}
        tau = min(taus.values())
        xt = rk4(sys, t, x, mode, tau * rem) if tau < 1.0 else x1
        t_ev = t_end if tau >= 1.0 else t + tau * rem
        gt = sys.guard_values(t_ev, xt, mode, tuple(crossed))
        keys = tuple(k for k in crossed if taus[k] <= tau or _crossed(g0[k], gt[k]))
        x, mode = sys.on_event(t_ev, xt, mode, keys)
        events.append((t_ev, keys))
        t = t_ev
        if t_end - t <= EVENT_TIME_TOL:
            sys.after_step(t_end, x, mode)
            return x, mode, events
        sys.after_step(t, x, mode)
    raise IntegrationError(f"more than {MAX_EVENTS_PER_STEP} events in one step at t = {t:.6f} s")


def substeps(h: float, h_max: float) -> int:
    """Number of equal internal steps no longer than h_max that make up h."""
    n = int(math.ceil(h / h_max - 1e-9))
    return max(n, 1)
