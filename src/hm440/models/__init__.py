"""Stateful models with a fixed-step ``advance(h)``: the units the FMUs wrap
and the monolithic powertrain the reference runs on.

* :class:`TransmissionModel`: converter + gearbox + engine/pump inertia +
  output shaft spring (T_S a state); inputs engine torque, wheel speed and
  the seven pressures (held over a step).
* :class:`DrivelineModel`: vehicle and road load; input the shaft torque.
* :class:`EngineModel`: the mean-value engine; inputs throttle and speed.
* :class:`PowertrainModel`: all three coupled in one state vector (no
  sample-and-hold between them): the accuracy yardstick.

Every model integrates with RK4 in internal steps of at most ``h_max``
(1 ms), the mode decided at each step start (docs/modelling.md, "Integration").
Standard library only.

One file per model: :mod:`.transmission`, :mod:`.driveline`, :mod:`.engine`,
:mod:`.powertrain`; the stepping driver in :mod:`.base`, the contract's output
names in :mod:`.outputs`, the engine's delivered torque (delay buffer,
request) in :mod:`.engine_core`, the clutch pressures through the valves in
:mod:`.clutch_pressures`.
"""
from .base import H_MAX, SPEED_NAMES, Hybrid
from .driveline import DrivelineModel
from .engine import EngineModel
from .powertrain import PowertrainModel
from .transmission import TransmissionModel

__all__ = ["H_MAX", "SPEED_NAMES", "Hybrid", "DrivelineModel", "EngineModel", "PowertrainModel",
           "TransmissionModel"]
