"""Clutch and band torques (thesis 2.2.3, eqs. 2.2.3.1-2; docs/modelling.md,
"Clutch torque") and the sprag rules of 2.2.4."""
from __future__ import annotations

import math

from ..params import Band, Friction, PlateClutch
from .checks import finite, nonnegative
from .elements import SPRAG


def mu(slip: float, fr: Friction) -> float:
    """Coefficient of friction of section 2.2.3: 0.1545 at zero slip, else
    0.0631 + 0.0504 exp(-0.033 |w|) with w the slip in rad/s."""
    w = finite("slip speed", slip)
    if abs(w) <= fr.slip_zero:
        return fr.mu_static
    return fr.mu_0 + fr.mu_1 * math.exp(-fr.mu_decay * abs(w))


def geometry_factor(elem, mu_value: float) -> float:
    """Torque per unit pressure at friction coefficient ``mu_value``, m^3.

    Plate clutch (eq. 2.2.3.1 with "Clutch torque"): N mu A R.
    Band (eq. 2.2.3.2): A R (exp(mu theta) - 1).
    """
    if isinstance(elem, PlateClutch):
        return elem.N * mu_value * elem.A * elem.R
    if isinstance(elem, Band):
        return elem.A * elem.R * math.expm1(mu_value * elem.theta)
    raise TypeError(f"not a friction element: {elem!r}")


def element_torque(elem, pressure: float, slip: float, fr: Friction,
                   direction: float | None = None) -> float:
    """Friction torque of a slipping element, N.m (eq. 2.2.3.1 or 2.2.3.2).

    ``direction`` is the sign the torque takes (default: the sign of the
    slip).  The simulation freezes it at each step start (the mode), and at
    zero slip it is the sign of the reaction torque at breakaway (section
    2.2.4); at zero slip the static coefficient applies.
    """
    p = nonnegative("clutch pressure", pressure)
    w = finite("slip speed", slip)
    if direction is None:
        direction = 0.0 if abs(w) <= fr.slip_zero else w
    if direction == 0:
        return 0.0
    return p * geometry_factor(elem, mu(w, fr)) * math.copysign(1.0, direction)


def static_capacity(elem, pressure: float, fr: Friction) -> float:
    """Largest torque a locked element holds, N.m (static coefficient)."""
    p = nonnegative("clutch pressure", pressure)
    return p * geometry_factor(elem, fr.mu_static)


def apply_sprag(name: str, torque: float) -> float:
    """Zero a torque the element's sprag cannot transmit (section 2.2.4: the
    sprags in series with C1 and C3, :data:`.elements.SPRAG`)."""
    s = SPRAG.get(name)
    if s is not None and torque * s < 0.0:
        return 0.0
    return torque
