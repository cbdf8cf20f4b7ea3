"""The stepping driver of every model (docs/modelling.md, "Integration"): RK4
in internal steps of at most ``h_max`` (1 ms), the mode decided at each step start, a failed step
undone."""
from __future__ import annotations

import math

from ..integrate import IntegrationError, all_finite, hybrid_step, substeps
from ..physics import planetary as pl
from ..params import SPEED_LIMIT
from ..physics.checks import finite

H_MAX = 1e-3
SPEED_NAMES = pl.COORDS  # w_P, w_T, w_SI, w_RR, w_SR, w_CR


def speeds(w0) -> list:
    if isinstance(w0, dict):
        w = [finite(n, w0.get(n, 0.0)) for n in SPEED_NAMES]
    else:
        w = [finite(n, v) for n, v in zip(SPEED_NAMES, w0)]
        if len(w) != 6:
            raise ValueError("six initial speeds are needed (w_P, w_T, w_SI, w_RR, w_SR, w_CR)")
    return w


class Hybrid:
    """The stepping driver every model shares: time ``t``, state vector ``x``,
    discrete ``mode`` and the fixed-step ``advance(h)`` loop over
    :func:`hm440.integrate.hybrid_step`.  A model provides the hybrid-system
    protocol the integrator owns (:class:`hm440.integrate.HybridSystem`).
    ``mode`` is the model's discrete state: a :class:`Mode` (Transmission),
    ``stuck`` at rest (Driveline), ``None`` (Engine: none) or
    ``(Mode, stuck)`` (Powertrain).
    """

    h_max = H_MAX
    #: state slots that are speeds (rad/s), checked against SPEED_LIMIT
    speed_slots: tuple = ()
    #: |speed| above this (95,000 rpm) is no physical state: the step fails
    SPEED_LIMIT = SPEED_LIMIT
    #: what a model class has besides the protocol (set per class below):
    #: the hooks before and after the steps of ``advance`` (the clutch
    #: valves, the delayed torque request), and the bookkeeping a failed
    #: step must put back (the engine's charge history and request, the
    #: clutch pressures)
    _before_advance = _after_advance = None
    _keeps_engine = _keeps_pressures = False

    def __init_subclass__(cls, **kw):
        super().__init_subclass__(**kw)
        # (the plain functions: called with the instance)
        cls._before_advance = staticmethod(getattr(cls, "before_advance", None))
        cls._after_advance = staticmethod(getattr(cls, "after_advance", None))
        cls._keeps_engine = hasattr(cls, "_engine_init")  # (EngineCore)
        cls._keeps_pressures = hasattr(cls, "_init_pressures")  # (ClutchPressures)

    def advance(self, h: float):
        """Advance by h (> 0) in internal RK4 steps of at most h_max.  A step
        that fails (non-finite state, a speed beyond SPEED_LIMIT, an event
        storm) raises and leaves the model as it was before the call."""
        if not (type(h) is float and 0.0 < h < math.inf):  # (the common case passes)
            h = finite("communication step size", h)
            if h <= 0.0:
                raise ValueError(f"communication step size must be positive, got {h!r}")
        n = 1 if h == self.h_max else substeps(h, self.h_max)
        hs = h / n
        t0 = self.t
        self.t_in = t0  # held inputs (and their ramps) apply from the step start
        saved = (self.t, list(self.x), self.mode, len(self.events), self._extra_state())
        try:
            before = self._before_advance  # the held inputs over this step
            if before is not None:
                before(self, h)
            for i in range(n):
                t = t0 + i * hs
                self.x, self.mode, ev = hybrid_step(self, t, self.x, self.mode, hs)
                if ev:
                    self.events.extend(ev)
            self.t = t0 + h
            after = self._after_advance  # delayed inputs that take effect now
            if after is not None:
                after(self)
            if not all_finite(self.x):
                raise IntegrationError(f"non-finite state at t = {self.t:.6f} s")
            slots = self.speed_slots
            if slots and max(map(abs, map(self.x.__getitem__, slots))) > self.SPEED_LIMIT:
                i = max(slots, key=lambda i: abs(self.x[i]))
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
        charge history and delayed request)."""
        engine = None
        if self._keeps_engine:
            engine = (list(self.hist_t), list(self.hist_m), self.torque_request,
                      list(self.req_hist))
        return engine, self.pressures if self._keeps_pressures else None

    def _restore_extra(self, extra):
        engine, pressures = extra
        if engine is not None:
            self.hist_t, self.hist_m, self.torque_request, self.req_hist = engine
        if pressures is not None:
            self.pressures = pressures

    def after_step(self, t, x, mode):
        pass
