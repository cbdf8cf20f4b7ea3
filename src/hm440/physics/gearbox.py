"""Generic constrained-inertia solver for the HM440 gearbox (docs/modelling.md, "Gearbox solver").

One formulation serves every mode of Appendix III (III.1-III.10), reverse and
the locked converter.  The six generalized speeds are those of
:mod:`hm440.physics.planetary`; the inertia matrix is diagonal::

    M = diag(I_E + I_P, I_T, I_SI, I_RR, I_SR, I_CR)

Each friction element X has a slip row d_X (slip_X = d_X . w, eqs. 2.2.3.3-7)::

    C1, C3: w_T - w_SI     C2: w_T - w_RR     C4: w_SI
    B12:    w_SR           BR: w_RR           LU: w_P - w_T

and acts on the speeds with the generalized force -T_X d_X, so a positive
torque decelerates the faster side (the sign convention of the bond graph,
Figure 2.2.3.3).  The external generalized forces are::

    Q = (T_E - T_P, T_T, 0, 0, 0, -R_D T_S) - sum over slipping X of T_X d_X

The planetary constraints (eqs. 2.2.2.5-6) hold always; a locked element adds
d_X . w = 0 with its reaction torque RT_X as multiplier.  The KKT system

    [ M    D^T  G^T ] [ dw/dt ]   [ Q ]
    [ D    0    0   ] [ RT    ] = [ 0 ]
    [ G    0    0   ] [ mu    ]   [ 0 ]

is inverted once per locked set and cached; accelerations and reaction torques
are then linear maps of Q.  RT_X has the sign convention of a slipping torque,
which is that of the reaction torques RT_X of Appendix III.
"""
from __future__ import annotations

from ..params import HM440
from . import planetary as pl
from .elements import CONSTRAINT, ELEMENTS, GEARBOX, MEMBERS, SPEC
from .linalg import SingularMatrix, inverse, matvec

#: the slip rows d_X of eqs. 2.2.3.3-7, from the element list (:mod:`.elements`)
SLIP_ROWS = {e.name: list(e.slip_row) for e in SPEC}


def slip(name: str, w) -> float:
    """Slip speed of element ``name`` for speeds ``w``, d_X . w, rad/s."""
    return sum(a * b for a, b in zip(SLIP_ROWS[name], w))


def slips(w) -> dict:
    """Slip speed of every element for speeds ``w``, rad/s."""
    return {name: slip(name, w) for name in ELEMENTS}


class GearboxSolver:
    """Accelerations and reaction torques for any set of locked elements."""

    def __init__(self, params: HM440):
        inr = params.inertias
        self.params = params
        self.M = [inr.I_E + inr.I_P, inr.I_T, inr.I_SI, inr.I_RR, inr.I_SR, inr.I_CR]
        self.G = pl.constraint_rows(params.planetary)
        self._cache: dict = {}
        self._proj_cache: dict = {}

    @staticmethod
    def _key(locked) -> tuple:
        names = sorted(set(locked))
        for n in names:
            if n not in ELEMENTS:
                raise ValueError(f"unknown friction element {n!r}")
        for c, members in MEMBERS.items():
            both = [n for n in members if n in names]
            if len(both) > 1:
                raise ValueError(f"{' and '.join(both)} share one constraint ({c}): lock one "
                                 "of them")
        return tuple(names)

    def _maps(self, locked):
        key = self._key(locked)
        maps = self._cache.get(key)
        if maps is None:
            rows = [SLIP_ROWS[n] for n in key] + self.G
            nc = len(rows)
            n = 6 + nc
            K = [[0.0] * n for _ in range(n)]
            for i in range(6):
                K[i][i] = self.M[i]
            for k, r in enumerate(rows):
                for i in range(6):
                    K[i][6 + k] = r[i]
                    K[6 + k][i] = r[i]
            try:
                Kinv = inverse(K)
            except SingularMatrix:
                raise ValueError(
                    f"locked set {set(key) or '{}'} is kinematically redundant") from None
            S_acc = [row[:6] for row in Kinv[:6]]
            S_rt = [row[:6] for row in Kinv[6:6 + len(key)]]
            maps = (key, S_acc, S_rt)
            self._cache[key] = maps
        return maps

    def is_admissible(self, locked) -> bool:
        """True if the locked set gives independent constraints."""
        try:
            self._maps(locked)
            return True
        except ValueError:
            return False

    def solve(self, locked, Q):
        """Accelerations dw/dt (list of 6) and reaction torques {X: RT_X} for
        generalized forces ``Q`` with the elements ``locked`` locked."""
        key, S_acc, S_rt = self._maps(locked)
        acc = matvec(S_acc, Q)
        rt = dict(zip(key, matvec(S_rt, Q)))
        return acc, rt

    def response(self, locked):
        """The linear maps (S_acc, S_rt, names): dw/dt = S_acc Q, RT = S_rt Q."""
        key, S_acc, S_rt = self._maps(locked)
        return S_acc, S_rt, key

    def generalized_forces(self, T_E, T_P, T_T, T_S, friction):
        """Q of the module docstring; ``friction`` maps slipping elements to
        their torque (locked elements must not appear)."""
        R_D = self.params.planetary.R_D
        Q = [T_E - T_P, T_T, 0.0, 0.0, 0.0, -R_D * T_S]
        for name, torque in friction.items():
            if torque:
                d = SLIP_ROWS[name]
                for i in range(6):
                    if d[i]:
                        Q[i] -= torque * d[i]
        return Q

    def projector(self, locked):
        """Matrix P with w+ = P w: the speeds projected onto the constraints of
        ``locked`` preserving generalized momentum (an inelastic lock-up,
        "Integration"): w+ = w - M^-1 G^T (G M^-1 G^T)^-1 G w."""
        key = self._key(locked)
        P = self._proj_cache.get(key)
        if P is None:
            rows = [SLIP_ROWS[n] for n in key] + self.G
            Minv = [1.0 / m for m in self.M]
            A = [[sum(r[i] * Minv[i] * s[i] for i in range(6)) for s in rows] for r in rows]
            try:
                Ainv = inverse(A)
            except SingularMatrix:
                raise ValueError(
                    f"locked set {set(key) or '{}'} is kinematically redundant") from None
            # P = I - Minv G^T Ainv G
            nr = len(rows)
            P = [[(1.0 if i == j else 0.0)
                  - Minv[i] * sum(rows[a][i] * Ainv[a][b] * rows[b][j]
                                  for a in range(nr) for b in range(nr))
                  for j in range(6)] for i in range(6)]
            self._proj_cache[key] = P
        return P

    def kinetic_energy(self, w) -> float:
        return 0.5 * sum(m * x * x for m, x in zip(self.M, w))

    def kinematic_speeds(self, locked, w_T: float = 1.0):
        """Speeds of a gear (a locked set that leaves the turbine side one
        degree of freedom) for turbine speed ``w_T``; w_P = w_T."""
        key = self._key(locked)
        rows = [SLIP_ROWS[n] for n in key if n != "LU"] + self.G
        e_P = [1.0, -1.0, 0.0, 0.0, 0.0, 0.0]  # w_P = w_T
        e_T = [0.0, 1.0, 0.0, 0.0, 0.0, 0.0]
        A = rows + [e_P, e_T]
        if len(A) != 6:
            raise ValueError(f"locked set {set(key)} does not fix a gear ratio")
        b = [0.0] * (len(A) - 1) + [w_T]
        return matvec(inverse(A), b)

    def gear_ratio(self, locked) -> float:
        """Transmission ratio w_T / w_CR of a gear (Table 2.2.1 without the
        final drive)."""
        w = self.kinematic_speeds(locked)
        return w[pl.T] / w[pl.CR]

    def overall_ratio(self, locked) -> float:
        """Overall ratio w_T / w_o = w_T / (R_D w_CR), Table 2.2.1."""
        return self.gear_ratio(locked) / self.params.planetary.R_D

    def effective_inertia(self, locked, coord: int) -> float:
        """Inertia seen at speed ``coord`` in a mode: the inverse of the
        acceleration a unit torque there produces (I_EQ of Appendix III)."""
        S_acc, _, _ = self.response(locked)
        return 1.0 / S_acc[coord][coord]


#: Table 2.2.1: the locked sets of each range
GEARS = {
    1: frozenset({"C1", "B12"}),
    2: frozenset({"C2", "B12"}),
    3: frozenset({"C2", "C3"}),
    4: frozenset({"C2", "C4"}),
    -1: frozenset({"C1", "BR"}),
}


def _constraints(locked) -> frozenset:
    return frozenset(CONSTRAINT[n] for n in locked if n in GEARBOX)


#: (on-coming, off-going) element of the upshift from gear g (Table 2.2.1:
#: the element that each gear adds and the one it releases or overruns)
UPSHIFTS = {1: ("C2", "C1"), 2: ("C3", "B12"), 3: ("C4", "C3")}


def swap(a: int, b: int):
    """(on-coming, off-going) of the shift from gear a to gear b when their
    locked sets differ by one element each way (every single shift, and the
    skip shifts 2-4 and 4-2, which share C2); None otherwise (1-3 and 3-1
    share no element; reverse)."""
    if a == b or a not in GEARS or b not in GEARS or min(a, b) < 1:
        return None
    on, off = GEARS[b] - GEARS[a], GEARS[a] - GEARS[b]
    if len(on) != 1 or len(off) != 1:
        return None
    return next(iter(on)), next(iter(off))


#: elements applied in each gear (Table 2.2.1, sprag-overrunning ones included)
APPLIED = {1: ("C1", "B12"), 2: ("C1", "C2", "B12"), 3: ("C2", "C3"), 4: ("C2", "C3", "C4")}

_GEAR_OF = {_constraints(s): g for g, s in GEARS.items()}


def gear_of(locked) -> int:
    """Gear for a locked set (LU ignored; C1 and C3 count as the one
    turbine-to-input-sun constraint): 1-4, -1 reverse, 0 between gears."""
    return _GEAR_OF.get(_constraints(locked), 0)
