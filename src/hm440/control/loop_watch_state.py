"""What both closed loops keep of their own loop (the checks of
:class:`hm440.control.trajectory.SlidingModeLaws`): the engine torque's cuts,
the tracking and lost-loop counters, the open-loop completion.  Standard
library only."""
from __future__ import annotations

from dataclasses import dataclass


@dataclass
class LoopWatchState:
    """The fields :class:`~hm440.control.trajectory.SlidingModeLaws` reads and
    writes in a controller's state (one shift's)."""

    n_clipped: int = 0  #: decisions whose engine torque the limits cut
    cut_warned: bool = False  #: a cut beyond CUT_TOLERANCE was warned of
    n_lost: int = 0  #: consecutive decisions with |eps1| beyond closed_loop.lost_fraction of T_S
    n_poor: int = 0  #: consecutive decisions with |eps1| beyond POOR_FRACTION of T_S
    poor_warned: bool = False  #: the shift's poor tracking was warned of
    #: the loop was lost and the shift completed open loop (see closed_loop.lost_fraction)
    fallback: bool = False
    t_fb: float = 0.0  #: s, when the loop was given up
    p_fb: float = 0.0  #: Pa, the on-coming pressure commanded then
