"""The controller's model of the plant, derived from the gearbox solver.

Section 4.1 writes the 1-2 shift with the converter locked (engine, pump and
turbine one inertia): first gear (torque phase, eq. 4.1.1.13)::

    dw_CR/dt = (1 / G_1) dw_T/dt,
    dw_T/dt  = a_E T_eng - a_C2 T_C2 - a_S R_D T_S

and the inertia phase (C1 sprag overrunning, C2 slipping; eqs. 4.1.2.1-2)::

    dw_T/dt  = b_E (T_eng - T_C2)
    dw_CR/dt = c_C2 T_C2 - c_S R_D T_S

and, beyond the thesis, second gear with C2 locked (the state after the
shift, for the engine-limited trajectory's end torque)::

    dw_CR/dt = d_E T_eng - d_S R_D T_S,   w_T = G_2 w_CR

The thesis prints the coefficients (4.8558, 2.2498, 1.6624; 4.9593, 42.7438,
27.2663).  Here they are the sensitivities of the generic solver
(:mod:`hm440.physics.gearbox`) for those locked sets, so the controller and the
plant share one set of equations and one parameter source.
"""
from __future__ import annotations

from dataclasses import dataclass

from ..params import HM440
from ..physics import planetary as pl
from ..physics.gearbox import GEARS, SLIP_ROWS, GearboxSolver

FIRST_LOCKED = frozenset({"C1", "B12", "LU"})
INERTIA_PHASE_LOCKED = frozenset({"B12", "LU"})
SECOND_LOCKED = frozenset({"C2", "B12", "LU"})


@dataclass(frozen=True)
class ShiftModel12:
    G_1: float  #: 1st-gear ratio w_T / w_CR (2.92 in eq. 4.1.1.13)
    G_2: float  #: 2nd-gear ratio w_T / w_CR (1.57 in eq. 4.1.2.5)
    a_E: float  #: eq. 4.1.1.13, 4.8558
    a_C2: float  #: eq. 4.1.1.13, 2.2498
    a_S: float  #: eq. 4.1.1.13, 1.6624
    b_E: float  #: eq. 4.1.2.1, 4.9593
    c_C2: float  #: eq. 4.1.2.2, 42.7438
    c_S: float  #: eq. 4.1.2.2, 27.2663
    d_E: float = 0.0  #: 2nd gear, C2 locked (ours): dw_CR/dt per N.m of T_eng
    d_S: float = 0.0  #: 2nd gear, C2 locked (ours): -dw_CR/dt per N.m of R_D T_S


def _sensitivity(solver: GearboxSolver, locked, coord: int):
    """d(dw_coord/dt) / d(T_eng), d/d(T_C2 slipping), d/d(R_D T_S)."""
    S_acc, _, _ = solver.response(locked)
    row = S_acc[coord]
    d_C2 = SLIP_ROWS["C2"]
    dT_eng = row[pl.P]
    dT_C2 = -sum(r * d for r, d in zip(row, d_C2))
    dT_S = -row[pl.CR]
    return dT_eng, dT_C2, dT_S


def shift_model_12(params: HM440, solver: GearboxSolver | None = None) -> ShiftModel12:
    """Coefficients of section 4.1 from the gearbox solver."""
    solver = solver or GearboxSolver(params)
    e1, c1, s1 = _sensitivity(solver, FIRST_LOCKED, pl.T)
    e2, _, _ = _sensitivity(solver, INERTIA_PHASE_LOCKED, pl.T)
    _, c2, s2 = _sensitivity(solver, INERTIA_PHASE_LOCKED, pl.CR)
    e3, _, s3 = _sensitivity(solver, SECOND_LOCKED, pl.CR)
    return ShiftModel12(
        G_1=solver.gear_ratio(GEARS[1]), G_2=solver.gear_ratio(GEARS[2]),
        a_E=e1, a_C2=-c1, a_S=-s1, b_E=e2, c_C2=c2, c_S=-s2, d_E=e3, d_S=-s3)
