"""Open-loop shift control of thesis chapter 3 (docs/modelling.md, "Open-loop shift control").

Throttle 12 deg for the first 3 s, then 70 deg; upshifts when the vehicle
passes 32.3, 52.8 and 70.5 mph.  Each upshift has a torque phase (the
on-coming element takes torque while the off-going one still holds) and an
inertia phase (the off-going element has let go; the turbine falls to its new
synchronous speed); it ends when the on-coming element locks.

* on-coming element: the parametric profile of :class:`hm440.params.OncomingProfile`
  (fill, ramp, line pressure), then line pressure once locked;
* off-going element: C1 (1-2) and C3 (3-4) stay pressurized, their sprags
  overrun; the 1-2 band (2-3) is released when its reaction torque reaches
  zero (the text after Figure 3.1).  C1 is released at the 2-3 command (it is
  not applied in 3rd, Table 2.2.1).

Downshifts (ours; the thesis only shifts up): in gear k the controller
shifts down when the vehicle is slower than the shift map's k-(k-1) line at
the throttle now, to the lowest gear whose line it is below (4-2 and 3-1
skip shifts).  The elements of the gear left that the new one does not apply
are vented over ``shift_map.down_release``; those the new one applies are
applied, at line pressure at once where a sprag carries them (C1, C3: it
takes torque only once the turbine reaches their synchronous speed) and
along ``open_loop.profile_down`` otherwise (the 1-2 band).  The shift ends
when the off-going elements have been vented and let go and the on-coming
ones without a sprag have locked; a sprag's gear may then be overrunning (3rd
and 1st coast freewheeling, as the HM440's do in D).

The controller is sampled: :meth:`OpenLoopController.step` takes the
measurements at a communication point and returns the commands held over the
next step.  Standard library only.
"""
from __future__ import annotations

from ..params import HM440, MPH
from ..physics.checks import finite
from ..physics.elements import ELEMENTS, SPRAG
from .downshift import DownshiftSlipControl, DownState, swap_downshift
from ..physics.gearbox import APPLIED, GEARS, UPSHIFTS

#: shift_phase: none, an upshift's torque and inertia phases, a downshift
NONE, TORQUE_PHASE, INERTIA_PHASE, DOWNSHIFT = 0, 1, 2, 3



def map_speed(shift_map, gear: int, throttle: float, down: bool = False) -> float:
    """mph: the upshift from ``gear`` (``down``: the downshift from it) at
    ``throttle`` on the shift map (:class:`hm440.params.ShiftMap`, linear
    between its points)."""
    xs = shift_map.throttle
    ys = ((None, shift_map.speeds_21, shift_map.speeds_32, shift_map.speeds_43)[gear - 1]
          if down else (shift_map.speeds_12, shift_map.speeds_23, shift_map.speeds_34)[gear - 1])
    if throttle <= xs[0]:
        return ys[0]
    for i in range(1, len(xs)):
        if throttle <= xs[i]:
            f = (throttle - xs[i - 1]) / (xs[i] - xs[i - 1])
            return ys[i - 1] + f * (ys[i] - ys[i - 1])
    return ys[-1]


class SampledController:
    """A controller sampled at communication points.

    ``decide(t, meas, age, state) -> (commands, state)`` is the control law
    as a pure function: the commands at t from measurements ``meas`` taken
    ``age`` seconds earlier (0: at t; one communication step in a Jacobi
    master, where outputs are read before the inputs of the same
    communication point are set), starting from ``state`` (default: the
    controller's own), and the state they lead to; the controller is left
    as it was.  ``commit(state)`` makes a decided state the controller's:
    the Controller FMU outputs a decision when it is read and commits exactly
    that one at fmi2DoStep (the commands the master delivered).
    ``step(t, meas, age)`` decides and commits at once.

    :meth:`_snapshot` / :meth:`_restore` take and put back the state (here
    as the plain data of get_state / set_state)."""

    def _snapshot(self):
        return self.get_state()

    def _restore(self, state):
        self.set_state(state)

    def decide(self, t: float, meas: dict, age: float = 0.0, state=None):
        saved = self._snapshot()
        try:
            if state is not None:
                self._restore(state)
            cmd = self.step(t, meas, age)
            return cmd, self._snapshot()
        finally:
            self._restore(saved)

    def commit(self, state):
        self._restore(state)

    @staticmethod
    def warnings(state) -> list:
        """The warnings of the decision that led to ``state``."""
        return list(state.get("warn", ()))

    @staticmethod
    def notes(state) -> list:
        """The information (not warnings: conditions the controller handles
        as designed) of the decision that led to ``state``."""
        return list(state.get("note", ()))


class OpenLoopController(SampledController):
    """State machine of the open-loop 1-2-3-4 upshifts and the downshifts."""

    def __init__(self, params: HM440, gear: int = 1):
        self.ol = params.open_loop
        self.map = params.shift_map
        self.gear = gear
        self.phase = NONE
        self.shift_start = None
        #: off-going elements already vented in this shift, and the events
        #: (time, event, gear): both immutable (replaced when they change, a
        #: few times per shift), so that a snapshot holds them without a copy
        self.released = frozenset()
        self.offgoing_sign = 0.0
        self.log = ()
        #: a downshift's gear to reach; the last shift's end and direction (+1 up, -1 down)
        self.target = gear
        self.last_end, self.last_dir = None, 0
        #: a closed-loop power-on downshift's state (control/downshift.py), or None
        self.down = None
        self._down_ctl = (DownshiftSlipControl(params)
                          if self.map.downshift_control == "closed" else None)

    def _snapshot(self):
        """The state as a tuple (decide() takes two per decision: no dicts,
        no copies)."""
        return (self.gear, self.phase, self.shift_start, self.released, self.offgoing_sign,
                self.log, self.target, self.last_end, self.last_dir, self.down)

    def _restore(self, state):
        (self.gear, self.phase, self.shift_start, self.released, self.offgoing_sign,
         self.log, self.target, self.last_end, self.last_dir, self.down) = state

    @staticmethod
    def warnings(state) -> list:
        return []  # the open loop warns of nothing

    @staticmethod
    def notes(state) -> list:
        return []

    def _profile(self, g):
        return {1: self.ol.profile_12, 2: self.ol.profile_23, 3: self.ol.profile_34}[g]

    def shift_speed(self, g: int, t: float) -> float:
        """mph: chapter 3's fixed point of upshift g, or with
        shift_map.in_open_loop the map's at the throttle now."""
        if self.map.in_open_loop:
            return map_speed(self.map, g, self.throttle(t))
        return self.ol.upshift_mph[g - 1]

    def down_target(self, g: int, v: float, t: float) -> int:
        """The gear a downshift from ``g`` at ``v`` mph goes to: the lowest
        whose downshift line (at the throttle now) ``v`` is below; ``g``
        for none."""
        th, h = self.throttle(t), g
        while h > 1 and v < map_speed(self.map, h, th, down=True):
            h -= 1
        return h

    def throttle(self, t: float) -> float:
        """The driver: throttle_warmup, from t_warmup throttle, from t_tip_out
        throttle_tip_out (chapter 3: 12 deg for 3 s, then 70 deg; no tip-out)."""
        if t >= self.ol.t_tip_out:
            return self.ol.throttle_tip_out
        return self.ol.throttle_warmup if t < self.ol.t_warmup else self.ol.throttle

    def step(self, t: float, meas: dict, age: float = 0.0) -> dict:
        """Commands for the step starting at ``t`` from measurements
        ``meas`` (vehicle_speed_mph, vehicle_acceleration, locked_X, T_X).
        Measurements ``age`` seconds old: the vehicle speed is carried forward
        with the measured acceleration (the shift points are then met at the
        same sample as with current measurements); the lock flags and torques
        are taken as they are (a decision at most one step late)."""
        t = finite("time", t)
        v = finite("vehicle_speed_mph", meas["vehicle_speed_mph"])
        if age > 0.0:
            v += finite("measurement age", age) * finite(
                "vehicle_acceleration", meas.get("vehicle_acceleration", 0.0)) / MPH
        g = self.gear
        # a shift the other way than the last waits min_time_in_gear after its end
        held = self.last_end is not None and t - self.last_end < self.map.min_time_in_gear
        if (self.phase == NONE and g in UPSHIFTS and v >= self.shift_speed(g, t)
                and not (held and self.last_dir < 0)):
            self.phase, self.shift_start = TORQUE_PHASE, t
            self.released = frozenset({"C1"} if g == 2 else ())
            on, off = UPSHIFTS[g]
            self.offgoing_sign = 1.0 if finite(f"T_{off}", meas[f"T_{off}"]) >= 0 else -1.0
            self.log += ((t, "command", g),)
        elif (self.phase == NONE and g > 1 and not (held and self.last_dir > 0)
              and (h := self.down_target(g, v, t)) < g):
            self.phase, self.shift_start, self.target = DOWNSHIFT, t, h
            self.log += ((t, "down_command", g),)
            if (self._down_ctl is not None and swap_downshift(g, h)
                    and self.throttle(t) > self.map.power_on_throttle):
                self.down = self._down_ctl.start(t, g, h, meas)
        if self.phase == DOWNSHIFT:
            h = self.target
            off = [n for n in APPLIED[g] if n not in APPLIED[h]]
            on = [n for n in APPLIED[h] if n not in APPLIED[g] and n not in SPRAG]
            synced = self.down is None or (self.down.t_sync is not None and
                                           t - self.down.t_sync >= self.map.down_release)
            if (t - self.shift_start >= self.map.down_release and synced
                    and not any(meas[f"locked_{n}"] for n in off)
                    and all(meas[f"locked_{n}"] for n in on)):
                self.log += ((t, "down_end", h),)
                self.gear = g = h
                self.phase, self.shift_start = NONE, None
                self.last_end, self.last_dir = t, -1
                self.down = None
        elif self.phase != NONE:
            on, off = UPSHIFTS[g]
            if self.phase == TORQUE_PHASE:
                if off in ("C1", "C3"):
                    done = not meas[f"locked_{off}"]  # its sprag overruns
                else:
                    T_off = finite(f"T_{off}", meas[f"T_{off}"])
                    done = T_off * self.offgoing_sign <= 0.0 or not meas[f"locked_{off}"]
                    if done:
                        self.released |= {off}
                if done:
                    self.phase = INERTIA_PHASE
                    self.log += ((t, "torque_phase_end", g),)
            if self.phase == INERTIA_PHASE and meas[f"locked_{on}"]:
                self.log += ((t, "end", g),)
                self.gear = g = g + 1
                self.phase, self.shift_start = NONE, None
                self.released = frozenset()
                self.last_end, self.last_dir = t, 1
        p = self._pressures(t, g, meas)
        return {"throttle": self.throttle(t), "pressures": p, "shift_phase": self.phase,
                "gear_command": g, "brake_torque": self.brake(t)}

    def _pressures(self, t: float, g: int, meas: dict) -> dict:
        """The elements' pressures at t in gear g (the shift running, if any,
        decided by :meth:`step`; a closed-loop downshift's state advances)."""
        p = {n: 0.0 for n in ELEMENTS}
        for n in APPLIED[g]:
            p[n] = self._line(n)
        h = self.target
        if self.phase == DOWNSHIFT:
            for n in self._idle_sprags(g, h):
                p[n] = 0.0
            # one gear h applies that carries nothing there (C1 of 3-2, 4-2:
            # its sprag overruns in h) once h's elements have locked: on the
            # way from 4th to 2nd its sprag would catch 3rd
            if all(meas[f"locked_{n}"] for n in GEARS[h]):
                for n in self._idle_sprags(h, g):
                    p[n] = self._line(n)
        if self.phase == DOWNSHIFT and self.down is not None:
            closed, self.down = self._down_ctl.pressures(
                self.down, t, g, h, meas, self.throttle(t) > self.map.power_on_throttle)
            p.update(closed)
        elif self.phase == DOWNSHIFT:
            tau = t - self.shift_start
            fade = max(0.0, 1.0 - tau / self.map.down_release)
            for n in APPLIED[g]:
                if n not in APPLIED[h]:
                    p[n] *= fade
            for n in APPLIED[h]:
                if n not in APPLIED[g] and n not in self._idle_sprags(h, g):
                    p[n] = self._line(n) if n in SPRAG else min(
                        self._line(n), self.ol.profile_down.pressure(tau))
        elif self.phase != NONE:
            on, _ = UPSHIFTS[g]
            p[on] = self._profile(g).pressure(t - self.shift_start)
            for n in self.released:
                p[n] = 0.0
        return p

    @staticmethod
    def _idle_sprags(g: int, h: int) -> tuple:
        """The elements applied in gear g that carry nothing there (their
        sprag overruns: not in g's locked set) and that gear h does not
        apply: vented at a downshift's command (C3 of 4-2: held applied, its
        sprag would catch 3rd on the way down to 2nd)."""
        return tuple(n for n in APPLIED[g] if n in SPRAG and n not in GEARS[g]
                     and n not in APPLIED[h])

    def _line(self, n: str) -> float:
        """Line pressure of an applied element, Pa."""
        return self.ol.p_line_C4 if n == "C4" else self.ol.p_line

    def brake(self, t: float) -> float:
        """The driver's service brake: brake_torque from t_brake until
        t_release (never in the thesis run)."""
        return self.ol.brake_torque if self.ol.t_brake <= t < self.ol.t_release else 0.0

    def get_state(self) -> dict:
        return {"gear": self.gear, "phase": self.phase, "shift_start": self.shift_start,
                "released": sorted(self.released), "offgoing_sign": self.offgoing_sign,
                "log": [list(e) for e in self.log], "target": self.target,
                "last_end": self.last_end, "last_dir": self.last_dir,
                "down": None if self.down is None else list(self.down)}

    def set_state(self, s: dict):
        self.gear, self.phase, self.shift_start = s["gear"], s["phase"], s["shift_start"]
        self.released, self.offgoing_sign = frozenset(s["released"]), s["offgoing_sign"]
        self.log = tuple(tuple(e) for e in s["log"])
        self.target = s.get("target", self.gear)
        self.last_end, self.last_dir = s.get("last_end"), s.get("last_dir", 0)
        self.down = None if s.get("down") is None else DownState(*s["down"])
