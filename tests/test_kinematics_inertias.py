"""Table 2.2.1 ratios, the equivalent inertias and shaft resonances of
section 3.1, and the section 4.1 control coefficients, all from the generic
solver."""
import math

import pytest

from hm440.control.plant_model import shift_model_12
from hm440.physics import planetary as pl
from hm440.physics.gearbox import GEARS


def rel(a, b):
    return abs(a - b) / abs(b)


@pytest.mark.parametrize("gear,thesis", [(1, 8.32), (2, 4.46), (3, 2.84), (-1, -6.76)])
def test_overall_ratios_of_table_2_2_1(solver, gear, thesis):
    assert rel(solver.overall_ratio(GEARS[gear]), thesis) < 0.005


def test_fourth_gear_ratio_documented_difference(solver, params):
    """Thesis 1.99; ours 2.0009 (0.55 % above). Appendix I gives R_RI =
    0.7045, so 4th gear w_T/w_CR = R_RI = 0.7045 and the overall ratio is
    R_RI / R_D = 2.0009; Table 2.2.1's 1.99 is the nominal 0.70 x 2.84 = 1.988.
    The difference is the table's rounding of the 4th-gear ratio, not the
    solver: the kinematic value must equal R_RI / R_D exactly."""
    ours = solver.overall_ratio(GEARS[4])
    assert ours == pytest.approx(params.planetary.R_RI / params.planetary.R_D, rel=1e-12)
    assert rel(ours, 1.99) == pytest.approx(0.0055, abs=0.0003)


def test_gear_ratios_of_section_4(solver):
    """2.92 (eq. 4.1.1.13) and 1.57 (eq. 4.1.2.5)."""
    assert rel(solver.gear_ratio(GEARS[1]), 2.92) < 0.001
    assert rel(solver.gear_ratio(GEARS[2]), 1.57) < 0.003


def test_inertia_phase_equivalent_inertia(solver):
    """III.5.11: I_EQ = I_CR + I_RR c12^2 + I_SI c22^2 = 0.0367 kg.m^2."""
    I_eq = solver.effective_inertia({"B12"}, pl.CR)
    assert I_eq == pytest.approx(0.0367, abs=5e-5)


def test_second_gear_equivalent_inertia(solver):
    """III.8.11: I_EQ1 = 0.0712 kg.m^2 (referred to the turbine)."""
    I_eq = solver.effective_inertia(GEARS[2], pl.T)
    assert I_eq == pytest.approx(0.0712, abs=5e-5)


def test_analytic_shaft_resonances(solver, params):
    """Section 3.1: sqrt(k / (I_EQ G^2)) = 160.5 rad/s (inertia phase,
    G = final drive 2.84) and 73.37 rad/s (2nd gear, G = 4.46).  Ours uses
    the solver's ratios (2.840, 4.452), hence 0.2 % above in 2nd gear."""
    k = params.driveline.k
    R_D = params.planetary.R_D
    w_ip = math.sqrt(k / (solver.effective_inertia({"B12"}, pl.CR) / R_D ** 2))
    G2 = solver.overall_ratio(GEARS[2])
    w_2 = math.sqrt(k / (solver.effective_inertia(GEARS[2], pl.T) * G2 ** 2))
    assert rel(w_ip, 160.5) < 0.002
    assert rel(w_2, 73.37) < 0.003


def test_control_coefficients_of_section_4_1(params, solver):
    """Thesis: 4.8558, 2.2498, 1.6624 (4.1.1.13); 4.9593, 42.7438, 27.2663
    (4.1.2.1-2).  Ours from the solver, within 0.3 %.  The thesis's engine-side
    coefficients imply about 0.0004 kg.m^2 more lumped inertia than Appendix I
    sums to (I_E + I_P + I_T = 0.20123): 1/4.9593 = 0.20164."""
    m = shift_model_12(params, solver)
    for ours, thesis in [(m.a_E, 4.8558), (m.a_C2, 2.2498), (m.a_S, 1.6624),
                         (m.b_E, 4.9593), (m.c_C2, 42.7438), (m.c_S, 27.2663)]:
        assert rel(ours, thesis) < 0.003, (ours, thesis)
    inr = params.inertias
    ours_I = inr.I_E + inr.I_P + inr.I_T
    assert 1.0 / m.b_E == pytest.approx(ours_I, rel=1e-12)
    assert 1.0 / 4.9593 - ours_I == pytest.approx(0.0004, abs=0.00005)
    # first gear: the whole powertrain referred to the turbine, same 0.0004
    assert 1.0 / 4.8558 - 1.0 / m.a_E == pytest.approx(0.0004, abs=0.00005)


def test_control_coefficients_follow_the_parameters(params):
    """The coefficients are derived, not copied: a 10 % heavier turbine
    changes b_E accordingly."""
    from hm440.params import with_values
    heavier = with_values(params, {"inertias.I_T": params.inertias.I_T * 1.1})
    inr = heavier.inertias
    assert shift_model_12(heavier).b_E == pytest.approx(1.0 / (inr.I_E + inr.I_P + inr.I_T),
                                                        rel=1e-12)
