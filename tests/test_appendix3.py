"""The generic solver ("Gearbox solver") against the closed forms of Appendix III.

The closed forms are implemented here independently, with numpy, from the
Appendix II moduli A-F (written out again below from eqs. II.3-II.8) and the
I_EQ definitions of each mode.  Random torque vectors T-bar (eq. III.1.10)
are applied to both; accelerations and reaction torques must agree to 1e-9
relative.

Typos in the appendix, and what we implement instead:
* III.1.3 prints T_T - T_C2 - (T_C1 - T_C3); III.1.13 and the bond graph
  have T_C1 + T_C3 (both clutches act between turbine and input sun).
* III.3.13 prints I_RR dw_CR/dt in the first line; the second line and
  III.3.14 have I_RR dw_T/dt (= dw_RR/dt with C2 locked).
* III.4.7 prints T_BP for T_BR; III.9.7 prints T_SR n_D for T_S R_D;
  III.9.14 prints T_BF - T_BR for T_BR - T_RR; III.10.18 labels its second
  row RT_C3 where III.10.13-17 derive RT_C4.
* Section 3.1 cites III.7.11 for the 2nd-gear I_EQ; the 2nd-gear mode is
  III.8 (III.8.11), and it quotes I_EQ = I_CR + I_SI c22^2 for the inertia
  phase where III.5.11 gives I_CR + I_RR c12^2 + I_SI c22^2 (the value
  0.0367 it quotes is the latter).
* The start of III.7 (1st gear) is missing from the text; its closed form is
  taken from III.7.10-18, which are complete.
"""
import numpy as np
import pytest

from hm440.physics import planetary as pl

SI, RI, SR, RR = 0.2955, 0.7045, 0.3621, 0.6379  # Appendix I moduli
I_T, I_SI, I_RR, I_SR, I_CR = 0.05623, 0.00102, 0.00902, 0.00452, 0.005806
k = 1 - RI * RR
A = np.array([[-SI * RR, k], [SI * SR, RI * SR]]) / SR  # II.3
B = np.array([[SR, -RI * SR], [-SI * RR, SI]]) / (SI * SR)  # II.4
C = np.array([[-SI * SR, SI], [-SR, k]]) / (SI * RR)  # II.5
D = np.array([[SI, RI * SR], [SI * RR, SR]]) / k  # II.6
E = np.array([[k, -RI * SR], [SI * RR, SI * SR]]) / SI  # II.7
F = np.array([[k, -SI], [SR, -SI * SR]]) / (RI * SR)  # II.8
J = np.diag([-1.0, 1.0])


def closed_form(mode, Tb):
    """Accelerations {speed: value} and reactions {element: value} of the
    Appendix III mode for torque vector Tb."""
    a11, a12, a21, a22 = A[0, 0], A[0, 1], A[1, 0], A[1, 1]
    b11, b12, b21, b22 = B[0, 0], B[0, 1], B[1, 0], B[1, 1]
    c11, c12, c21, c22 = C[0, 0], C[0, 1], C[1, 0], C[1, 1]
    d11, d12, d21, d22 = D[0, 0], D[0, 1], D[1, 0], D[1, 1]
    e11, e12, e21, e22 = E[0, 0], E[0, 1], E[1, 0], E[1, 1]
    f11, f12, f21, f22 = F[0, 0], F[0, 1], F[1, 0], F[1, 1]
    T = np.asarray(Tb)
    if mode == "III.1":
        wT = (T[0] - T[1] - T[3] - T[2]) / I_T  # III.1.13
        Ieq = np.diag([I_SI, I_CR]) + A.T @ np.diag([I_SR, I_RR]) @ A  # III.1.12
        N = np.array([[0, 1, a21, 1, -1, -a11, -a21, 0], [0, 0, a22, 0, 0, -a12, -a22, -1]])
        wSI, wCR = np.linalg.solve(Ieq, N @ T)  # III.1.14
        return {"w_T": wT, "w_SI": wSI, "w_CR": wCR}, {}
    if mode == "III.2":
        Ieq1 = np.diag([I_T + I_SI, I_CR]) + A.T @ np.diag([I_SR, I_RR]) @ A  # III.2.11
        N = np.array([[1, 0, a21 - 1, 0, -1, -a11, -a21, 0], [0, 0, a22, 0, 0, -a12, -a22, -1]])
        acc = np.linalg.solve(Ieq1, N @ T)  # III.2.12
        Ieq2 = np.array([I_SI, 0]) + np.array([a11, a21]) @ np.diag([I_SR, I_RR]) @ A  # III.2.15
        rt = Ieq2 @ acc + np.array([0, 0, -a21, 0, 1, a11, a21, 0]) @ T  # III.2.16
        return {"w_T": acc[0], "w_CR": acc[1]}, {"C1": rt}
    if mode == "III.3":
        Ieq1 = np.diag([I_T + I_RR, I_CR]) + B.T @ np.diag([I_SI, I_SR]) @ B  # III.3.11
        N = np.array([[1, b11 - 1, 0, b11 - 1, -b11, -b21, -1, 0],
                      [0, b12, 0, b12, -b12, -b22, 0, -1]])
        acc = np.linalg.solve(Ieq1, N @ T)  # III.3.12
        Ieq2 = np.array([I_RR, 0]) + np.array([b11, b21]) @ np.diag([I_SI, I_SR]) @ B  # III.3.15
        rt = Ieq2 @ acc + np.array([0, -b11, 0, -b11, b11, b21, 1, 0]) @ T  # III.3.16
        return {"w_T": acc[0], "w_CR": acc[1]}, {"C2": rt}
    if mode == "III.4":
        L = np.array([[0, 0], [a12, a22]])
        R = np.array([[0, a12], [0, a22]])
        Ieq1 = np.diag([I_T, I_CR]) + L @ np.diag([I_SR, I_RR]) @ R  # III.4.11
        N = np.array([[1, -1, -1, -1, 0, 0, 0, 0], [0, 0, a22, 0, 0, -a12, -a22, -1]])
        acc = np.linalg.solve(Ieq1, N @ T)  # III.4.12
        Ieq2 = np.array([a11, a21]) @ np.diag([I_SR, I_RR]) @ R  # III.4.15
        rt = -Ieq2 @ acc + np.array([0, 1, a21, 1, 0, -a11, -a21, 0]) @ T  # III.4.16
        return {"w_T": acc[0], "w_CR": acc[1]}, {"C4": rt}
    if mode == "III.5":
        L = np.array([[0, 0], [c12, c22]])
        R = np.array([[0, c12], [0, c22]])
        Ieq1 = np.diag([I_T, I_CR]) + L @ np.diag([I_RR, I_SI]) @ R  # III.5.11
        N = np.array([[1, -1, -1, -1, 0, 0, 0, 0], [0, c22, c12, c22, -c22, 0, -c12, -1]])
        acc = np.linalg.solve(Ieq1, N @ T)  # III.5.12
        Ieq2 = np.array([c11, c21]) @ np.diag([I_RR, I_SI]) @ R  # III.5.15
        rt = -Ieq2 @ acc + np.array([0, c21, c11, c21, -c21, 0, -c11, 0]) @ T  # III.5.17
        return {"w_T": acc[0], "w_CR": acc[1]}, {"B12": rt}
    if mode == "III.6":
        L = np.array([[0, 0], [b12, b22]])
        R = np.array([[0, b12], [0, b22]])
        Ieq1 = np.diag([I_T, I_CR]) + L @ np.diag([I_SI, I_SR]) @ R  # III.6.11
        N = np.array([[1, -1, -1, -1, 0, 0, 0, 0], [0, b12, 0, b12, -b12, -b22, 0, -1]])
        acc = np.linalg.solve(Ieq1, N @ T)  # III.6.12
        Ieq2 = np.array([b11, b21]) @ np.diag([I_SI, I_SR]) @ R  # III.6.15
        rt = -Ieq2 @ acc + np.array([0, b11, 1, b11, -b11, -b21, 0, 0]) @ T  # III.6.16
        return {"w_T": acc[0], "w_CR": acc[1]}, {"BR": rt}
    if mode == "III.7":
        d = np.array([d11, d21])
        Ieq1 = I_T + I_SI + d @ np.diag([I_RR, I_CR]) @ d  # III.7.11
        wT = np.array([1, 0, d11 - 1, 0, -1, 0, -d11, -d21]) @ T / Ieq1  # III.7.12
        Ieq2 = np.array([I_SI, 0]) - J @ D.T @ np.diag([I_RR, I_CR]) @ d  # III.7.17
        rt = Ieq2 * wT + np.array([[0, 0, -d11, 0, 1, 0, d11, d21],
                                   [0, 0, d12, 0, 0, 0, -d12, -d22]]) @ T  # III.7.18
        return {"w_T": wT, "w_CR": d21 * wT}, {"C1": rt[0], "B12": rt[1]}
    if mode == "III.8":
        e = np.array([e11, e21])
        Ieq1 = I_T + I_RR + e @ np.diag([I_SI, I_CR]) @ e  # III.8.11
        wT = np.array([1, e11 - 1, 0, e11 - 1, -e11, 0, -1, -e21]) @ T / Ieq1  # III.8.12
        Ieq2 = np.array([I_RR, 0]) - J @ E.T @ np.diag([I_SI, I_CR]) @ e  # III.8.17
        rt = Ieq2 * wT + np.array([[0, -e11, 0, -e11, e11, 0, 1, e21],
                                   [0, e12, 0, e12, -e12, 0, 0, -e22]]) @ T  # III.8.18
        return {"w_T": wT, "w_CR": e21 * wT}, {"C2": rt[0], "B12": rt[1]}
    if mode == "III.9":
        f = np.array([f11 + f12, f21 + f22])
        Ieq1 = I_T + I_SI + I_RR + f @ np.diag([I_SR, I_CR]) @ f  # III.9.12
        wT = np.array([1, 0, 0, 0, -1, -f[0], -1, -f[1]]) @ T / Ieq1  # III.9.13
        Ieq2 = np.array([I_RR, I_SI]) + F.T @ np.diag([I_SR, I_CR]) @ f  # III.9.18
        rt = Ieq2 * wT + np.array([[0, 0, 0, 0, 0, f11, 1, f21],
                                   [0, 0, 0, 0, 1, f12, 0, f22]]) @ T  # III.9.19
        return {"w_T": wT, "w_CR": f[1] * wT}, {"C2": rt[0], "C3": rt[1]}
    if mode == "III.10":
        f = np.array([f11, f21])
        Ieq1 = I_T + I_RR + f @ np.diag([I_SR, I_CR]) @ f  # III.10.11
        wT = np.array([1, -1, 0, -1, 0, -f11, -1, -f21]) @ T / Ieq1  # III.10.12
        Ieq2 = np.array([I_RR, 0]) - J @ F.T @ np.diag([I_SR, I_CR]) @ f  # III.10.17
        rt = Ieq2 * wT + np.array([[0, 0, 0, 0, 0, f11, 1, f21],
                                   [0, 1, 0, 1, 0, -f12, 0, -f22]]) @ T  # III.10.18
        return {"w_T": wT, "w_CR": f21 * wT}, {"C2": rt[0], "C4": rt[1]}
    raise KeyError(mode)


MODES = {
    "III.1": set(), "III.2": {"C1"}, "III.3": {"C2"}, "III.4": {"C4"},
    "III.5": {"B12"}, "III.6": {"BR"}, "III.7": {"C1", "B12"},
    "III.8": {"C2", "B12"}, "III.9": {"C2", "C3"}, "III.10": {"C2", "C4"},
}
NAMES = ["C1", "C2", "C3", "C4", "B12", "BR"]
IDX = {"w_T": pl.T, "w_SI": pl.SI, "w_CR": pl.CR}


def generic(solver, locked, Tb):
    R_D = solver.params.planetary.R_D
    friction = {n: Tb[1 + i] for i, n in enumerate(NAMES) if n not in locked}
    if locked & {"C1", "C3"}:  # the shared constraint: neither slips
        friction.pop("C1", None)
        friction.pop("C3", None)
    Q = solver.generalized_forces(0.0, 0.0, Tb[0], Tb[7] / R_D, friction)
    return solver.solve(locked, Q)


def test_moduli_match_appendix_ii(params):
    got = pl.moduli(params.planetary)
    for name, ref in zip("ABCDEF", (A, B, C, D, E, F)):
        assert np.allclose(got[name], ref, rtol=1e-14, atol=0), name


def test_moduli_satisfy_the_planetary_constraints():
    """Each modulus maps its independent pair to speeds that satisfy
    eqs. 2.2.2.5-6 (checks the appendix itself, independent of our code)."""
    rng = np.random.default_rng(1)
    order = {"A": (("SR", "RR"), ("SI", "CR")), "B": (("SI", "SR"), ("RR", "CR")),
             "C": (("RR", "SI"), ("SR", "CR")), "D": (("RR", "CR"), ("SI", "SR")),
             "E": (("SI", "CR"), ("RR", "SR")), "F": (("SR", "CR"), ("RR", "SI"))}
    for name, M in zip("ABCDEF", (A, B, C, D, E, F)):
        out, inp = order[name]
        x = rng.normal(size=2)
        w = dict(zip(inp, x))
        w.update(zip(out, M @ x))
        assert abs(w["RR"] - SI * w["SI"] - RI * w["CR"]) < 1e-12, name  # 2.2.2.5
        assert abs(w["CR"] - SR * w["SR"] - RR * w["RR"]) < 1e-12, name  # 2.2.2.6


@pytest.mark.parametrize("mode", list(MODES))
def test_generic_solver_reproduces_appendix_iii(solver, mode):
    rng = np.random.default_rng(int(mode.split(".")[1]))  # fixed per mode, every process
    locked = MODES[mode]
    for _ in range(20):
        Tb = rng.uniform(-500.0, 500.0, size=8)
        acc_ref, rt_ref = closed_form(mode, Tb)
        acc, rt = generic(solver, locked, Tb)
        scale = max(abs(v) for v in acc_ref.values())
        for name, ref in acc_ref.items():
            assert abs(acc[IDX[name]] - ref) <= 1e-9 * scale, (mode, name, acc[IDX[name]], ref)
        assert set(rt) == set(rt_ref) | (set(locked) - set(rt_ref))
        if rt_ref:
            rscale = max(abs(v) for v in rt_ref.values())
            for name, ref in rt_ref.items():
                assert abs(rt[name] - ref) <= 1e-9 * rscale, (mode, name, rt[name], ref)


def test_the_generic_solver_caches_one_factorization_per_locked_set(params):
    from hm440.physics.gearbox import GearboxSolver
    s = GearboxSolver(params)
    for _ in range(3):
        generic(s, {"C2", "B12"}, np.ones(8))
    generic(s, {"B12"}, np.ones(8))
    assert len(s._cache) == 2


def test_redundant_locked_sets_are_refused(solver):
    with pytest.raises(ValueError, match="redundant"):
        solver.solve({"C1", "C2", "C4", "B12"}, [0.0] * 6)
    with pytest.raises(ValueError, match="share one constraint"):
        solver.solve({"C1", "C3"}, [0.0] * 6)
