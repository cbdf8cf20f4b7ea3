"""A mutation run you can repeat (issue 15, item 7): physical mutations of
listed parameters and laws, one at a time, each in a copy of src/ and
tests/, against the fast physics and thesis tests; prints which test
caught each mutant and the caught/total score.

Run: python benchmarks/mutations.py [name ...]    (about 5 min for all)
A mutant is caught when pytest fails (the first failing test is named).
"""
from __future__ import annotations

import pathlib
import re
import shutil
import subprocess
import sys
import tempfile
import time

ROOT = pathlib.Path(__file__).resolve().parents[1]
TESTS = ["tests/test_thesis_constants.py", "tests/test_kinematics_inertias.py",
         "tests/test_converter_friction.py", "tests/test_driveline.py", "tests/test_engine.py",
         "tests/test_appendix3.py", "tests/test_mode_logic.py", "tests/test_kernels.py",
         "tests/test_regression_pins.py", "tests/test_reference_open_loop.py",
         "tests/test_closed_loop.py"]

#: (name, file under src/hm440, text, replacement): each text occurs exactly once
MUTANTS = [
    ("C4 piston area 0.0078 -> 0.0087", "params.py",
     "C4: PlateClutch = PlateClutch(N=2, R=0.055, A=0.0078)",
     "C4: PlateClutch = PlateClutch(N=2, R=0.055, A=0.0087)"),
    ("C1 plates 8 -> 7", "params.py",
     "C1: PlateClutch = PlateClutch(N=8, R=0.052, A=0.0070)",
     "C1: PlateClutch = PlateClutch(N=7, R=0.052, A=0.0070)"),
    ("B12 wrap angle 12.0 -> 11.0", "params.py",
     "B12: Band = Band(theta=12.0, R=0.069, A=0.0043)",
     "B12: Band = Band(theta=11.0, R=0.069, A=0.0043)"),
    ("vehicle mass 1644 -> 1600", "params.py",
     "mass: float = 1644.0", "mass: float = 1600.0"),
    ("tire radius 0.3214 -> 0.33", "params.py",
     "tire_radius: float = 0.3214", "tire_radius: float = 0.33"),
    ("shaft rate 7625 -> 7000", "params.py", "k: float = 7625.0", "k: float = 7000.0"),
    ("final drive 0.3521 -> 0.36", "params.py", "R_D: float = 0.3521", "R_D: float = 0.36"),
    ("turbine inertia +10 %", "params.py", "I_T: float = 0.05623", "I_T: float = 0.061853"),
    ("no aerodynamic road load", "params.py", "load_c2: float = 4.479e-2",
     "load_c2: float = 0.0"),
    ("static mu 0.1545 -> 0.14", "params.py", "mu_static: float = 0.1545",
     "mu_static: float = 0.14"),
    ("pump coefficient w_P^2 +5 %", "params.py", "pump: tuple = (3.4325e-3,",
     "pump: tuple = (3.604125e-3,"),
    ("engine air coefficient +2 %", "params.py", "c_ma: float = 379.36",
     "c_ma: float = 386.9472"),
    ("band law: exp(mu theta) - 1 -> mu theta", "physics/friction.py",
     "return elem.A * elem.R * math.expm1(mu_value * elem.theta)",
     "return elem.A * elem.R * (mu_value * elem.theta)"),
    ("dynamic mu without its exponential term", "physics/friction.py",
     "return fr.mu_0 + fr.mu_1 * math.exp(-fr.mu_decay * abs(w))", "return fr.mu_0"),
    ("sprags ignored", "physics/friction.py",
     "if s is not None and torque * s < 0.0:", "if False:"),
    ("lock-up without momentum projection", "physics/transmission.py",
     "            w = [sum(P[i][j] * w[j] for j in range(6)) for i in range(6)]\n", ""),
]


def run_one(name, rel, old, new, python):
    with tempfile.TemporaryDirectory(prefix="hm440-mutant-") as tmp:
        tmp = pathlib.Path(tmp)
        for d in ("src", "tests", "fmus", "ssp"):
            shutil.copytree(ROOT / d, tmp / d)
        shutil.copy(ROOT / "pyproject.toml", tmp / "pyproject.toml")
        target = tmp / "src" / "hm440" / rel
        text = target.read_text()
        if text.count(old) != 1:
            return name, "NOT APPLIED (text not found exactly once)", 0.0
        target.write_text(text.replace(old, new))
        t0 = time.perf_counter()
        r = subprocess.run([python, "-m", "pytest", "-x", "-q", "-p", "no:cacheprovider",
                            *TESTS], cwd=tmp, capture_output=True, text=True,
                           env={"PYTHONPATH": str(tmp / "src"), "PATH": "/usr/bin:/bin"})
        dt = time.perf_counter() - t0
        if r.returncode == 0:
            return name, "SURVIVED", dt
        m = re.search(r"^FAILED (\S+)", r.stdout, re.M)
        return name, f"caught by {m.group(1) if m else 'pytest exit ' + str(r.returncode)}", dt


def main(argv):
    python = sys.executable
    chosen = [m for m in MUTANTS if not argv or any(a in m[0] for a in argv)]
    # the unmutated copy must pass, or no mutant means anything
    base = run_one("(none)", "params.py", "RPM = 2.0", "RPM = 2.0", python)
    print(f"{'unmutated':45s} {base[1] if base[1] != 'SURVIVED' else 'passes'} ({base[2]:.0f} s)")
    if base[1] != "SURVIVED":
        raise SystemExit("the unmutated copy fails its tests: fix that first")
    caught = 0
    for name, rel, old, new in chosen:
        n, res, dt = run_one(name, rel, old, new, python)
        caught += res.startswith("caught")
        print(f"{n:45s} {res} ({dt:.0f} s)", flush=True)
    print(f"score: {caught}/{len(chosen)} mutants caught")
    return 0 if caught == len(chosen) else 1


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
