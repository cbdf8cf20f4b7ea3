"""Fit of the engine's volumetric-efficiency curve (M8), printing the result.

Three conditions fix eta_peak, eta_curv and N_eta_peak of params.Engine
(with the Cho-Hedrick throttle, MAX = 0.20 kg/s): the full-throttle (90 deg)
steady-state torque peaks at 262 N.m (thesis) at 2000 rpm (thesis) and is
214 N.m at 3800 rpm (114 hp; GM's carbureted 3.8 L V6 of the period was rated
110 hp at 3800 rpm, and the thesis has "a 3.8 liter carbureted engine"): the
value at which the open-loop run reaches the 1-2 shift point with the shaft
torque of Table 4.2.1.
Run: python tools/engine_calibration.py
"""
from scipy.optimize import fsolve, minimize_scalar

from hm440.params import DEFAULT, RPM, with_values
from hm440.physics.engine import EnginePhysics


def curve(p):
    pk, cv, npk = p
    e = EnginePhysics(with_values(DEFAULT.engine, {"eta_peak": pk, "eta_curv": cv,
                                                   "N_eta_peak": npk * RPM}))
    r = minimize_scalar(lambda n: -e.steady_torque(90, n * RPM), bounds=(1000, 4000),
                        method="bounded", options={"xatol": 0.01})
    return r.x, -r.fun, e.steady_torque(90, 3800 * RPM)


def main():
    sol = fsolve(lambda p: [curve(p)[1] - 262.0, (curve(p)[0] - 2000.0) / 100.0,
                            curve(p)[2] - 214.0],
                 [DEFAULT.engine.eta_peak, DEFAULT.engine.eta_curv,
                  DEFAULT.engine.N_eta_peak / RPM])
    n, t, t44 = curve(sol)
    print(f"fit: eta_peak={sol[0]:.4f} eta_curv={sol[1]:.4f} N_eta_peak={sol[2]:.0f} rpm")
    print(f"  -> peak {t:.2f} N.m at {n:.0f} rpm, {t44:.1f} N.m at 3800 rpm")
    n, t, t44 = curve([DEFAULT.engine.eta_peak, DEFAULT.engine.eta_curv,
                       DEFAULT.engine.N_eta_peak / RPM])
    print(f"params.py: peak {t:.2f} N.m at {n:.0f} rpm, {t44:.1f} N.m at 3800 rpm")


if __name__ == "__main__":
    main()
