"""The hybrid RK4 stepper ("Integration") and the standard-library-only rule for the
code the FMUs carry."""
import ast
import math
import pathlib
import sys

import pytest

from hm440.integrate import hybrid_step, rk4

SRC = pathlib.Path(__file__).resolve().parents[1] / "src" / "hm440"


class Oscillator:
    """x'' = -x, with an event when x crosses zero (x reset to exactly 0)."""

    def __init__(self):
        self.crossings = []

    def derivatives(self, t, x, mode):
        return [x[1], -x[0]]

    def select_mode(self, t, x, mode):
        return mode

    def guards(self, t, x, mode):
        return {"x": x[0]} if x[0] != 0.0 else {}

    def guard_values(self, t, x, mode, keys):
        return {"x": x[0]}

    def on_event(self, t, x, mode, keys):
        self.crossings.append(t)
        return [0.0, x[1]], mode

    def after_step(self, t, x, mode):
        pass


def test_rk4_is_fourth_order():
    errs = []
    for h in (0.1, 0.05):
        s, x, t = Oscillator(), [1.0, 0.0], 0.0
        for _ in range(int(round(1.0 / h))):
            x = rk4(s, t, x, None, h)
            t += h
        errs.append(abs(x[0] - math.cos(1.0)))
    assert 14.0 < errs[0] / errs[1] < 18.0


def test_events_are_located_inside_the_step():
    s, x, t = Oscillator(), [1.0, 0.0], 0.0
    h = 1e-3
    for _ in range(2000):
        x, _, _ = hybrid_step(s, t, x, None, h)
        t += h
    assert len(s.crossings) == 1
    assert s.crossings[0] == pytest.approx(math.pi / 2, abs=1e-9)


RUNTIME = ["params.py", "params_engine.py", "params_control.py", "units.py", "integrate.py",
           "models", "physics", "control", "cycles", "fmu/interfaces.py", "fmu/unit_tables.py"]


def _imports(path):
    tree = ast.parse(path.read_text())
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for a in node.names:
                yield a.name.split(".")[0], 0
        elif isinstance(node, ast.ImportFrom):
            yield (node.module or "").split(".")[0], node.level


def test_runtime_code_is_standard_library_only():
    """What the FMUs carry imports only the standard library (DESIGN 5) and
    only relative imports within the package (so a renamed copy works)."""
    stdlib = sys.stdlib_module_names
    files = []
    for item in RUNTIME:
        p = SRC / item
        files += sorted(p.rglob("*.py")) if p.is_dir() else [p]
    assert files
    for f in files:
        for mod, level in _imports(f):
            if level:
                continue
            assert mod in stdlib or mod == "__future__", f"{f.name} imports {mod}"
            assert mod != "hm440", f"{f.name}: absolute import of hm440"


def test_runtime_code_imports_its_modules_at_load_time():
    """No import inside a function of a module the file does not import at
    its top: an FMU loaded twice in one process (a sweep's worker, a master
    run twice) shares its runtime package in sys.modules with the first,
    whose unzip folder may be gone, so a module imported late would be
    looked for there (found by a run with the observer on)."""
    files = []
    for item in RUNTIME:
        p = SRC / item
        files += sorted(p.rglob("*.py")) if p.is_dir() else [p]
    for f in files:
        tree = ast.parse(f.read_text())
        top = {(n.module, n.level) for n in tree.body if isinstance(n, ast.ImportFrom)}
        top |= {(a.name, 0) for n in tree.body if isinstance(n, ast.Import) for a in n.names}
        for node in ast.walk(tree):
            if isinstance(node, ast.FunctionDef):
                for sub in ast.walk(node):
                    if isinstance(sub, ast.ImportFrom) and sub.level:
                        assert (sub.module, sub.level) in top, (
                            f"{f.relative_to(SRC)}:{sub.lineno} imports .{sub.module} late")


@pytest.mark.parametrize("name", ["slave.py", "bridge.py", "fmu_state.py", "loading.py"])
def test_fmu_slave_imports_only_stdlib_and_pythonfmu(name):
    """fmu/slave.py and fmu/bridge.py run inside the FMU next to the
    pythonfmu copy it ships."""
    for mod, level in _imports(SRC / "fmu" / name):
        if not level:
            assert mod in sys.stdlib_module_names or mod in ("__future__", "pythonfmu"), mod


def test_the_build_ships_exactly_the_checked_runtime():
    from hm440.fmu.build import runtime_files

    shipped = {str(f.relative_to(SRC)) for f in runtime_files()}
    checked = set()
    for item in RUNTIME + ["fmu/slave.py", "fmu/bridge.py", "fmu/fmu_state.py", "fmu/loading.py",
                           "__init__.py",
                           "fmu/__init__.py"]:
        p = SRC / item
        checked |= {str(f.relative_to(SRC)) for f in (p.rglob("*.py") if p.is_dir() else [p])}
    assert {f for f in shipped if f.endswith(".py")} <= checked
    # the one kind of data it ships: the drive cycles' traces and their source
    from hm440.cycles import FILES

    assert {f for f in shipped if not f.endswith(".py")} == {
        f"cycles/{n}" for n in (*FILES.values(), "SOURCE.md")}
