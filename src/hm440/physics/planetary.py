"""Compound planetary of the HM440 (thesis 2.2.1-2.2.2, Appendix II).

Generalized speeds, in this order everywhere in the package::

    w_P   engine + pump          w_T   turbine
    w_SI  input sun              w_RR  reaction ring = input carrier
    w_SR  reaction sun           w_CR  reaction carrier = input ring

Two constraints hold always (eqs. 2.2.2.5-6)::

    w_RR = R_SI w_SI + R_RI w_CR
    w_CR = R_SR w_SR + R_RR w_RR
"""
from __future__ import annotations

from ..params import Planetary

COORDS = ("w_P", "w_T", "w_SI", "w_RR", "w_SR", "w_CR")
P, T, SI, RR, SR, CR = range(6)


def constraint_rows(pl: Planetary):
    """Rows G with G . w = 0 for eqs. 2.2.2.5 and 2.2.2.6."""
    g5 = [0.0] * 6
    g5[RR], g5[SI], g5[CR] = 1.0, -pl.R_SI, -pl.R_RI  # eq. 2.2.2.5
    g6 = [0.0] * 6
    g6[CR], g6[SR], g6[RR] = 1.0, -pl.R_SR, -pl.R_RR  # eq. 2.2.2.6
    return [g5, g6]


def moduli(pl: Planetary) -> dict:
    """Multiport moduli A-F of Appendix II (eqs. II.3-II.8), as 2x2 lists.

    A: (w_SR, w_RR) = A (w_SI, w_CR)      B: (w_SI, w_SR) = B (w_RR, w_CR)
    C: (w_RR, w_SI) = C (w_SR, w_CR)      D: (w_RR, w_CR) = D (w_SI, w_SR)
    E: (w_SI, w_CR) = E (w_RR, w_SR)      F: (w_SR, w_CR) = F (w_RR, w_SI)
    """
    SI_, RI, SR_, RR_ = pl.R_SI, pl.R_RI, pl.R_SR, pl.R_RR
    k = 1.0 - RI * RR_

    def scaled(f, m):
        return [[f * x for x in row] for row in m]

    return {
        "A": scaled(1.0 / SR_, [[-SI_ * RR_, k], [SI_ * SR_, RI * SR_]]),
        "B": scaled(1.0 / (SI_ * SR_), [[SR_, -RI * SR_], [-SI_ * RR_, SI_]]),
        "C": scaled(1.0 / (SI_ * RR_), [[-SI_ * SR_, SI_], [-SR_, k]]),
        "D": scaled(1.0 / k, [[SI_, RI * SR_], [SI_ * RR_, SR_]]),
        "E": scaled(1.0 / SI_, [[k, -RI * SR_], [SI_ * RR_, SI_ * SR_]]),
        "F": scaled(1.0 / (RI * SR_), [[k, -SI_], [SR_, -SI_ * SR_]]),
    }
