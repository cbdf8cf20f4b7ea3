"""The seven clutch pressures of a model with the transmission in it: the
commands (validated) and the pressures applied through the valves
(params.Valves; ideal by default: applied = commanded)."""
from __future__ import annotations

import math

from ..physics.elements import ELEMENTS
from ..physics.transmission import check_pressures, valve_pressures


class ClutchPressures:
    """Mixin of TransmissionModel and PowertrainModel: ``pressures`` (applied,
    what the physics reads) and ``p_cmd`` (commanded)."""

    def _init_pressures(self, params):
        self.pressures = {n: 0.0 for n in ELEMENTS}  # applied
        self.p_cmd = self.pressures  # commanded (the same with ideal valves)
        v = params.valves
        self.ideal_valves = v.rate == math.inf and v.resolution == 0.0

    def _set_pressures(self, pressures):
        if pressures is not None and pressures != self.p_cmd:  # unchanged: valid already
            merged = dict(self.p_cmd)
            merged.update(pressures)
            self.p_cmd = check_pressures(merged)
            if self.ideal_valves:
                self.pressures = self.p_cmd

    def before_advance(self, h: float):
        """At a step start: the applied pressures through the valves (held
        over the step)."""
        if not self.ideal_valves:
            self.pressures = valve_pressures(self.pressures, self.p_cmd, h, self.params.valves)

    def _settle_valves(self):
        """At initialization: the valves have settled on the commands."""
        if not self.ideal_valves:
            self.pressures = valve_pressures(self.p_cmd, self.p_cmd, math.inf, self.params.valves)
