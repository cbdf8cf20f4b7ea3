"""The state of the chapter-4 1-2 controller (what an FMU state saves),
typed.  Standard library only."""
from __future__ import annotations

import copy
import math
from dataclasses import dataclass, field, replace

from .loop_watch_state import LoopWatchState
from .schedule import NONE


@dataclass
class SlidingModeState(LoopWatchState):
    """The 1-2 controller's state (what an FMU state saves), typed: the phase
    and its instants, the trajectory parameters fixed at t0 and t1, the
    commands in effect, the friction estimate, the loop-delay estimate, the
    event log and the last decision's warnings."""

    phase: int = NONE  #: NONE, TORQUE_PHASE, INERTIA_PHASE
    done: bool = False  #: the shift is over (engine torque held)
    t0: float | None = None  #: s, the shift command
    T_S0: float = 0.0  #: N.m, T_S at t0 (eq. 4.2.1)
    dT_S0: float = 0.0  #: N.m/s, dT_S/dt at t0
    t1: float | None = None  #: s, the torque phase's end
    T_S1: float = 0.0  #: N.m, T_S at t1 (eq. 4.2.5)
    dT_S1: float = 0.0
    dd1: float = 0.0  #: N.m/s^2, d2T_SD/dt2 at t1
    T: float = 0.0  #: s, eq. 4.2.5 as corrected
    phi: float = 0.0  #: rad, eq. 4.2.4
    delta: float = 0.0  #: s, eq. 4.2.4
    A: float = 0.0  #: rad/s, eq. 4.2.4's amplitude
    t_f: float | None = None  #: s, the shift end
    state_t1: dict | None = None  #: the measurements at t1 (Table 4.2.2)
    int_e2: float = 0.0  #: the integral of eps2 (eq. 4.1.2.7)
    e2_last: float = 0.0
    t_last: float | None = None  #: s, the last decision
    h: float | None = None  #: s, the sample interval seen
    T_eng: float = 0.0  #: N.m, the engine torque commanded
    T_C2: float = 0.0  #: N.m, the C2 torque commanded
    T_hold: float = 0.0  #: N.m, the engine torque held after the shift
    mu_ratio: float = 1.0  #: the on-line friction estimate mu_plant / mu_model
    hist_p: list = field(default_factory=list)  #: Pa, the last 8 p_C2 commands
    hist: list = field(default_factory=list)  #: the last 12 engine torque commands
    hist_C2: list = field(default_factory=list)  #: and the C2 torques they came with
    #: the engine path's delay score for 0-5 samples (_estimate_delay)
    delay_score: list = field(default_factory=lambda: [0.0] * 6)
    d_T: int = 0  #: the engine path's delay, samples
    #: N.m, the engine torque at the shift command (held if the loop is lost)
    T_E0: float = math.nan
    #: the engine-limited trajectory (closed_loop.trajectory): the torque
    #: phase's quintic T_SD in (t - t0) and its duration, s; the handover's
    #: C2 torque and T_S, N.m; the inertia phase's quintic in (t - t1), its
    #: duration D, s; the engine torque expected after the shift and T_S's
    #: end value and slope
    plan_tp: list = field(default_factory=list)
    D_tp: float = 0.0
    T_C2_h: float = 0.0
    T_S_h: float = 0.0
    plan: list = field(default_factory=list)
    D: float = 0.0
    #: the slip's plan as a polynomial in (t - t1) (the closed-loop upshifts'
    #: quintic); always empty here: this controller's slip follows eq. 4.2.4
    slip_plan: list = field(default_factory=list)
    dw_t1: float = 0.0  #: rad/s, the slip w_T - G_2 w_CR at t1
    T_E_after: float = 0.0
    T_S_end: float = 0.0
    dT_S_end: float = 0.0
    #: the shaft-torque observer's estimate [w_CR, T_S, w_V] and its pickups'
    #: states (closed_loop.observer; None without it)
    obs_x: list | None = None
    pickups: dict | None = None
    log: list = field(default_factory=list)  #: (t, event)
    warn: list = field(default_factory=list)  #: the last decision's warnings
    note: list = field(default_factory=list)  #: the last decision's information

    def update(self, **kw):
        """Set fields by name (an unknown name is an error, not a new key)."""
        for k, v in kw.items():
            if k not in self.__dataclass_fields__:
                raise AttributeError(f"SlidingModeState has no field {k!r}")
            setattr(self, k, v)

    @property
    def x1(self) -> float:
        """The slip to remove at t1 (:func:`limited_T_SD`'s name for dw_t1)."""
        return self.dw_t1

    def copy(self) -> "SlidingModeState":
        return replace(self, hist=list(self.hist), hist_C2=list(self.hist_C2),
                       plan=list(self.plan), plan_tp=list(self.plan_tp),
                       obs_x=None if self.obs_x is None else list(self.obs_x),
                       pickups=None if self.pickups is None else copy.deepcopy(self.pickups),
                       hist_p=list(self.hist_p),
                       delay_score=list(self.delay_score),
                       log=list(self.log), warn=list(self.warn), note=list(self.note),
                       state_t1=None if self.state_t1 is None else dict(self.state_t1))
