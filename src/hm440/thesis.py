"""The thesis's printed constants, transcribed once, with where they are
printed: Appendix I (inertias, planetary moduli, clutch and band geometry,
vehicle), the friction law of section 2.2.3, the converter coefficients of
eqs. 2.2.4.1-3, the road load of eq. 2.3.2 and the shaft spring rate of
eq. 3.1.1; and the result tables the reproduction is judged by (Tables 3.1,
4.2.1, 4.2.2), used by the reference, the report and the tests alike.

This is a second, independent transcription beside :mod:`hm440.params`
(the model's single source of parameters): tests/test_thesis_constants.py
checks every entry against ``params.DEFAULT``, so a typo in either shows.
Keys are the dotted names of :func:`hm440.params.flat_items`.
"""
from __future__ import annotations

from typing import NamedTuple


class Printed(NamedTuple):
    value: float
    unit: str
    where: str


_AI = "Appendix I"

#: Appendix I, as printed
APPENDIX_I = {
    "inertias.I_E": Printed(0.087, "kg.m2", f"{_AI}, engine inertia"),
    "inertias.I_P": Printed(0.058, "kg.m2", f"{_AI}, pump inertia"),
    "inertias.I_T": Printed(0.05623, "kg.m2", f"{_AI}, lumped turbine inertia"),
    "inertias.I_SI": Printed(0.00102, "kg.m2", f"{_AI}, lumped input sun gear inertia"),
    "inertias.I_RR": Printed(0.00902, "kg.m2", f"{_AI}, lumped reaction ring gear inertia"),
    "inertias.I_SR": Printed(0.00452, "kg.m2", f"{_AI}, lumped reaction sun gear inertia"),
    "inertias.I_CR": Printed(0.005806, "kg.m2", f"{_AI}, lumped reaction carrier inertia"),
    "planetary.R_SI": Printed(0.2955, "1", f"{_AI}, input sun gear modulus"),
    "planetary.R_RI": Printed(0.7045, "1", f"{_AI}, input ring gear modulus"),
    "planetary.R_SR": Printed(0.3621, "1", f"{_AI}, reaction sun gear modulus"),
    "planetary.R_RR": Printed(0.6379, "1", f"{_AI}, reaction ring gear modulus"),
    "planetary.R_D": Printed(0.3521, "1", f"{_AI}, final drive modulus"),
    "clutches.C1.N": Printed(8, "1", f"{_AI}, plate clutches: input, number of surfaces"),
    "clutches.C1.R": Printed(0.052, "m", f"{_AI}, plate clutches: input, effective radius"),
    "clutches.C1.A": Printed(0.0070, "m2", f"{_AI}, plate clutches: input, piston area"),
    "clutches.C2.N": Printed(10, "1", f"{_AI}, plate clutches: second, number of surfaces"),
    "clutches.C2.R": Printed(0.055, "m", f"{_AI}, plate clutches: second, effective radius"),
    "clutches.C2.A": Printed(0.0075, "m2", f"{_AI}, plate clutches: second, piston area"),
    "clutches.C3.N": Printed(8, "1", f"{_AI}, plate clutches: third, number of surfaces"),
    "clutches.C3.R": Printed(0.050, "m", f"{_AI}, plate clutches: third, effective radius"),
    "clutches.C3.A": Printed(0.0059, "m2", f"{_AI}, plate clutches: third, piston area"),
    "clutches.C4.N": Printed(2, "1", f"{_AI}, plate clutches: fourth, number of surfaces"),
    "clutches.C4.R": Printed(0.055, "m", f"{_AI}, plate clutches: fourth, effective radius"),
    "clutches.C4.A": Printed(0.0078, "m2", f"{_AI}, plate clutches: fourth, piston area"),
    "clutches.B12.theta": Printed(12.0, "rad", f"{_AI}, bands: 1-2, wrap angle"),
    "clutches.B12.R": Printed(0.069, "m", f"{_AI}, bands: 1-2, drum radius"),
    "clutches.B12.A": Printed(0.0043, "m2", f"{_AI}, bands: 1-2, piston area"),
    "clutches.BR.theta": Printed(6.0, "rad", f"{_AI}, bands: reverse, wrap angle"),
    "clutches.BR.R": Printed(0.075, "m", f"{_AI}, bands: reverse, drum radius"),
    "clutches.BR.A": Printed(0.0044, "m2", f"{_AI}, bands: reverse, piston area"),
    "driveline.mass": Printed(1644.0, "kg", f"{_AI}, vehicle mass"),
    "driveline.tire_radius": Printed(0.3214, "m", f"{_AI}, tire radius"),
}

#: constants printed in the text of chapters 2 and 3
TEXT = {
    "friction.mu_static": Printed(0.1545, "1", "section 2.2.3, mu at zero slip"),
    "friction.mu_0": Printed(0.0631, "1", "section 2.2.3, mu = 0.0631 + 0.0504 exp(-0.033|w|)"),
    "friction.mu_1": Printed(0.0504, "1", "section 2.2.3, mu = 0.0631 + 0.0504 exp(-0.033|w|)"),
    "friction.mu_decay": Printed(0.033, "s/rad", "section 2.2.3, exp(-0.033|w|)"),
    "converter.pump[1]": Printed(3.4325e-3, "N.m.s2", "eq. 2.2.4.1, w_P^2"),
    "converter.pump[2]": Printed(2.2210e-3, "N.m.s2", "eq. 2.2.4.1, w_P w_T"),
    "converter.pump[3]": Printed(-4.6041e-3, "N.m.s2", "eq. 2.2.4.1, w_T^2"),
    "converter.turbine[1]": Printed(5.7656e-3, "N.m.s2", "eq. 2.2.4.2, w_P^2"),
    "converter.turbine[2]": Printed(3.107e-4, "N.m.s2", "eq. 2.2.4.2, w_P w_T"),
    "converter.turbine[3]": Printed(-5.4323e-3, "N.m.s2", "eq. 2.2.4.2, w_T^2"),
    "converter.coupling[1]": Printed(-6.7644e-3, "N.m.s2", "eq. 2.2.4.3, w_P^2"),
    "converter.coupling[2]": Printed(3.20084e-2, "N.m.s2", "eq. 2.2.4.3, w_P w_T"),
    "converter.coupling[3]": Printed(-2.52441e-2, "N.m.s2", "eq. 2.2.4.3, w_T^2"),
    "driveline.load_c0": Printed(158.2, "N", "eq. 2.3.2, T_L = (158.2 + 4.479e-2 V_kph^2) r"),
    "driveline.load_c2": Printed(4.479e-2, "N.h2/km2", "eq. 2.3.2"),
    "driveline.k": Printed(7625.0, "N.m/rad", "eq. 3.1.1 and section 3.1, shaft spring rate"),
}

PRINTED = {**APPENDIX_I, **TEXT}

#: Table 3.1: the on-coming clutch's energy in each open-loop upshift, J
TABLE_3_1_ENERGY = {"1-2": 15.9e3, "2-3": 7.61e3, "3-4": 5.04e3}
#: Table 4.2.1: the state at the 1-2 command (t0, s; speeds rad/s; T_S N.m;
#: dT_S N.m/s; ddT_S N.m/s^2, the desired second derivative)
TABLE_4_2_1 = {"t0": 6.900, "w_T": 369.71, "w_CR": 126.61, "T_S": 1569.8, "dT_S": -121.4,
               "ddT_S": 278.5, "w_V": 44.596}
#: Table 4.2.2: the state at t1, the start of the inertia phase
TABLE_4_2_2 = {"w_T": 394.72, "w_CR": 135.18, "T_S": 1544.4, "dT_S": -24.5, "w_V": 47.600}


class Claim(NamedTuple):
    """A thesis result the reproduction is judged by, with the tolerance the
    project claims for it.  ``kind``: "rel" (|ours/thesis - 1| <= tol), "abs"
    (|ours - thesis| <= tol, in ``unit``), "below" (a bound the thesis
    states: ours < thesis) or "none" (reported, not a target).  ``achieved``:
    what the model achieves, the basis of the tolerance (2-3x the achieved
    error, or the value's printed rounding where that is larger), or why a
    value is missed."""

    thesis: float
    unit: str
    where: str
    kind: str
    tol: float
    achieved: str
    miss: bool = False  #: a documented miss (the report marks it, the tests pin it)


#: The chapter 3 and 4 results, one entry per reported number (the report's
#: "target" column and the tests' limits both come from here).
CLAIMS = {
    # chapter 3, the open-loop run
    "open_loop.t0_1_2": Claim(
        6.90, "s", "section 3.1 / Table 4.2.1, 1-2 shift command", "abs", 0.15,
        "ours 6.413 s: a documented miss, the launch with our engine (docs/modelling.md, "
        "Engine) reaches 32.3 mph "
        "sooner", miss=True),
    **{f"open_loop.table_4_2_1.{k}": Claim(
        TABLE_4_2_1[k], u, f"Table 4.2.1, {k} at the 1-2 command", "rel", tol, a)
       for k, u, tol, a in (
           ("w_T", "rad/s", 0.02, "ours +0.75 %"), ("w_CR", "rad/s", 0.02, "ours +0.72 %"),
           ("T_S", "N.m", 0.005, "ours -0.15 %"), ("w_V", "rad/s", 0.02, "ours +0.75 %"))},
    "open_loop.table_4_2_1.dT_S": Claim(
        TABLE_4_2_1["dT_S"], "N.m/s", "Table 4.2.1, dT_S at the 1-2 command", "none", 0.0,
        "not a target: k (R_D w_CR - w_V) is the small difference of two speeds, 0.1 % of "
        "w_CR moves it by 340 N.m/s"),
    **{f"open_loop.table_3_1.{k}": Claim(E, "J", f"Table 3.1, on-coming energy {k}", "rel", tol, a)
       for (k, E), tol, a in zip(TABLE_3_1_ENERGY.items(), (0.05, 0.02, 0.005),
                                 ("ours -2.1 % (the shift starts 0.49 s early)", "ours +0.76 %",
                                  "ours -0.17 %"))},
    "open_loop.resonance_inertia_phase": Claim(
        161.6, "rad/s", "section 3.1, T_S oscillation in the 1-2 inertia phase (9 cycles)",
        "rel", 0.05, "ours -4.2 %: 0.35 s windows count whole half-cycles, and our slip at the "
        "lock is smaller; the analytic 160.5 rad/s is met to 0.03 %"),
    "open_loop.resonance_second_gear": Claim(
        71.81, "rad/s", "section 3.1, T_S oscillation in 2nd gear (4 cycles)", "rel", 0.02,
        "ours -0.74 %"),
    "open_loop.T_S_end_1_2": Claim(
        1500.0, "N.m", "section 3.1, T_S at the 1-2 shift end \"less than 1500\"", "below", 0.0,
        "ours 1297 N.m"),
    "open_loop.T_S_peak_1_2": Claim(
        2700.0, "N.m", "section 3.1, T_S peak after the 1-2 shift (Figure 3.1.4)", "rel", 0.10,
        "ours -7.9 %: the on-coming profile (docs/modelling.md, Open-loop shift control) "
        "meets Table 3.1 and the bound above at once"),
    # chapter 4, the closed-loop 1-2 shift
    "closed_loop.t1": Claim(7.248, "s", "section 4.2, the torque phase ends", "abs", 0.003,
                            "ours 7.248 s (the 1 ms decision grid)"),
    # Table 4.2.2 per quantity at 2.5-3x the largest error of the reference and
    # of every master at 1 ms (ours Gauss-Seidel and Jacobi, libcosim, Ecos)
    **{f"closed_loop.table_4_2_2.{k}": Claim(
        TABLE_4_2_2[k], u, f"Table 4.2.2, {k} at t1", "rel", tol, a)
       for k, u, tol, a in (
           ("w_T", "rad/s", 4.5e-4, "ours +0.0178 % (2.5x)"),
           ("w_CR", "rad/s", 4.5e-4, "ours -0.0165 % (2.7x)"),
           ("T_S", "N.m", 3e-5, "ours +0.0011 % (2.7x)"),
           ("dT_S", "N.m/s", 2e-3, "ours -0.052 % (Ecos) to -0.077 % (ours, Gauss-Seidel) "
            "(2.6x)"),
           ("w_V", "rad/s", 4.5e-4, "ours -0.0163 % (2.8x)"))},
    # after the shift: Figure 4.2.3 shows T_S flat once the shift ends
    "closed_loop.T_S_peak_to_peak_after": Claim(
        0.0, "N.m", "Figure 4.2.3, T_S flat after the shift end (peak-to-peak over the 0.5 s "
        "after it)", "abs", 0.6,
        "ours 0.21 N.m, the monolithic reference (2.8x); co-simulated, the sampled loop holds a "
        "limit cycle (9-33 N.m by master: a known limit, bounded separately in the tests)"),
    "closed_loop.phi": Claim(-0.0341, "rad", "section 4.2, phase of eq. 4.2.4", "abs", 2e-4,
                             "ours -0.03405 (the print rounds to 5e-5)"),
    "closed_loop.Delta": Claim(0.2968, "s", "section 4.2, period of eq. 4.2.4", "abs", 1e-4,
                               "ours 0.29678 (the print rounds to 5e-5)"),
    "closed_loop.t_end": Claim(7.548, "s", "section 4.2, the shift ends", "abs", 0.003,
                               "ours 7.549 s (one 1 ms decision later)"),
}


def within(key: str, ours: float) -> bool | None:
    """Whether ``ours`` meets claim ``key`` (None for a value that is not a
    target; False for NaN)."""
    c = CLAIMS[key]
    if c.kind == "none":
        return None
    if c.kind == "below":
        return bool(ours < c.thesis)
    err = abs(ours - c.thesis) / (abs(c.thesis) if c.kind == "rel" else 1.0)
    return bool(err <= c.tol)


def tolerance_text(key: str) -> str:
    """The claim's tolerance as the report prints it."""
    c = CLAIMS[key]
    return {"rel": f"{100 * c.tol:g} %", "abs": f"+-{c.tol:g} {c.unit}",
            "below": "below (a bound)", "none": "-"}[c.kind]


def describe(key: str, ours: float) -> str:
    """A test's failure message: thesis, ours, the difference, the tolerance
    and what the model achieves."""
    c = CLAIMS[key]
    diff = (ours - c.thesis) / abs(c.thesis)
    return (f"{key} ({c.where}): thesis {c.thesis:g} {c.unit}, ours {ours:.6g} ({diff:+.3%}), "
            f"tolerance {tolerance_text(key)}; achieved when set: {c.achieved}")
