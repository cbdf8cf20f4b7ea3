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
from ..physics.gearbox import GEARS, SLIP_ROWS, UPSHIFTS, GearboxSolver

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

    @property
    def second_CR(self) -> tuple:
        """dw_CR/dt in 2nd gear as the triple (per T_eng, per T_on, per R_D
        T_S) of :func:`holding_torque` and :class:`UpshiftModel`."""
        return (self.d_E, 0.0, -self.d_S)


def quasi_static_T_S(c, T_eng: float, T_on: float, T_L: float, R_D: float, I_V: float) -> float:
    """T_S with its rate held (ours): R_D dw_CR/dt = dw_V/dt, I_V dw_V/dt =
    T_S - T_L, for dw_CR/dt = c[0] T_eng + c[1] T_on + c[2] R_D T_S; the
    shaft torque :func:`holding_torque` holds, given the engine's torque."""
    return (R_D * (c[0] * T_eng + c[1] * T_on) + T_L / I_V) / (1.0 / I_V - R_D * R_D * c[2])


def holding_torque(c, T_S: float, dw_V: float, R_D: float) -> float:
    """The engine torque at which a locked gear holds the shaft's twist
    rate (ours): the output and the wheels accelerate alike, R_D dw_CR/dt =
    dw_V (eq. 2.3.3 differentiated: d2T_S/dt2 = 0), for dw_CR/dt = c[0] T_eng
    + c[2] R_D T_S.  Held after a shift, it leaves the undamped shaft and
    vehicle of section 2.3 at rest relative to each other; any other torque is
    a step that rings there for ever."""
    return (dw_V / R_D - c[2] * R_D * T_S) / c[0]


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


def _coefficients(solver, locked, row, on, sign):
    """(d/dT_eng, d/dT_on, d/d(R_D T_S)) of the acceleration functional
    row . dw/dt with ``locked`` locked and ``on`` slipping with friction torque
    sign * T_on (T_on >= 0, against its slip)."""
    S, _, _ = solver.response(locked)

    def col(j):
        return sum(row[i] * S[i][j] for i in range(6))

    d = SLIP_ROWS[on]
    return col(pl.P), -sign * sum(col(j) * d[j] for j in range(6)), -col(pl.CR)


def _unit(i):
    r = [0.0] * 6
    r[i] = 1.0
    return tuple(r)


@dataclass(frozen=True)
class UpshiftModel:
    """The controller's model of one upshift, from the gearbox solver:
    each triple (e, o, s) gives a rate as e T_eng + o T_on + s R_D T_S."""

    shift: int  #: g of g -> g+1
    on: str
    off: str
    sign: float  #: the on-coming slip's sign in gear g (its torque opposes it)
    G_from: float  #: w_T / w_CR in gear g
    G_to: float  #: in gear g+1
    #: w_T = G_to w_CR + kappa slip_on in the inertia phase (2 degrees of freedom)
    kappa: float
    tp_CR: tuple  #: dw_CR/dt, torque phase (gear g locked, on slipping)
    tp_slip: tuple  #: d slip_on/dt, torque phase
    ip_CR: tuple  #: dw_CR/dt, inertia phase (off released)
    ip_slip: tuple  #: d slip_on/dt, inertia phase
    next_CR: tuple  #: dw_CR/dt in gear g+1 (o unused)
    tp_locked: frozenset
    ip_locked: frozenset


def upshift_model(params: HM440, shift: int, solver: GearboxSolver | None = None) -> UpshiftModel:
    """The coefficients of shift ``shift`` -> ``shift`` + 1, converter locked."""
    solver = solver or GearboxSolver(params)
    on, off = UPSHIFTS[shift]
    tp = frozenset(GEARS[shift] | {"LU"}) if off in GEARS[shift] else None
    if tp is None:  # 3rd gear's C13 constraint is held by C3 (GEARS lists it)
        raise ValueError(f"{off} is not locked in gear {shift}")
    ip = frozenset(tp - {off})
    nxt = frozenset(GEARS[shift + 1] | {"LU"})
    w = solver.kinematic_speeds(GEARS[shift], 1.0)
    slip_g = sum(a * b for a, b in zip(SLIP_ROWS[on], w))  # slip_on / w_T in gear g
    sign = 1.0 if slip_g > 0 else -1.0
    G_from, G_to = solver.gear_ratio(GEARS[shift]), solver.gear_ratio(GEARS[shift + 1])
    CR, slip = _unit(pl.CR), SLIP_ROWS[on]
    return UpshiftModel(
        shift=shift, on=on, off=off, sign=sign, G_from=G_from, G_to=G_to,
        kappa=(G_from - G_to) / (slip_g * G_from),
        tp_CR=_coefficients(solver, tp, CR, on, sign),
        tp_slip=_coefficients(solver, tp, slip, on, sign),
        ip_CR=_coefficients(solver, ip, CR, on, sign),
        ip_slip=_coefficients(solver, ip, slip, on, sign),
        next_CR=_coefficients(solver, nxt, CR, on, sign),
        tp_locked=tp, ip_locked=ip)
