"""The state of one closed-loop upshift (control/upshift.py): what an FMU
state saves, typed.  Standard library only."""
from __future__ import annotations

from dataclasses import dataclass, field, replace

from .loop_watch_state import LoopWatchState
from .schedule import NONE


@dataclass
class UpshiftState(LoopWatchState):
    """One upshift's controller state (plain data: an FMU state saves it)."""

    phase: int = NONE
    done: bool = False
    t0: float | None = None
    t1: float | None = None
    sign0: float = 1.0  #: the off-going reaction's sign at t0
    plan_tp: list = field(default_factory=list)
    D_tp: float = 0.0
    T_on_h: float = 0.0
    T_S_h: float = 0.0
    T_S1: float = 0.0
    x1: float = 0.0  #: the on-coming slip's magnitude at t1
    plan: list = field(default_factory=list)
    D: float = 0.0
    #: the slip's quintic in (t - t1) (closed_loop.upshift_slip "quintic";
    #: phi, delta and A then unused); empty: eq. 4.2.4's cosine
    slip_plan: list = field(default_factory=list)
    phi: float = 0.0
    delta: float = 0.0
    A: float = 0.0
    T_S_end: float = 0.0
    dT_S_end: float = 0.0
    T_E_after: float = 0.0
    N_end: float = 0.0  #: rad/s, the engine speed planned at the end
    T_L_end: float = 0.0  #: N.m, the road load planned at the end
    int_e2: float = 0.0
    e2_last: float = 0.0
    t_last: float | None = None
    h: float | None = None
    T_eng: float = 0.0
    T_on: float = 0.0
    mu_ratio: float = 1.0
    hist_p: list = field(default_factory=list)
    log: list = field(default_factory=list)
    warn: list = field(default_factory=list)

    def copy(self) -> "UpshiftState":
        return replace(self, plan_tp=list(self.plan_tp), plan=list(self.plan),
                       slip_plan=list(self.slip_plan),
                       hist_p=list(self.hist_p), log=list(self.log), warn=list(self.warn))
