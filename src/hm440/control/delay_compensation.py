"""Measurements carried over the delays of a sampled loop, for the
chapter-4 controller (:class:`hm440.control.sliding_mode.ClosedLoop12Controller`
mixes this in): the engine path's delay estimated from the command history,
measurements a communication step old carried forward with the shift model
and the commands that acted, and the shaft-torque observer on speed pickups.

Standard library only.
"""
from __future__ import annotations

import math

from .schedule import INERTIA_PHASE, TORQUE_PHASE


class DelayCompensation:
    """Uses the controller's ``s`` (its state), ``cl`` (closed-loop
    parameters), ``_advance`` and ``_rates`` (the shift model), and with an
    observer ``observer``, ``pickup``, ``pickup_V``, ``road`` and ``g``."""

    def _T_C2_at(self, t):
        """The C2 torque acting at t: the torque phase's ramp, else the last command."""
        s = self.s
        if s.phase == TORQUE_PHASE:
            return self.cl.T_C2_rate * max(t - s.t0, 0.0)
        return s.T_C2

    def _C2_command(self, offset: int, t: float) -> float:
        """The C2 torque commanded ``offset`` decisions ago (1: the last), in
        effect from then for a sample; before the history, :meth:`_T_C2_at`."""
        hist = self.s.hist_C2
        if offset > len(hist):
            return self._T_C2_at(t)
        return hist[-offset]

    def _command(self, offset: int) -> float:
        """The engine torque commanded ``offset`` decisions ago (1: the last)."""
        hist = self.s.hist
        if not hist:
            return self.s.T_eng
        return hist[-min(offset, len(hist))]

    def _predict(self, m: dict, t: float, age: float, lead: int = 0) -> dict:
        """The measurements ``m``, taken ``age`` seconds before t, carried
        forward to t + lead samples with the model and the engine torque
        that acted in each interval: the command of ``d_T`` decisions before
        it, d_T the engine path's delay that :meth:`_estimate_delay` finds.
        A measurement a communication step old (a Jacobi master) or an engine
        torque arriving a step late (a Jacobi master passes it through the
        Engine FMU) fed to the 380 rad/s shaft-torque loop as if current costs
        the loop its phase margin (unstable at 2 ms)."""
        s = self.s
        if s.phase not in (TORQUE_PHASE, INERTIA_PHASE):
            return m
        h = s.h or self.cl.sample_time
        n_m = int(round(age / h)) if h > 0.0 else 0
        d = s.d_T
        t_m = t - age
        rest = age - n_m * h  # a measurement age that is not whole samples
        if rest > 0.0:
            m = self._advance(m, rest, self._command(n_m + d + 1),
                              self._C2_command(n_m + 1, t_m))
            t_m += rest
        for i in range(n_m):  # the past: measured instant to now, the commands then
            m = self._advance(m, h, self._command(n_m - i + d),
                              self._C2_command(n_m - i, t_m + i * h))
        for i in range(lead):  # the future: commands already on their way
            m = self._advance(m, h, self._command(d - i), self._T_C2_at(t + i * h))
        return m

    def _observe(self, t: float, m: dict) -> tuple[float, float]:
        """T_S and dT_S/dt from the shaft-torque observer on the speed pickups
        (closed_loop.observer): the pickups measure w_CR and w_V at t; the
        estimate is carried over the last sample with the model and the
        commands in effect, then corrected.  At the first decision the
        estimate starts from the plant (the observer has run through the
        steady drive before the shift)."""
        s, ob = self.s, self.observer
        if s.pickups is None:
            s.pickups = {"w_CR": self.pickup.new_state(), "w_V": self.pickup_V.new_state()}
        y_CR = self.pickup.update(s.pickups["w_CR"], t, m["w_CR"])
        y_V = self.pickup_V.update(s.pickups["w_V"], t, m["w_V"])
        if s.obs_x is None or s.t_last is None:
            s.obs_x = [m["w_CR"], m["T_S"], m["w_V"]]
            return m["T_S"], m["dT_S"]
        h = t - s.t_last
        phase = INERTIA_PHASE if s.phase == INERTIA_PHASE else TORQUE_PHASE
        # the same T_S correction per rad/s of carrier speed error in both
        # phases (p^2/g fixed): the torque phase's weak coupling (the whole
        # 1st-gear drivetrain on the carrier) gets the slower pole
        g = self.g[phase]
        ob.set_gains(g, self.cl.observer_pole * math.sqrt(g / self.g[INERTIA_PHASE]))
        x = s.obs_x
        dw_CR = self._rates({"T_S": x[1]}, self._command(1 + s.d_T), s.T_C2)[1]
        T_L = self.road.load_magnitude(x[2])
        # a pickup's speed is the mean over its last tooth period: carried to t
        # with the estimate's accelerations
        y_CR += dw_CR * self.pickup.age(s.pickups["w_CR"], t)
        y_V += (x[1] - T_L) / self.road.I_V * self.pickup_V.age(s.pickups["w_V"], t)
        s.obs_x = ob.step(x, h, dw_CR, T_L, y_CR, y_V)
        return s.obs_x[1], ob.rate(s.obs_x)

    def _estimate_delay(self, t: float, meas: dict, age: float):
        """d_T, the engine path's delay in samples: the offset in the command
        history that the engine torque the transmission applied (measured
        T_E) matches best, scored with forgetting while the commands vary."""
        s = self.s
        h = s.h or self.cl.sample_time
        T_E = meas.get("T_E")
        hist = s.hist
        if T_E is None or h <= 0.0 or len(hist) < 5:
            return
        n_m = int(round(age / h))
        if max(hist[-5:]) - min(hist[-5:]) < 1.0:
            return  # constant commands: any delay fits
        sc = s.delay_score
        scored = [d for d in range(len(sc)) if n_m + 1 + d <= len(hist)]  # offsets held
        for d in scored:
            sc[d] = 0.8 * sc[d] + 0.2 * abs(float(T_E) - hist[-(n_m + 1 + d)])
        best = min(scored, key=lambda d: (sc[d], d))
        # an engine torque that is a delayed copy of the commands (matched to
        # 1e-6 of them: a transport delay, a master's one-step lag) sets the
        # delay, up to 5 samples; one that follows them through a lag is
        # approximated by at most 2 samples (predicting a 5 ms lag as a 5-sample
        # delay costs |eps1| 62 % of T_S; as 2 samples, 0.012 %)
        if sc[best] > 1e-6 * max(abs(x) for x in hist[-5:]):
            best = min((d for d in scored if d <= 2), key=lambda d: (sc[d], d))
        if best != s.d_T and sc[best] < 0.5 * sc[s.d_T]:
            if best:  # (a master's lag or a transport delay: handled as designed)
                self.s.note.append(f"t = {t:.4f} s: the engine torque arrives {best} "
                                   "sample(s) after its command: predicting over that delay")
            s.d_T = best

    def _advance(self, m: dict, dt: float, T_eng: float, T_C2: float) -> dict:
        """The measurements ``m`` carried forward by dt with the model and the
        torques (T_eng, T_C2) acting over it (second order in dt)."""
        dw_T, dw_CR = self._rates(m, T_eng, T_C2)
        p = dict(m)
        p["T_S"], p["dT_S"] = self._shaft_ahead(m, dt, dw_CR)
        p["w_T"] = m["w_T"] + dt * dw_T
        p["w_CR"] = m["w_CR"] + dt * dw_CR
        p["slip_C2"] = m["slip_C2"] + dt * (dw_T - self.model.G_2 * dw_CR)  # = dw_t, B12 locked
        p["w_V"] = m["w_V"] + dt * m["dw_V"]
        return p
