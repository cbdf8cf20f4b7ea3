"""Closed-loop power-on downshifts (ours; the thesis only shifts up).

A power-on downshift from gear g to a gear h whose locked set differs from
g's by one element each way (the single 4-3, 3-2, 2-1 and the skip 4-2)
runs its inertia phase first: the off-going element X (C4, C3, C2, C4: in
gear g's locked set, not in h's) is let slip and the engine's torque speeds
the turbine up to gear h's synchronous speed, where the on-coming element Y
(C3's sprag, the 1-2 band, C1's sprag, the band) takes the drive.  The 3-1
swaps two elements each way (3rd and 1st share none): no element holds the
gearbox to one degree of freedom while one slips, so it stays open loop.
Open loop (X vented, Y applied along a profile) the turbine reaches that
speed at whatever rate it has (a sprag catches it with a torque step; a band
applied too late lets the engine flare past it, too early ties the gearbox
up).  Here X's torque shapes Y's slip:

    s_D(tau) = s_0 (1 - 10 x^3 + 15 x^4 - 6 x^5),   x = tau / D in [0, 1],

from Y's measured slip at the command to zero with zero rate and zero
acceleration at both ends (D = ``ShiftMap.down_slip_time``), the same plan as
the converter clutch's slip control (:mod:`hm440.control.lockup`).  With
gear g's and h's common elements locked (and the converter clutch if it is)
the generic solver gives Y's slip acceleration affine in X's friction torque
T_X (signed as X's slip; an element applied in g and in neither locked set,
C3's sprag in 4-2, is vented over ``ShiftMap.down_release`` by the caller):

    ds_Y/dt = A + B T_X,   A = r_Y S Q(T_E, T_P, T_T, T_S),  B = -r_Y S d_X

(S the solver's response of that locked set, Q its generalized torques, r_Y
and d_X the slip rows of Y and X: :meth:`GearboxSolver.generalized_forces`),
so the torque that makes ds_Y/dt = ds_D/dt - lambda e - (lambda^2/4) int e dt
(e = s_Y - s_D, a critically damped error; lambda =
``ShiftMap.down_slip_gain``) is

    T_X = (ds_D/dt - lambda e - (lambda^2/4) int e dt - A) / B,

T_P and T_T from the converter's curves at the measured speeds (w_P = w_T +
slip_LU; the plant's own curves, eq. 2.2.4.1), T_E and T_S measured.  The
pressure is T_X over X's torque per pascal at its measured slip (eq.
2.2.3.1), within [0, line].  Once Y's slip is within ``ShiftMap.down_sync_slip``
of zero (or Y has locked) Y goes to line pressure and X is vented over
``ShiftMap.down_release``: the torque phase at the end.  The integral holds
while the pressure is at a limit (anti-windup).  Standard library only.
"""
from __future__ import annotations

from typing import NamedTuple

from ..params import HM440
from ..physics import friction as fr
from ..physics import torque_converter as tc
from ..physics.checks import finite
from ..physics.elements import SPRAG
from ..physics.gearbox import GEARS, SLIP_ROWS, GearboxSolver, swap


def swap_downshift(g: int, h: int):
    """(off-going, on-coming) of the downshift g -> h when the two gears'
    locked sets differ by one element each way (4-3, 3-2, 2-1, 4-2); None
    for any other (3-1, an upshift)."""
    pair = swap(g, h) if h < g else None
    return None if pair is None else (pair[1], pair[0])


#: the downshifts this controller runs closed loop
SWAPS = tuple((g, h) for g in (2, 3, 4) for h in range(1, g) if swap_downshift(g, h))


class DownState(NamedTuple):
    """A closed-loop downshift's state (immutable: a controller's snapshot
    holds it as it is)."""

    t0: float  #: s, the command
    s0: float  #: rad/s, the on-coming slip at the command
    int_e: float  #: rad, the integral of the slip error s_Y - s_D
    t_last: float | None  #: s, the last decision
    t_sync: float | None  #: s, the end of the inertia phase (None: running)
    p_off: float  #: Pa, the off-going pressure last commanded in the inertia phase


class DownshiftSlipControl:
    """The off-going element's pressure of a power-on downshift from the
    measured on-coming slip.  Stateless: the shift's state is the
    :class:`DownState` the caller keeps."""

    def __init__(self, params: HM440):
        self.params = params
        self.solver = GearboxSolver(params)
        self.map = params.shift_map
        ol = params.open_loop
        #: each element's line pressure (the open loop's)
        self.line = {n: ol.p_line_C4 if n == "C4" else ol.p_line for n in SLIP_ROWS}
        #: the sign of each off-going element's slip in the lower gear (its
        #: friction torque's sign once it slips), by (g, h)
        self.sign_off = {}
        #: {(g, h, converter clutch locked): (r_Y S, B)}: Y's slip acceleration
        #: per generalized torque and per T_X with the common elements locked
        self.model = {}
        for g, h in SWAPS:
            off, on = swap_downshift(g, h)
            w = self.solver.kinematic_speeds(GEARS[h], 1.0)
            slip = sum(a * b for a, b in zip(SLIP_ROWS[off], w))
            self.sign_off[g, h] = 1.0 if slip > 0.0 else -1.0
            r, d = SLIP_ROWS[on], SLIP_ROWS[off]
            for lu in (False, True):
                locked = (GEARS[g] & GEARS[h]) | ({"LU"} if lu else set())
                S, _, _ = self.solver.response(locked)
                rS = [sum(r[i] * S[i][j] for i in range(6)) for j in range(6)]
                self.model[g, h, lu] = (rS, -sum(a * b for a, b in zip(rS, d)))

    def start(self, t: float, g: int, h: int, meas: dict) -> DownState:
        """The state at the command of g -> h."""
        off, on = swap_downshift(g, h)
        return DownState(t, finite(f"slip_{on}", meas[f"slip_{on}"]), 0.0, None, None,
                         self.line[off])

    def desired_slip(self, state: DownState, t: float):
        """(s_D, ds_D/dt) at t."""
        t0, s0 = state.t0, state.s0
        D = self.map.down_slip_time
        x = (t - t0) / D
        if x >= 1.0:
            return 0.0, 0.0
        return (s0 * (1.0 - x * x * x * (10.0 - 15.0 * x + 6.0 * x * x)),
                -s0 * 30.0 * x * x * (1.0 - x) * (1.0 - x) / D)

    def _rates(self, g: int, h: int, meas: dict):
        """(A, B) of ds_Y/dt = A + B T_X for the measurements now."""
        rS, B = self.model[g, h, bool(meas.get("locked_LU"))]
        w_T = finite("turbine_speed", meas["turbine_speed"])
        w_P = w_T + finite("slip_LU", meas["slip_LU"])
        T_P, T_T, _ = tc.torques(self.params.converter, w_P, w_T)
        Q = self.solver.generalized_forces(finite("T_E", meas["T_E"]), T_P, T_T,
                                           finite("shaft_torque", meas["shaft_torque"]), {})
        return sum(a * q for a, q in zip(rS, Q)), B

    def pressures(self, state: DownState, t: float, g: int, h: int, meas: dict,
                  power_on: bool = True):
        """({off: p, on: p}, new state) for the step from t.  ``power_on``
        False (the driver has lifted below power_on_throttle) or a plan
        overrun past ``ShiftMap.down_max_time`` ends the inertia phase at once:
        Y applied, X vented, as at synchronism (never a gearbox left in
        neutral)."""
        t0, s0, int_e, t_last, t_sync, p_off = state
        off, on = swap_downshift(g, h)
        s_on = finite(f"slip_{on}", meas[f"slip_{on}"])
        sm = self.map
        if t_sync is None and (abs(s_on) <= sm.down_sync_slip or meas[f"locked_{on}"]
                               or not power_on or t - t0 >= sm.down_max_time):
            t_sync = t
        if t_sync is not None:  # the torque phase: Y at line, X vented over down_release
            fade = max(0.0, 1.0 - (t - t_sync) / sm.down_release)
            return {off: fade * p_off, on: self.line[on]}, state._replace(t_last=t,
                                                                           t_sync=t_sync)
        s_D, ds_D = self.desired_slip(state, t)
        e = s_on - s_D
        dt = 0.0 if t_last is None else t - t_last
        A, B = self._rates(g, h, meas)
        slip_off = finite(f"slip_{off}", meas[f"slip_{off}"])
        # X's torque per pascal at its slip now (at rest: its static friction),
        # with the sign its slip takes in the lower gear
        k = self.sign_off[g, h] * fr.geometry_factor(getattr(self.params.clutches, off),
                                                  fr.mu(slip_off, self.params.friction))
        lam = sm.down_slip_gain

        def p_of(ie):
            return (ds_D - lam * e - 0.25 * lam * lam * ie - A) / (B * k)

        p_max = self.line[off]
        p = p_of(int_e + e * dt)
        if 0.0 < p < p_max:
            int_e += e * dt
        else:
            p = p_of(int_e)
        p = min(max(p, 0.0), p_max)
        # (a sprag-carried Y stays applied: it takes torque only at its
        # synchronous speed; the band waits for it)
        p_on = self.line[on] if on in SPRAG else 0.0
        return {off: p, on: p_on}, state._replace(int_e=int_e, t_last=t, p_off=p)
