"""The HM440's friction elements as data: one list that the gearbox solver,
the friction law, the mode logic, the guards, the lock-up and the generated
kernels all read (one home for what each element is).

Each element X has a slip row d_X over the generalized speeds of
:mod:`hm440.physics.planetary` (slip_X = d_X . w, eqs. 2.2.3.3-7), the
kinematic constraint it closes when locked, and optionally a one-way sprag
in series (section 2.2.4).  C1 and C3 are parallel between the turbine and
the input sun: they share the one constraint w_T = w_SI ("C13"), and their
sprags carry opposite signs, so which of the two holds a locked C13 is the
one whose sprag can carry the reaction torque (:func:`carrier`).  That is
data here, not branches in the mode logic.
"""
from __future__ import annotations

from typing import NamedTuple

from . import planetary as pl


class FrictionElement(NamedTuple):
    name: str
    #: "clutch" (multi-plate, eq. 2.2.3.1), "band" (eq. 2.2.3.2) or "lockup"
    #: (the converter's lock-up clutch, plate law)
    kind: str
    #: d_X: slip_X = d_X . (w_P, w_T, w_SI, w_RR, w_SR, w_CR)
    slip_row: tuple
    #: the kinematic constraint d_X . w = 0 it closes when locked (shared by
    #: elements with the same row)
    constraint: str
    #: +1 / -1: a one-way sprag in series transmits torque of that sign only;
    #: 0: none
    sprag: float = 0.0


def _row(**coef) -> tuple:
    d = [0.0] * 6
    for k, v in coef.items():
        d[getattr(pl, k)] = v
    return tuple(d)


#: the seven elements, in the interface contract's order
SPEC = (
    FrictionElement("C1", "clutch", _row(T=1.0, SI=-1.0), "C13", +1.0),  # eq. 2.2.3.6
    FrictionElement("C2", "clutch", _row(T=1.0, RR=-1.0), "C2"),  # eq. 2.2.3.7
    FrictionElement("C3", "clutch", _row(T=1.0, SI=-1.0), "C13", -1.0),  # eq. 2.2.3.6
    FrictionElement("C4", "clutch", _row(SI=1.0), "C4"),  # eq. 2.2.3.3
    FrictionElement("B12", "band", _row(SR=1.0), "B12"),  # eq. 2.2.3.4
    FrictionElement("BR", "band", _row(RR=1.0), "BR"),  # eq. 2.2.3.5
    FrictionElement("LU", "lockup", _row(P=1.0, T=-1.0), "LU"),
)

ELEMENTS = tuple(e.name for e in SPEC)
BY_NAME = {e.name: e for e in SPEC}
#: element -> the constraint it closes
CONSTRAINT = {e.name: e.constraint for e in SPEC}
#: constraint -> its elements, in ELEMENTS order
MEMBERS = {c: tuple(e.name for e in SPEC if e.constraint == c) for c in CONSTRAINT.values()}
#: constraint -> the element whose row stands for it in a trial locked set
REPRESENTATIVE = {c: m[0] for c, m in MEMBERS.items()}
#: element -> its sprag's sign, for the elements with one
SPRAG = {e.name: e.sprag for e in SPEC if e.sprag}
#: the gearbox's elements (the lock-up clutch is the converter's)
GEARBOX = tuple(e.name for e in SPEC if e.kind != "lockup")


def carrier(constraint: str, reaction: float) -> str:
    """The element that holds ``constraint`` locked with reaction torque
    ``reaction``: itself for a constraint of one element; of parallel
    elements, the one whose sprag can carry that sign (a non-negative
    reaction: the positive sprag's)."""
    members = MEMBERS[constraint]
    if len(members) == 1:
        return members[0]
    want = 1.0 if reaction >= 0.0 else -1.0
    for n in members:
        if SPRAG.get(n, want) == want:
            return n
    raise ValueError(f"no element of {constraint} carries a torque of sign {want:+g}")

