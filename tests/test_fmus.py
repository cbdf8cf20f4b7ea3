"""The four FMUs: validation, standalone runs, step-for-step equality with
the physics core, several instances, reset, state, bad input."""
import json
import math
import os
import pathlib
import subprocess
import sys

import numpy as np
import pytest
from fmpy import read_model_description, simulate_fmu
from fmpy.fmi1 import FMICallException
from fmpy.validation import validate_fmu

from hm440.control.schedule import OpenLoopController
from hm440.fmu.build import runtime_name
from hm440.models import DrivelineModel, EngineModel, TransmissionModel
from hm440.params import DEFAULT, RPM
from hm440.physics.gearbox import ELEMENTS, GEARS, GearboxSolver
from helpers import Fmu

NAMES = ("Engine", "Transmission", "Driveline", "Controller")
HERE = pathlib.Path(__file__).resolve().parent


@pytest.fixture(scope="session")
def fmus(any_build):
    """Each of the session's builds in turn (conftest.any_build: the native
    plant, then all four Python): {name: path}."""
    return {f.stem: str(f) for f in sorted(any_build["fmus"].glob("*.fmu"))}


def test_all_four_validate(fmus):
    for n in NAMES:
        assert validate_fmu(fmus[n]) == [], n


def test_interface_contract(fmus):
    """Every variable has causality, variability, a description and (Real) a
    unit; the contract's names are there; DefaultExperiment step 1 ms; state
    capabilities declared."""
    contract = {
        "Engine": ["throttle", "engine_speed", "torque_request", "torque_request_active",
                   "spark_advance", "air_fuel_ratio", "engine_torque", "manifold_pressure"],
        "Transmission": ["engine_torque", "wheel_speed"] + [f"p_{n}" for n in ELEMENTS] + [
            "engine_speed", "turbine_speed", "w_SI", "w_RR", "w_SR", "w_CR", "output_speed",
            "shaft_torque", "shaft_torque_rate", "pump_torque", "turbine_torque", "gear",
            "tc_mode", "initial_shaft_torque", "driveline.k"] + [
            f"{q}_{n}" for n in ELEMENTS for q in ("T", "slip", "locked", "E")],
        "Driveline": ["shaft_torque", "wheel_speed", "vehicle_speed", "vehicle_speed_mph",
                      "vehicle_acceleration", "load_torque", "initial_wheel_speed",
                      "driveline.mass", "driveline.tire_radius"],
        "Controller": ["throttle"] + [f"p_{n}" for n in ELEMENTS] + [
            "torque_request", "torque_request_active", "shift_phase", "T_SD", "dw_tD", "eps1",
            "eps2", "control_mode"],
    }
    for n in NAMES:
        md = read_model_description(fmus[n])
        assert md.coSimulation.canGetAndSetFMUstate and md.coSimulation.canSerializeFMUstate
        assert md.defaultExperiment.stepSize == "0.001" or float(md.defaultExperiment.stepSize) == 0.001
        names = {v.name for v in md.modelVariables}
        assert set(contract[n]) <= names, (n, set(contract[n]) - names)
        for v in md.modelVariables:
            assert v.causality and v.variability and v.description, (n, v.name)
            if v.type == "Real":
                assert v.unit, (n, v.name)


def test_interface_tables_are_consistent():
    """The FMU variable tables (hm440.fmu.interfaces): names unique per FMU,
    every Real has a known unit, every declared dependency is an input."""
    from hm440.fmu import interfaces, unit_tables

    for fmu, table in interfaces.ALL.items():
        names = [v.name for v in table]
        assert len(names) == len(set(names)), f"{fmu}: duplicate variable names"
        inputs = {v.name for v in table if v.causality == "input"}
        for v in table:
            assert v.type != "Real" or v.unit in unit_tables.UNITS, f"{fmu}.{v.name}: {v.unit!r}"
            assert set(v.depends) <= inputs, f"{fmu}.{v.name} depends on {v.depends}"


def test_every_core_parameter_is_an_fmu_parameter(fmus):
    md = read_model_description(fmus["Transmission"])
    params = {v.name for v in md.modelVariables if v.causality == "parameter"}
    for name in ("inertias.I_T", "planetary.R_D", "clutches.C2.N", "clutches.LU.A",
                 "friction.mu_static", "converter.coupling[1]"):
        assert name in params
    md = read_model_description(fmus["Engine"])
    assert {"engine.eta_peak", "engine.throttle_max_flow", "engine.c_ma"} <= {
        v.name for v in md.modelVariables}


# -- standalone runs with fmpy simulate ---------------------------------------
def test_transmission_alone_keeps_the_first_gear_ratio(fmus):
    """1st gear locked, constant engine torque, the wheel held at the initial
    output speed: the speeds keep the 2.921 ratio while the turbine
    accelerates, and the shaft inside the FMU winds up as
    T_S = k int (R_D w_CR - w_V) dt (eq. 2.3.3)."""
    s = GearboxSolver(DEFAULT)
    w = s.kinematic_speeds(GEARS[1], 100.0)
    start = {f"initial_{c}": v for c, v in zip(("w_P", "w_T", "w_SI", "w_RR", "w_SR", "w_CR"), w)}
    start["initial_w_P"] = 150.0
    w_V = DEFAULT.planetary.R_D * w[5]
    start.update(p_C1=1e6, p_B12=1e6, engine_torque=100.0, wheel_speed=w_V)
    r = simulate_fmu(fmus["Transmission"], stop_time=0.05, output_interval=0.001,
                     start_values=start, output=["turbine_speed", "w_CR", "gear", "shaft_torque"])
    assert len(r) == 51
    assert np.all(r["gear"] == 1)
    ratio = r["turbine_speed"] / r["w_CR"]
    assert np.allclose(ratio, 2.920960512, rtol=1e-9)
    assert r["turbine_speed"][-1] > r["turbine_speed"][0] + 5
    wound = DEFAULT.driveline.k * np.trapezoid(DEFAULT.planetary.R_D * r["w_CR"] - w_V, r["time"])
    assert r["shaft_torque"][-1] == pytest.approx(wound, rel=1e-3)
    assert r["shaft_torque"][-1] > 100.0


def test_engine_alone_settles_to_its_steady_torque(fmus):
    from hm440.physics.engine import EnginePhysics
    N = 2000 * RPM
    r = simulate_fmu(fmus["Engine"], stop_time=1.0, output_interval=0.001,
                     start_values={"throttle": 70.0, "engine_speed": N, "initial_engine_speed": N},
                     output=["engine_torque", "manifold_pressure"])
    assert r["engine_torque"][-1] == pytest.approx(EnginePhysics(DEFAULT.engine).steady_torque(70.0, N), rel=1e-3)


def test_driveline_alone_accelerates_the_car(fmus):
    """A constant 1000 N.m shaft torque from rest: the car accelerates at
    (T_S - T_L) / I_V with the road load of eq. 2.3.2 (no shaft in this FMU:
    it is the vehicle side of the spring)."""
    r = simulate_fmu(fmus["Driveline"], stop_time=3.0, output_interval=0.001,
                     start_values={"shaft_torque": 1000.0},
                     output=["wheel_speed", "wheel_acceleration", "load_torque", "shaft_work"])
    w = r["wheel_speed"]
    assert w[0] == 0.0 and np.all(np.diff(w) > 0.0)
    I_V = DEFAULT.driveline.I_V
    assert r["wheel_acceleration"][-1] == pytest.approx((1000.0 - r["load_torque"][-1]) / I_V,
                                                        rel=1e-12)
    assert w[-1] == pytest.approx(3.0 * (1000.0 - 51.0) / I_V, rel=0.01)
    # work received through the shaft: int T_S w_V dt
    assert r["shaft_work"][-1] == pytest.approx(1000.0 * np.trapezoid(w, r["time"]), rel=1e-4)


def test_controller_alone_schedules_the_throttle(fmus):
    r = simulate_fmu(fmus["Controller"], stop_time=4.0, output_interval=0.001,
                     output=["throttle", "p_C1", "p_B12", "p_C2", "shift_phase"])
    t = r["time"]
    assert np.all(r["throttle"][t < 2.999] == 12.0) and np.all(r["throttle"][t > 3.001] == 70.0)
    assert np.all(r["p_C1"] == DEFAULT.open_loop.p_line) and np.all(r["p_C2"] == 0.0)
    assert np.all(r["shift_phase"] == 0)  # the car stands still: no shift


# -- step-for-step equality with the core --------------------------------------
def _compare(a, b, what):
    for k, v in b.items():
        x = a[k]
        if isinstance(v, bool) or isinstance(v, int):
            assert bool(x) == bool(v) if isinstance(v, bool) else int(x) == v, (what, k, x, v)
        else:
            assert abs(x - v) <= 1e-12 * max(1.0, abs(v)), (what, k, x, v)


def test_transmission_reproduces_the_core_step_for_step(fmus):
    rng = np.random.default_rng(7)
    s = GearboxSolver(DEFAULT)
    w = s.kinematic_speeds(GEARS[1], 300.0)
    w[0] = 330.0
    start = {f"initial_{c}": v for c, v in zip(("w_P", "w_T", "w_SI", "w_RR", "w_SR", "w_CR"), w)}
    start["initial_shaft_torque"] = 1500.0
    fmu = Fmu(fmus["Transmission"]).init(**start)
    core = TransmissionModel(DEFAULT, w0=w, T_S0=1500.0)
    core.initialize()
    for k in range(400):
        u = dict(engine_torque=150 + 50 * rng.random(), engine_torque_rate=1e3 * rng.random(),
                 wheel_speed=0.3521 * w[5] + 0.01 * rng.random() + 0.4 * k * 1e-3,
                 wheel_acceleration=10 * rng.random(),
                 p_C1=1e6, p_B12=1e6, p_C2=min(1.2e6, 4e6 * k * 1e-3))
        fmu.set(**u)
        core.set_inputs(T_E=u["engine_torque"], dT_E=u["engine_torque_rate"],
                        w_V=u["wheel_speed"], dw_V=u["wheel_acceleration"],
                        pressures={n: u.get(f"p_{n}", 0.0) for n in ELEMENTS})
        fmu.f.doStep(k * 1e-3, 1e-3)
        core.advance(1e-3)
        _compare(fmu.outputs(), core.outputs(), f"step {k}")
    assert core.mode.locked != {"C1", "B12"}  # the run went through a shift


def test_engine_driveline_controller_reproduce_the_core(fmus):
    rng = np.random.default_rng(8)
    e = Fmu(fmus["Engine"]).init()
    ce = EngineModel(DEFAULT)
    ce.initialize()
    d = Fmu(fmus["Driveline"]).init()
    cd = DrivelineModel(DEFAULT)
    cd.initialize()
    c = Fmu(fmus["Controller"]).init()
    cc = OpenLoopController(DEFAULT)
    for k in range(300):
        th, N, T_S = 70 * rng.random(), 100 + 300 * rng.random(), 1000 * rng.random()
        dT_S = 1e4 * (rng.random() - 0.5)
        e.set(throttle=th, engine_speed=N)
        ce.set_inputs(throttle=th, speed=N)
        d.set(shaft_torque=T_S, shaft_torque_rate=dT_S)
        cd.set_inputs(T_S=T_S, dT_S=dT_S)
        meas = {"vehicle_speed_mph": 30 + 5 * k / 100, **{f"T_{n}": 100.0 for n in ELEMENTS},
                **{f"locked_{n}": n in ("C1", "B12") for n in ELEMENTS}}
        c.set(**meas)
        cmd = cc.step(k * 1e-3, meas)
        _compare(c.outputs(), {"throttle": cmd["throttle"], "shift_phase": cmd["shift_phase"],
                               **{f"p_{n}": cmd["pressures"][n] for n in ELEMENTS}}, f"ctl {k}")
        for f in (e, d, c):
            f.f.doStep(k * 1e-3, 1e-3)
        ce.advance(1e-3)
        cd.advance(1e-3)
        _compare(e.outputs(), ce.outputs(), f"engine {k}")
        _compare(d.outputs(), cd.outputs(), f"driveline {k}")


# -- instances, reset, state -----------------------------------------------------
def test_two_instances_and_all_four_in_one_process(fmus):
    a = Fmu(fmus["Engine"], "a").init(throttle=20.0)
    b = Fmu(fmus["Engine"], "b").init(throttle=80.0)
    others = [Fmu(fmus[n], n).init() for n in ("Transmission", "Driveline", "Controller")]
    for k in range(100):
        for f in [a, b] + others:
            f.f.doStep(k * 1e-3, 1e-3)
    assert a.get("manifold_pressure") < b.get("manifold_pressure")
    for f in [a, b] + others:
        f.f.terminate()
        f.f.freeInstance()


def test_reset_and_reinstantiate(fmus):
    f = Fmu(fmus["Driveline"]).init(shaft_torque=500.0)
    for k in range(200):
        f.f.doStep(k * 1e-3, 1e-3)
    assert f.get("wheel_speed") > 0.0
    f.f.reset()
    f.f.setupExperiment(startTime=0.0)
    f.f.enterInitializationMode()
    f.f.exitInitializationMode()
    assert f.get("wheel_speed") == 0.0 and f.get("shaft_work") == 0.0
    f.f.terminate()
    f.f.freeInstance()
    g = Fmu(fmus["Driveline"], "again").init(shaft_torque=500.0)
    g.f.doStep(0.0, 1e-3)
    assert g.get("wheel_speed") > 0.0


@pytest.mark.parametrize("name", NAMES)
def test_state_get_serialize_set_continue_exactly(fmus, name):
    start = {"Transmission": dict(p_C1=1e6, p_B12=1e6, engine_torque=150.0, wheel_speed=0.1,
                                  wheel_acceleration=2.0, engine_torque_rate=100.0),
             "Engine": dict(throttle=70.0, engine_speed=300.0),
             "Driveline": dict(shaft_torque=300.0, shaft_torque_rate=50.0),
             "Controller": dict(vehicle_speed_mph=33.0, locked_C1=True, locked_B12=True,
                                T_C1=150.0)}[name]
    f = Fmu(fmus[name]).init(**start)
    for k in range(50):
        f.f.doStep(k * 1e-3, 1e-3)
    st = f.f.getFMUstate()
    blob = f.f.serializeFMUstate(st)
    f.f.freeFMUstate(st)
    ref = []
    for k in range(50, 150):
        f.f.doStep(k * 1e-3, 1e-3)
        ref.append(f.outputs())
    st2 = f.f.deSerializeFMUstate(blob)
    f.f.setFMUstate(st2)
    for i, k in enumerate(range(50, 150)):
        f.f.doStep(k * 1e-3, 1e-3)
        assert f.outputs() == ref[i], (name, k)
    f.f.freeFMUstate(st2)


# -- bad input ---------------------------------------------------------------
BAD = [
    ("Transmission", "engine_torque", math.nan), ("Transmission", "wheel_speed", math.inf),
    ("Transmission", "p_C2", -1e5), ("Engine", "throttle", 95.0), ("Engine", "throttle", -1.0),
    ("Engine", "engine_speed", math.nan), ("Driveline", "shaft_torque", -math.inf),
    ("Controller", "vehicle_speed_mph", math.nan),
]


@pytest.mark.parametrize("name,var,value", BAD)
def test_bad_input_is_refused_with_an_error_and_changes_nothing(fmus, name, var, value, capfd):
    """fmi2Set of a NaN, infinite, negative or out-of-range value returns
    fmi2Error naming the variable, keeps the previous value and leaves the
    instance usable (the next step runs with the old value)."""
    f = Fmu(fmus[name]).init()
    before = f.outputs()
    with pytest.raises(FMICallException) as e:
        f.set(**{var: value})
    assert e.value.status == 3  # fmi2Error
    logged = capfd.readouterr()
    assert var in logged.out + logged.err and "nothing was changed" in logged.out
    assert f.outputs() == before
    f.f.doStep(0.0, 1e-3)  # still usable
    good = {"throttle": 30.0, "p_C2": 0.0}.get(var, 1.0)
    f.set(**{var: good})
    f.f.doStep(1e-3, 1e-3)


@pytest.mark.parametrize("h", [0.0, -1e-3, math.nan])
def test_zero_or_negative_step_is_refused(fmus, h, capfd):
    f = Fmu(fmus["Transmission"]).init()
    with pytest.raises(FMICallException) as e:
        f.f.doStep(0.0, h)
    assert e.value.status == 3
    assert "step size" in capfd.readouterr().out
    f.f.doStep(0.0, 1e-3)  # a refused argument changes nothing


def test_do_step_before_initialization_is_refused(fmus, capfd):
    f = Fmu(fmus["Engine"])
    with pytest.raises(FMICallException) as e:
        f.f.doStep(0.0, 1e-3)
    assert e.value.status == 3
    assert "fmi2DoStep is not allowed in state instantiated" in capfd.readouterr().out


# -- self-contained ------------------------------------------------------------
def test_fmus_carry_a_private_runtime(built_python):
    import zipfile
    fmus = {f.stem: str(f) for f in built_python["fmus"].glob("*.fmu")}
    for n in NAMES:
        rt = runtime_name(n)
        names = zipfile.ZipFile(fmus[n]).namelist()
        assert f"resources/{rt}/models/powertrain.py" in names
        assert f"resources/{n}.py" in names
        script = zipfile.ZipFile(fmus[n]).read(f"resources/{n}.py").decode()
        assert f'_RT = "{rt}"' in script


@pytest.fixture(scope="session")
def bare_python(tmp_path_factory):
    """A fresh virtual environment with nothing installed (no numpy, no
    hm440, no fmpy)."""
    d = tmp_path_factory.mktemp("bare") / "venv"
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "PYTHONHOME")}
    subprocess.run([sys.executable, "-m", "venv", "--without-pip", str(d)], check=True, env=env)
    py = d / "bin" / "python"
    r = subprocess.run([str(py), "-c", "import numpy"], capture_output=True, env=env,
                       cwd=str(d))
    assert r.returncode != 0  # numpy is really not there
    return py


@pytest.mark.parametrize("name,stop,start", [
    ("Engine", 0.5, ["throttle=70"]), ("Transmission", 0.5, ["engine_torque=100", "p_C1=1e6"]),
    ("Driveline", 0.5, ["shaft_torque=500"]), ("Controller", 3.5, [])])
def test_fmus_run_where_only_python_is_installed(fmus, bare_python, name, stop, start):
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "PYTHONHOME")}
    r = subprocess.run([str(bare_python), str(HERE / "fmi_host.py"), fmus[name], str(stop)] + start,
                       capture_output=True, text=True, env=env, cwd=str(HERE.parent.parent))
    assert r.returncode == 0, r.stderr + r.stdout
    out = json.loads(r.stdout)
    assert "numpy" not in out["__modules__"] and "hm440" not in out["__modules__"]
    assert all(math.isfinite(v) for k, v in out.items() if k != "__modules__")


@pytest.fixture(scope="session")
def fmpy_only_venv(tmp_path_factory):
    """A fresh virtual environment with fmpy (and what fmpy itself requires)
    from PyPI, and not hm440."""
    d = tmp_path_factory.mktemp("fmpyenv") / "venv"
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "PYTHONHOME")}
    subprocess.run([sys.executable, "-m", "venv", str(d)], check=True, env=env)
    r = subprocess.run([str(d / "bin" / "pip"), "install", "-q", "fmpy==0.3.32"],
                       capture_output=True, text=True, env=env)
    assert r.returncode == 0, r.stderr
    r = subprocess.run([str(d / "bin" / "python"), "-c", "import hm440"], capture_output=True,
                       env=env, cwd=str(d))
    assert r.returncode != 0  # hm440 is really not there
    return d


@pytest.mark.parametrize("name", NAMES)
def test_fmpy_simulate_in_a_venv_without_hm440(fmus, fmpy_only_venv, name, tmp_path):
    out = tmp_path / f"{name}.csv"
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "PYTHONHOME")}
    r = subprocess.run([str(fmpy_only_venv / "bin" / "fmpy"), "simulate", fmus[name],
                        "--output-interval", "0.001", "--stop-time", "1", "--output-file",
                        str(out)], capture_output=True, text=True, env=env, cwd=str(tmp_path))
    assert r.returncode == 0, r.stderr + r.stdout
    rows = out.read_text().strip().splitlines()
    assert len(rows) == 1002  # header + 1001 points at 1 ms
    assert all(math.isfinite(float(x)) for x in rows[-1].split(",")
               if x not in ("True", "False"))


def _closed_loop_meas(k, rng):
    """Measurements for the closed-loop controller near Table 4.2.1, step k."""
    return {"shaft_torque": 1569.8 - 20 * k * 1e-3, "shaft_torque_rate": -121.4 + rng.random(),
            "vehicle_acceleration": 2.8, "turbine_speed": 369.8 + 0.07 * k,
            "w_CR": 126.61 + 0.025 * k, "slip_C2": 171.0 + 0.03 * k, "locked_C1": True,
            "T_C2": 0.0, "wheel_speed": 44.6}


def test_closed_loop_controller_fmu_equals_the_core_and_restores_state(fmus):
    """control_mode 1: the FMU's commands equal ClosedLoop12Controller's step
    for step, and a restored state continues exactly.  The host sets the
    measurements, reads the commands and steps; a second read at a point,
    after other inputs were set, decides again (other outputs) but the step
    commits the first read's decision, the one a master such as Ecos
    delivers (it reads after the step and again after its transfer)."""
    from hm440.control.sliding_mode import ClosedLoop12Controller

    f = Fmu(fmus["Controller"])
    f.f.setupExperiment(startTime=6.9)
    f.f.enterInitializationMode()
    f.set(control_mode=1)
    f.f.exitInitializationMode()
    core = ClosedLoop12Controller(DEFAULT)
    rng = np.random.default_rng(5)
    outs = []
    for k in range(400):
        t = 6.9 + k * 1e-3
        meas = _closed_loop_meas(k, rng)
        f.set(**meas)
        cmd = core.step(t, meas)
        got = f.outputs()
        for key in ("torque_request", "T_SD", "eps1", "eps2", "shift_phase"):
            assert got[key] == pytest.approx(cmd[key], rel=1e-12, abs=1e-12), (k, key)
        assert got["p_C2"] == pytest.approx(cmd["pressures"]["C2"], rel=1e-12, abs=1e-9)
        if k == 200:
            blob = f.f.serializeFMUstate(f.f.getFMUstate())
        if k >= 200:
            outs.append(got)
        if k % 7 == 3:  # a second read with other inputs: not what the step commits
            f.set(**_closed_loop_meas(k + 1, np.random.default_rng(k)))
            assert f.outputs() != got
        f.f.doStep(t, 1e-3)
    assert core.s.phase == 2  # the run reached the inertia phase
    st = f.f.deSerializeFMUstate(blob)
    f.f.setFMUstate(st)
    rng = np.random.default_rng(5)
    # replay from k = 200 with the same measurements
    for k in range(400):
        t = 6.9 + k * 1e-3
        meas = _closed_loop_meas(k, rng)
        if k < 200:
            continue
        f.set(**meas)
        assert f.outputs() == outs[k - 200], k
        f.f.doStep(t, 1e-3)


@pytest.mark.parametrize("name,param,value,says", [
    ("Transmission", "driveline.k", -5.0, "must lie in [1, 1e+09] N.m/rad"),
    ("Driveline", "driveline.mass", 0.0, "must lie in [1, 1e+06] kg"),
    ("Driveline", "driveline.mass", 5e-324, "must lie in [1, 1e+06] kg"),
    ("Engine", "engine.throttle_model", "foo", "must be one of 'cho_hedrick', 'crossley_cook'")])
def test_a_parameter_outside_its_declared_range_is_refused(fmus, name, param, value, says,
                                                           capfd):
    """A parameter outside the min/max (or the allowed values) its
    modelDescription declares (negative stiffness, zero or subnormal mass,
    an unknown throttle model) is refused by the set (fmi2Error, named with
    its value and range), and nothing changes: the FMU initializes and steps
    with the value it had."""
    f = Fmu(fmus[name], "bad")
    f.f.setupExperiment(startTime=0.0)
    f.f.enterInitializationMode()
    with pytest.raises(FMICallException) as e:
        f.set(**{param: value})
    assert e.value.status == 3
    logged = capfd.readouterr()
    assert f"{param}: {says}" in logged.out + logged.err
    f.f.exitInitializationMode()
    f.f.doStep(0.0, 1e-3)
    v = next(v for v in f.md.modelVariables if v.name == param)
    if v.type == "Real":  # the declared range is the one enforced
        lo, hi = float(v.min), float(v.max)
        assert not lo <= value <= hi


def test_an_open_lower_bound_is_refused_at_initialization(fmus, capfd):
    """A bound min/max cannot express (a transformer modulus must exceed 0,
    min="0" is inclusive) is checked by fmi2ExitInitializationMode
    (fmi2Error, named with its value and range); the FMU stays in
    initialization mode, so the parameter can be corrected."""
    f = Fmu(fmus["Transmission"], "bad")
    f.f.setupExperiment(startTime=0.0)
    f.f.enterInitializationMode()
    f.set(**{"planetary.R_D": 0.0})
    with pytest.raises(FMICallException) as e:
        f.f.exitInitializationMode()
    assert e.value.status == 3
    logged = capfd.readouterr()
    assert "planetary.R_D = 0.0: must lie in (0, 1]" in logged.out + logged.err
    with pytest.raises(FMICallException):
        f.f.doStep(0.0, 1e-3)  # no step runs with it
    f.set(**{"planetary.R_D": 0.3521})
    f.f.exitInitializationMode()
    f.f.doStep(0.0, 1e-3)


def test_a_step_beyond_physics_ends_in_error_and_a_saved_state_goes_on(fmus, capfd):
    """engine_torque = 1e6 N.m (the top of its declared range) over a 10 ms
    step: the speeds leave every physical scale, the step ends
    with fmi2Error and a message, the outputs stay those of the last good
    state (finite, never NaN), further steps are refused (FMI 2.0 error
    state) until fmi2SetFMUstate restores a saved state, from which a sane
    input goes on; fmi2Reset also recovers the instance."""
    f = Fmu(fmus["Transmission"], "huge").init(p_C1=1e6, p_B12=1e6, initial_w_P=100.0)
    saved = f.f.getFMUstate()
    f.set(engine_torque=1e6)
    with pytest.raises(FMICallException) as e:
        f.f.doStep(0.0, 1e-2)
    assert e.value.status == 3
    said = capfd.readouterr().out
    assert "beyond the physical limit" in said or "non-finite state" in said, said
    out = f.outputs()
    assert all(math.isfinite(v) for v in out.values() if isinstance(v, float))
    assert out["engine_speed"] == pytest.approx(100.0)
    with pytest.raises(FMICallException):
        f.f.doStep(0.0, 1e-3)
    assert "not allowed in state error" in capfd.readouterr().out
    f.f.setFMUstate(saved)
    f.set(engine_torque=100.0)
    f.f.doStep(0.0, 1e-3)
    f.f.reset()
    f.init()
    f.f.doStep(0.0, 1e-3)


def test_a_state_restored_across_a_gear_change_is_the_gear_it_was_saved_in(fmus):
    """The Transmission alone from Table 4.2.1's 1st-gear state (wheel speed
    held): a state saved in 1st gear, then C2 applied until 2nd gear; the
    restored state reads 1st gear again (locked set, gear, T_C2 as saved),
    and the shift run again from it equals the first one value for value
    (a restore that kept the 2nd-gear mode would read gear 2 and C2
    locked)."""
    from hm440.reference import closed_loop_start

    st = closed_loop_start(DEFAULT)
    names = ["initial_w_P", "initial_w_T", "initial_w_SI", "initial_w_RR", "initial_w_SR",
             "initial_w_CR"]
    f = Fmu(fmus["Transmission"], "gear-restore").init(
        **dict(zip(names, st["w"])), initial_shaft_torque=st["T_S"], wheel_speed=st["w_V"],
        engine_torque=250.0, p_C1=1.5e6, p_B12=1.5e6, p_LU=1.5e6)
    t, h = 0.0, 1e-3
    for _ in range(20):
        f.f.doStep(t, h)
        t += h
    saved, saved_t, before = f.f.getFMUstate(), t, f.outputs()
    assert before["gear"] == 1 and not before["locked_C2"]

    def shift(t):
        f.set(p_C2=1.5e6)
        rows = []
        for _ in range(600):
            f.f.doStep(t, h)
            t += h
            rows.append(f.outputs())
            if rows[-1]["gear"] == 2 and len(rows) > 50:
                break
        return rows

    first = shift(t)
    assert first[-1]["gear"] == 2 and first[-1]["locked_C2"]
    f.f.setFMUstate(saved)
    f.set(p_C2=0.0)
    assert f.outputs() == before
    again = shift(saved_t)
    assert again == first


def test_each_binary_exports_the_fmi_api_and_nothing_else(fmus, tmp_path):
    """The linux64 binary of every FMU of both builds defines the fmi2
    functions and no other symbol (no entry point besides FMI's)."""
    import shutil
    import zipfile

    if not shutil.which("nm"):
        pytest.skip("nm (binutils) not installed")
    for name, path in fmus.items():
        so = tmp_path / f"{name}.so"
        so.write_bytes(zipfile.ZipFile(path).read(f"binaries/linux64/{name}.so"))
        out = subprocess.run(["nm", "-D", "--defined-only", str(so)], capture_output=True,
                             text=True, check=True).stdout
        symbols = {line.split()[-1] for line in out.splitlines()
                   if line.split()[-2:-1] in (["T"], ["D"], ["B"], ["R"], ["W"])}
        assert "fmi2DoStep" in symbols, name
        assert all(s.startswith("fmi2") for s in symbols), (name, sorted(
            s for s in symbols if not s.startswith("fmi2")))


def test_pythonfmus_own_binary_calls_work(tmp_path):
    """pythonfmu's own binary (the Windows build of the Python FMUs) calls
    the slave through pythonfmu's API: values through the registered getters
    and setters (a refused value logged, the old one kept), do_step returning
    a bool, the state hooks."""
    import importlib.util

    spec = importlib.util.spec_from_file_location("engine_wrapper_src",
                                                  HERE.parent / "fmus" / "engine" / "Engine.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    s = mod.Engine(instance_name="e", resources=str(tmp_path))
    vr = {v.name: k for k, v in s.vars.items()}
    s.setup_experiment(0.0)
    s.enter_initialization_mode()
    s.set_real([vr["throttle"]], [70.0])
    s.exit_initialization_mode()
    assert s.do_step(0.0, 1e-3) is True
    torque = s.get_real([vr["engine_torque"]])[0]
    assert math.isfinite(torque) and torque > 0.0
    s.set_real([vr["throttle"]], [200.0])
    assert s.get_real([vr["throttle"]])[0] == 70.0
    assert any("refused throttle" in str(m.msg) for m in s.log_queue)
    state = s._get_fmu_state()
    assert s.do_step(1e-3, 1e-3) is True
    s._set_fmu_state(state)
    assert s.get_real([vr["engine_torque"]])[0] == torque
    assert s.do_step(5.0, 1e-3) is False  # not the FMU's time: refused, said
    assert any("is at t = 0.001" in str(m.msg) for m in s.log_queue)


def test_the_engine_says_its_fuel_rate(fmus):
    """fuel_rate is the port air flow over the air-fuel ratio (every intake
    event fuelled): checked against the physics from the FMU's own manifold
    pressure, at two mixtures, in each build; and hm440 report integrates it."""
    from hm440.physics.engine import EnginePhysics

    phys = EnginePhysics(DEFAULT.engine)
    for afr in (14.7, 12.0):
        f = Fmu(fmus["Engine"]).init(throttle=30.0, engine_speed=250.0, air_fuel_ratio=afr)
        for k in range(50):
            f.f.doStep(k * 1e-3, 1e-3)
        P_m, q = f.get("manifold_pressure", "fuel_rate")
        assert q == pytest.approx(phys.port_flow(P_m, 250.0) / afr, rel=1e-12)
        assert 1e-4 < q < 1e-2  # kg/s: grams per second at part throttle
        f.f.terminate()
        f.f.freeInstance()


def test_the_engine_counts_the_fuel_it_burns(fmus):
    """fuel_used integrates fuel_rate over every step: 50 ms at 30 deg agree
    with the rate's trapezoid over the 1 ms steps to 1e-4 (achieved 2.2e-5:
    the trapezoid's own error while the manifold fills, against the FMU's
    RK4); it never falls; with the
    throttle closed at 2000 rpm (the deceleration cut-off) it stays where it
    was, in each build."""
    f = Fmu(fmus["Engine"]).init(throttle=30.0, engine_speed=250.0)
    q, m = [f.get("fuel_rate")], [f.get("fuel_used")]
    for k in range(50):
        f.f.doStep(k * 1e-3, 1e-3)
        q.append(f.get("fuel_rate"))
        m.append(f.get("fuel_used"))
    assert m[0] == 0.0 and all(b > a for a, b in zip(m, m[1:]))
    trap = sum(0.5 * (a + b) * 1e-3 for a, b in zip(q, q[1:]))
    assert m[-1] == pytest.approx(trap, rel=1e-4)
    f.set(throttle=0.0, engine_speed=2000.0 * RPM)
    for k in range(50, 100):
        f.f.doStep(k * 1e-3, 1e-3)
    assert f.get("fuel_rate") == 0.0 and f.get("fuel_used") == m[-1]
    f.f.terminate()
    f.f.freeInstance()
