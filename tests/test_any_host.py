"""The FMUs in hosts that are not Python (issue 12): a C host
(tests/c_host/host.c: dlopen and nothing of Python) with no LD_PRELOAD and
no PYTHONHOME runs all four; a virtual environment's PYTHONHOME, another
libpython, no libpython; bad state blobs, bad parameters and call-order
violations end in fmi2Error with a message, never in a crash; repeated
`fmpy simulate` from a subprocess; valgrind on the C host."""
import os
import pathlib
import re
import shutil
import subprocess
import sys
import zipfile
from concurrent.futures import ThreadPoolExecutor

import pytest
from fmpy import read_model_description

from hm440.models import EngineModel
from hm440.params import DEFAULT

HERE = pathlib.Path(__file__).resolve().parent
NAMES = ("Engine", "Transmission", "Driveline", "Controller")
REQUIRED = bool(os.environ.get("HM440_REQUIRE_THIRD_PARTY"))
#: a host environment with nothing of Python in it
BARE = {"PATH": "/usr/bin:/bin"}
DEBIAN_LIBPYTHON = pathlib.Path("/usr/lib/x86_64-linux-gnu/libpython3.11.so.1.0")


def _need(tool):
    path = shutil.which(tool)
    if path is None:
        if REQUIRED:
            pytest.fail(f"{tool} is required here (HM440_REQUIRE_THIRD_PARTY); .ci/run installs it")
        pytest.skip(f"needs {tool}")
    return path


@pytest.fixture(scope="module")
def host(tmp_path_factory):
    cc = _need("gcc")
    exe = tmp_path_factory.mktemp("chost") / "host"
    subprocess.run([cc, "-O1", "-g", "-Wall", "-o", str(exe), str(HERE / "c_host" / "host.c"),
                    "-ldl"], check=True)
    return exe


def _unzip_all(build, root):
    out = {}
    for n in NAMES:
        fmu = build["fmus"] / f"{n}.fmu"
        d = root / n
        zipfile.ZipFile(fmu).extractall(d)
        md = read_model_description(str(fmu))
        out[n] = (d, md.guid, {v.name: v.valueReference for v in md.modelVariables})
    return out


@pytest.fixture(scope="module")
def unzipped(any_build, tmp_path_factory):
    """{name: (folder, guid, {variable: value reference})} of each build in
    turn (the native plant, then all four Python); each folder is named by
    the model identifier, as the host expects."""
    return _unzip_all(any_build, tmp_path_factory.mktemp("unzipped"))


@pytest.fixture(scope="module")
def unzipped_python(built_python, tmp_path_factory):
    """:func:`unzipped` of the Python build: what finding a libpython is about."""
    return _unzip_all(built_python, tmp_path_factory.mktemp("unzipped-python"))


def run(host, cmds, env=BARE, timeout=120, wrapper=()):
    r = subprocess.run([*wrapper, str(host), *cmds], capture_output=True, text=True, env=env,
                       timeout=timeout)
    results = {}
    for sec in sections(r):
        for k, v in sec.items():
            results.setdefault(k, []).extend(v)
    return r, results


def status(res, cmd, k=0):
    return int(res[cmd][k].split()[0])


SCENARIO = {  # per FMU: parameters/inputs set in initialization mode, output read after 1 s
    "Engine": ({"throttle": 70.0}, "engine_torque"),
    "Transmission": ({"engine_torque": 100.0, "p_C1": 1e6}, "turbine_speed"),
    "Driveline": ({"shaft_torque": 500.0}, "vehicle_speed"),
    "Controller": ({}, "p_C1"),
}


def scenario_cmds(unzipped, name, steps=1000):
    d, guid, vr = unzipped[name]
    sets, out = SCENARIO[name]
    return ([f"load:{d}:{guid}", "setup:0", "enter"]
            + [f"setr:{vr[k]}:{v!r}" for k, v in sets.items()]
            + ["exit", f"step:{steps}:0.001", f"getr:{vr[out]}"])


def scenario_in_fmpy(unzipped, name, steps=1000):
    """The same calls in this Python process through fmpy."""
    from fmpy.fmi2 import FMU2Slave

    d, guid, vr = unzipped[name]
    sets, out = SCENARIO[name]
    f = FMU2Slave(guid=guid, unzipDirectory=str(d), modelIdentifier=name, instanceName=name)
    f.instantiate()
    f.setupExperiment(startTime=0.0)
    f.enterInitializationMode()
    for k, v in sets.items():
        f.setReal([vr[k]], [v])
    f.exitInitializationMode()
    for k in range(steps):
        f.doStep(k * 1e-3, 1e-3)
    value = f.getReal([vr[out]])[0]
    f.terminate()
    f.freeInstance()
    return value


def sections(r):
    """The host's output split at each load: [{cmd: [results]}, ...]."""
    out = []
    for line in r.stdout.splitlines():
        if " -> " in line and not line.startswith("log "):
            cmd, _, res = line.partition(" -> ")
            if cmd.startswith("load:"):
                out.append({})
            out[-1].setdefault(cmd, []).append(res)
    return out


def test_all_four_fmus_run_in_one_c_process_without_preload(host, unzipped):
    """One C process, no LD_PRELOAD, no PYTHONHOME, no PYTHONPATH: the binary
    finds the build's libpython itself; every FMU gives what it gives in
    fmpy in a Python process, to the last bit, and the engine torque equals
    the physics core's."""
    cmds = []
    for n in NAMES:
        cmds += scenario_cmds(unzipped, n) + ["term", "free"]
    r, _ = run(host, cmds)
    assert r.returncode == 0, r.stdout + r.stderr
    assert "undefined symbol" not in r.stdout + r.stderr
    # the build's libpython, with its installation as home (the suite runs in a venv)
    assert f", home {sys.base_prefix})" in r.stdout
    got = {}
    for n, res in zip(NAMES, sections(r)):
        d, guid, vr = unzipped[n]
        assert res[f"load:{d}:{guid}"] == ["instance"], r.stdout
        assert res["step:1000:0.001"] == ["0 1000 steps"], (n, r.stdout)
        st, value = res[f"getr:{vr[SCENARIO[n][1]]}"][0].split()
        assert int(st) == 0
        got[n] = float(value)
        assert got[n] == scenario_in_fmpy(unzipped, n), n
    m = EngineModel(DEFAULT)
    m.set_inputs(throttle=70.0)
    m.initialize()
    for _ in range(1000):
        m.advance(1e-3)
    assert got["Engine"] == pytest.approx(m.outputs()["engine_torque"], rel=1e-12)


def _engine_torque(host, unzipped, env):
    r, res = run(host, scenario_cmds(unzipped, "Engine", 200), env=env)
    assert r.returncode == 0, r.stdout + r.stderr
    d, guid, vr = unzipped["Engine"]
    return r, res.get(f"getr:{vr['engine_torque']}")


def test_a_virtual_environments_pythonhome_does_not_kill_the_host(host, unzipped_python):
    """PYTHONHOME pointing at a venv (and a PYTHONPATH of nonsense) killed
    pythonfmu's binary ('Fatal Python error: init_fs_encoding'); the binary
    ignores the environment and uses the installation's own home."""
    unzipped = unzipped_python
    _, clean = _engine_torque(host, unzipped, BARE)
    env = dict(BARE, PYTHONHOME=sys.prefix, PYTHONPATH="/nonexistent")
    r, got = _engine_torque(host, unzipped, env)
    assert got == clean, r.stdout
    assert f"home {sys.base_prefix})" in r.stdout
    if sys.prefix != sys.base_prefix:  # the suite runs in a virtual environment
        assert f"home {sys.prefix})" not in r.stdout


def test_another_libpython_through_HM440_LIBPYTHON(host, unzipped_python):
    """Debian's libpython3.11 (not the one of the build) chosen with
    HM440_LIBPYTHON: its own home (/usr) is found beside it."""
    unzipped = unzipped_python
    if not DEBIAN_LIBPYTHON.is_file():
        pytest.skip(f"{DEBIAN_LIBPYTHON} not installed (Debian package libpython3.11)")
    _, clean = _engine_torque(host, unzipped, BARE)
    r, got = _engine_torque(host, unzipped, dict(BARE, HM440_LIBPYTHON=str(DEBIAN_LIBPYTHON)))
    assert got == clean, r.stdout
    assert f"running on Python 3.11 ({DEBIAN_LIBPYTHON}, home /usr)" in r.stdout


@pytest.mark.parametrize("lib,why", [("/nonexistent/libpython3.11.so.1.0", "cannot open"),
                                     ("libm.so.6", "not a usable libpython")])
def test_no_usable_python_gives_null_and_says_how_to_fix_it(host, unzipped_python, lib, why):
    unzipped = unzipped_python
    d, guid, _ = unzipped["Engine"]
    r, res = run(host, [f"load:{d}:{guid}", "setup:0"], env=dict(BARE, HM440_LIBPYTHON=lib))
    assert r.returncode == 0, r.stdout + r.stderr
    assert res[f"load:{d}:{guid}"] == ["NULL"]
    assert "HM440_LIBPYTHON" in r.stdout and why in r.stdout, r.stdout


def test_bad_state_blobs_are_refused_and_the_instance_goes_on(host, unzipped):
    """Blobs that are not ours ('{}', garbage, empty, another FMU's state), a
    pointer that is no state: fmi2Error with a message, no crash (before:
    Fatal, then a segfault in garbage collection in 5 of 7 runs), and the
    instance steps on; its own saved state restores."""
    d, guid, vr = unzipped["Engine"]
    td, tguid, _ = unzipped["Transmission"]
    cmds = ([f"load:{td}:{tguid}", "setup:0", "enter", "exit", "step:10:0.001", "save"]
            + scenario_cmds(unzipped, "Engine", 10)
            + ["restore", "blob:{}", "blob:garbage", "blob:", "bogus", "step:7:0.001", "save",
               "step:5:0.001", "restore", f"getr:{vr['engine_torque']}", "term", "free"])
    r, _ = run(host, cmds)
    assert r.returncode == 0, r.stdout + r.stderr
    res = sections(r)[1]  # the Engine
    # the Transmission's state restored into the Engine: refused
    assert status(res, "restore", 0) == 3
    assert "another FMU" in r.stdout
    for cmd in ("blob:{}", "blob:garbage", "blob:", "bogus"):
        assert status(res, cmd) == 3, (cmd, r.stdout)
    assert "not a serialized HM440 FMU state" in r.stdout
    assert "not an FMU state of this instance" in r.stdout
    assert res["step:7:0.001"] == ["0 7 steps"]  # goes on after the refused blobs
    assert status(res, "restore", 1) == 0  # its own state
    assert status(res, f"getr:{vr['engine_torque']}") == 0


def test_bad_parameters_and_call_order_are_errors_not_crashes(host, unzipped):
    """Call-order violations (FMI 2.0 section 4.2.4) and bad values return
    fmi2Error with a message and change nothing; fmi2Reset makes the instance
    new; fmi2DoStep after fmi2Terminate is an error (it returned OK)."""
    d, guid, vr = unzipped["Controller"]
    k = DEFAULT.planetary.R_D
    cmds = [f"load:{d}:{guid}", f"getr:{vr['p_C1']}", "step:1:0.001", "exit",
            "setup:0", "enter", f"seti:{vr['initial_gear']}:7", f"geti:{vr['initial_gear']}",
            f"setr:{vr['planetary.R_D']}:0", "exit", f"setr:{vr['planetary.R_D']}:{k!r}",
            "exit", "enter", f"setr:{vr['vehicle_speed_mph']}:nan",
            f"seti:{vr['initial_gear']}:2", "getr:9999", f"setr:{vr['p_C1']}:1",
            "step:3:0.001", "term", "step:1:0.001", "reset", "setup:0", "enter", "exit",
            "step:3:0.001", f"geti:{vr['initial_gear']}", "free"]
    r, _ = run(host, cmds)
    assert r.returncode == 0, r.stdout + r.stderr
    res = sections(r)[0]
    log = r.stdout
    assert status(res, f"getr:{vr['p_C1']}") == 3  # not allowed in instantiated
    assert status(res, "step:1:0.001", 0) == 3
    assert "fmi2DoStep is not allowed in state instantiated" in log
    assert status(res, "exit", 0) == 3
    assert status(res, f"seti:{vr['initial_gear']}:7") == 3
    assert "initial_gear: must lie in [1, 4]" in log
    assert res[f"geti:{vr['initial_gear']}"][0] == "0 1"  # unchanged
    assert status(res, "exit", 1) == 3 and "planetary.R_D = 0.0: must lie in (0, 1]" in log
    assert status(res, "exit", 2) == 0  # corrected in initialization mode
    assert status(res, "enter", 1) == 3  # not allowed after initialization
    assert status(res, f"setr:{vr['vehicle_speed_mph']}:nan") == 3
    assert status(res, f"seti:{vr['initial_gear']}:2") == 3 and "fixed parameter" in log
    assert status(res, "getr:9999") == 3 and "unknown value reference 9999" in log
    assert status(res, f"setr:{vr['p_C1']}:1") == 3 and "is an output" in log
    assert res["step:3:0.001"][0] == "0 3 steps"  # nothing above broke the instance
    assert status(res, "step:1:0.001", 1) == 3 and "not allowed in state terminated" in log
    assert status(res, "reset") == 0
    assert res["step:3:0.001"][1] == "0 3 steps"
    assert res[f"geti:{vr['initial_gear']}"][1] == "0 1"  # reset: the defaults again


def test_string_parameter_and_unknown_enumeration(host, unzipped):
    d, guid, vr = unzipped["Engine"]
    cmds = [f"load:{d}:{guid}", "setup:0", "enter", f"sets:{vr['engine.throttle_model']}:foo",
            "exit", f"gets:{vr['engine.throttle_model']}",
            f"sets:{vr['engine.throttle_model']}:cho_hedrick", "exit",
            f"gets:{vr['engine.throttle_model']}", "step:2:0.001"]
    r, res = run(host, cmds)
    assert r.returncode == 0, r.stdout + r.stderr
    assert status(res, f"sets:{vr['engine.throttle_model']}:foo") == 3  # refused at the set
    assert ("engine.throttle_model: must be one of 'cho_hedrick', 'crossley_cook', got 'foo'"
            in r.stdout)
    assert status(res, "exit", 0) == 0  # nothing changed: the default initializes
    assert res[f"gets:{vr['engine.throttle_model']}"] == ["0 cho_hedrick", "0 cho_hedrick"]
    assert status(res, "exit", 1) == 3  # not in initialization mode any more
    assert res["step:2:0.001"] == ["0 2 steps"]


@pytest.mark.ci_only
def test_fmpy_simulate_20_times_each_from_a_subprocess(built, tmp_path):
    """`fmpy simulate` of each FMU, 20 times each from a Python subprocess:
    every run exits 0 (pythonfmu's binary aborted at exit with 'corrupted
    double-linked list' in 8 of 8 runs of Transmission.fmu)."""
    fmpy = pathlib.Path(sys.executable).with_name("fmpy")
    assert fmpy.is_file()

    def one(args):
        name, k = args
        out = tmp_path / f"{name}-{k}.csv"
        r = subprocess.run([str(fmpy), "simulate", str(built["fmus"] / f"{name}.fmu"),
                            "--output-interval", "0.01", "--output-file", str(out)],
                           capture_output=True, text=True, timeout=300)
        return name, k, r.returncode, r.stderr[-2000:]

    jobs = [(n, k) for n in NAMES for k in range(20)]
    with ThreadPoolExecutor(max_workers=max(2, os.cpu_count() or 2)) as ex:
        results = list(ex.map(one, jobs))
    bad = [(n, k, rc, err) for n, k, rc, err in results if rc != 0]
    assert not bad, bad[:3]


@pytest.mark.ci_only
def test_valgrind_finds_no_invalid_access_in_our_binary(host, unzipped):
    """valgrind (memcheck) on the C host through instantiate, steps, the
    bad-state paths, reset and free: no invalid read or write, invalid free
    or use of uninitialised memory with a frame in our binary."""
    vg = _need("valgrind")
    d, guid, vr = unzipped["Engine"]
    cmds = (scenario_cmds(unzipped, "Engine", 20)
            + ["save", "step:5:0.001", "restore", "blob:{}", "bogus", "reset", "setup:0",
               "enter", "exit", "step:5:0.001", "term", "free"])
    r, res = run(host, cmds, timeout=900,
                 wrapper=(vg, "--error-limit=no", "--num-callers=30"))
    assert r.returncode == 0, r.stdout + r.stderr[-3000:]
    assert status(res, "step:5:0.001", 1) == 0, r.stdout
    blocks = re.split(r"\n==\d+== \n", r.stderr)
    ours = [b for b in blocks
            if re.search(r"Invalid (read|write|free)|uninitialised|Mismatched free", b)
            and ("Engine.so" in b or "host.c" in b)]
    assert not ours, "\n\n".join(ours[:3])


@pytest.mark.parametrize("name", NAMES)
def test_a_mistimed_step_and_the_first_reference_past_the_last_are_errors(host, unzipped,
                                                                         name):
    """From the C host: fmi2DoStep whose currentCommunicationPoint is not the
    FMU's time (ahead and behind), and the value reference one past the
    highest this FMU declares, each fmi2Error with its message, nothing
    changed: the next correct step runs."""
    d, guid, vr = unzipped[name]
    past = max(vr.values()) + 1
    cmds = [f"load:{d}:{guid}", "setup:0", "enter", "exit", "stepat:0.5:0.001",
            "step:2:0.001", "stepat:0.001:0.001", f"getr:{past}", f"setr:{past}:1",
            f"getr:{max(vr.values())}", "step:1:0.001", "free"]
    r, res = run(host, cmds)
    assert r.returncode == 0, r.stdout + r.stderr
    log = r.stdout
    assert status(res, "stepat:0.5:0.001") == 3
    assert "fmi2DoStep at t = 0.5 but the FMU is at t = 0.0" in log
    assert res["step:2:0.001"][0] == "0 2 steps"  # the refused step changed nothing
    assert status(res, "stepat:0.001:0.001") == 3  # behind the FMU's time (0.002)
    assert "but the FMU is at t = 0.002" in log
    assert status(res, f"getr:{past}") == 3 and status(res, f"setr:{past}:1") == 3
    assert f"unknown value reference {past}" in log
    assert res["step:1:0.001"][0] == "0 1 steps"
