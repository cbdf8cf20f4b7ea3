"""Unit conversions and the physical limits every part of the model shares
(standard library only: the FMUs carry a copy)."""
import math

RPM = 2.0 * math.pi / 60.0  #: rad/s per rpm
MPH = 0.44704  #: m/s per mph
KPH = 1.0 / 3.6  #: m/s per km/h
#: deg, the throttle plate fully open (the throttle inputs' and limits' range)
THROTTLE_FULL = 90.0
#: rad/s, the engine speed at the open-loop run's start (chapter 3: the car at rest,
#: the engine at 800 rpm); also the FMUs' default initial speed
START_ENGINE_SPEED = 800.0 * RPM
#: rad/s: |speed| above this (95,000 rpm) is no physical state of any part of
#: the powertrain: a model step that reaches it fails, an FMU refuses a speed
#: input beyond it
SPEED_LIMIT = 1.0e4
