"""The native plant FMUs against the Python model, their oracle: every
scenario co-simulated through our master once with the native Engine,
Transmission and Driveline and once with the Python ones (the same
Controller), every recorded output at every row equal to 1e-12 relative
(1e-9 absolute near zero) and every metric of the report equal.  The native
FMUs compute what the Python model computes, operation by operation, so a
change to the Python physics that the C does not follow fails here.

Also: what the native FMUs need from a host (libc and libm, nothing of
Python), their sources (an FMI 2.0 source FMU that fmpy compiles), and the
win64 binaries under Wine."""
from __future__ import annotations

import json
import math
import os
import shutil
import subprocess
import zipfile

import numpy as np
import pytest

from hm440.analysis import Run
from hm440.cosim.master import simulate
from hm440.fmu import native
from hm440.params import DEFAULT
from hm440.profiles import PROFILES

PLANT = tuple(native.MODELS)
REQUIRED = bool(os.environ.get("HM440_REQUIRE_THIRD_PARTY"))
_ci = pytest.mark.ci_only

#: (package, stop time, schedule, master overrides)
SCENARIOS = {
    "open loop": ("HM440.ssp", 25.0, "gauss-seidel", {}),
    "open loop, Jacobi": ("HM440.ssp", 10.0, "jacobi", {}),
    "closed-loop 1-2 shift": ("ClosedLoop12.ssp", 8.5, "gauss-seidel", {}),
    "closed-loop upshifts": ("ClosedLoopUpshifts.ssp", 25.0, "gauss-seidel", {}),
    # valves with a rate limit and a resolution, the engine's command delayed
    "real valves, delayed engine": ("ClosedLoop12.ssp", 8.5, "gauss-seidel",
                                    {"transmission.valves.rate": 5e7,
                                     "transmission.valves.resolution": 2e3,
                                     "engine.engine.request_delay": 0.002}),
    "tip-out in 1st and brake": ("HM440.ssp", 30.0, "gauss-seidel",
                                 {"controller.open_loop.t_tip_out": 4.0,
                                  "controller.open_loop.throttle_tip_out": 0.0,
                                  "controller.open_loop.t_brake": 10.0,
                                  "controller.open_loop.brake_torque": 400.0}),
    "tip-out in 2nd": ("HM440.ssp", 20.0, "gauss-seidel",
                       {"controller.open_loop.t_tip_out": 8.0,
                        "controller.open_loop.throttle_tip_out": 0.0}),
    "closed throttle from rest": ("HM440.ssp", 30.0, "gauss-seidel",
                                  {"controller.open_loop.throttle_warmup": 0.0,
                                   "controller.open_loop.t_warmup": 1e9}),
    "part throttle 30 deg": ("HM440.ssp", 30.0, "gauss-seidel",
                             {"controller.open_loop.throttle": 30.0}),
    # the damped profile (shaft damper, flat stall curve): the launch and the 1-2 shift
    "damped vehicle": ("HM440.ssp", 8.5, "gauss-seidel", dict(PROFILES["damped"])),
    "damped, tip-out in 2nd": ("HM440.ssp", 20.0, "gauss-seidel",
                               {**PROFILES["damped"], "controller.open_loop.t_tip_out": 8.0,
                                "controller.open_loop.throttle_tip_out": 0.0}),
    # the dynamic converter (its torques lag the curves') through the 1-2 shift
    "dynamic converter": ("HM440.ssp", 8.5, "gauss-seidel", {"converter.model": "dynamic"}),
    # the long drive, shortened: through every upshift into 4th
    "drive into 4th, 2.5 ms steps": ("HM440.ssp", 60.0, "gauss-seidel", {}),
}
#: the README's test command runs these; .ci/run the rest once
IN_SUITE = {"open loop", "open loop, Jacobi", "closed-loop 1-2 shift", "closed-loop upshifts",
            "real valves, delayed engine", "dynamic converter"}
STEP = {"drive into 4th, 2.5 ms steps": 2.5e-3}

_runs: dict = {}


def _run(build, name):
    key = (build["build"], name)
    if key not in _runs:
        pkg, stop, schedule, over = SCENARIOS[name]
        _runs[key] = simulate(build[pkg], stop_time=stop, schedule=schedule, overrides=over,
                              step_size=STEP.get(name))
    return _runs[key]


def assert_equal_runs(a, b, rel=1e-12, abs_=1e-9):
    """Every column of every row within rel (abs_ near zero); the first
    difference named otherwise."""
    (ca, ra), (cb, rb) = a, b
    assert ca == cb
    A, B = np.asarray(ra, float), np.asarray(rb, float)
    assert A.shape == B.shape, (A.shape, B.shape)
    d = np.abs(A - B)
    bad = (d > abs_) & (d > rel * np.abs(A))
    if bad.any():
        i, j = np.argwhere(bad)[0]
        pytest.fail(f"{ca[j]} differs at t = {A[i, 0]:.6f} s: Python {A[i, j]!r}, native "
                    f"{B[i, j]!r} ({np.count_nonzero(bad)} values differ)")


def _metrics(run):
    """The report's metrics of a run (``hm440 report``'s, and the closed
    loop's where the run has one) as text: every digit compared."""
    from hm440.analysis import closed_loop_metrics, metrics, upshift_quality
    from hm440.run_report import is_closed_loop

    r = Run(*run)
    fns = [("metrics", metrics), ("quality", upshift_quality)]
    if is_closed_loop(r):  # (as hm440 report decides)
        fns.append(("closed_loop", closed_loop_metrics))
    out = {}
    for name, fn in fns:
        try:
            out[name] = fn(r)
        except (KeyError, ValueError, IndexError) as e:  # (a run without shifts, ...)
            out[name] = f"{type(e).__name__}: {e}"
    return json.dumps(out, sort_keys=True, default=repr)


@pytest.mark.parametrize("name", [n if n in IN_SUITE else pytest.param(n, marks=_ci)
                                  for n in SCENARIOS])
def test_native_plant_equals_the_python_model(built, built_python, name):
    py = _run(built_python, name)
    nat = _run(built, name)
    assert len(py[1]) > 1000
    assert_equal_runs(py, nat)
    assert _metrics(py) == _metrics(nat)


def test_the_comparison_can_fail(built, built_python):
    """A difference of a few parts in 1e12 in one value of one row is found."""
    cols, rows = _run(built_python, "closed-loop 1-2 shift")
    j = cols.index("transmission.shaft_torque")
    changed = [list(r) for r in rows]
    changed[500][j] *= 1 + 5e-12
    with pytest.raises(pytest.fail.Exception, match="transmission.shaft_torque"):
        assert_equal_runs((cols, rows), (cols, changed))


# ---- what a host needs ------------------------------------------------------
def _unzip(fmu, dest):
    zipfile.ZipFile(fmu).extractall(dest)
    return dest


@pytest.mark.parametrize("name", PLANT)
def test_native_fmus_need_no_python(built, name, tmp_path):
    """linux64: libc and libm only; no Python symbol, no libpython."""
    d = _unzip(built["fmus"] / f"{name}.fmu", tmp_path)
    so = d / "binaries" / "linux64" / f"{name}.so"
    if shutil.which("ldd"):
        deps = subprocess.run(["ldd", str(so)], capture_output=True, text=True).stdout
        libs = {line.split()[0] for line in deps.splitlines() if line.strip()}
        assert not [x for x in libs if "python" in x], deps
        assert {x.split(".so")[0] for x in libs} <= {
            "linux-vdso", "libm", "libc", "/lib64/ld-linux-x86-64"}, deps
    if shutil.which("nm"):
        und = subprocess.run(["nm", "-D", "--undefined-only", str(so)], capture_output=True,
                             text=True).stdout
        assert "Py" not in und, und
        exported = subprocess.run(["nm", "-D", "--defined-only", str(so)], capture_output=True,
                                  text=True).stdout
        assert "fmi2DoStep" in exported and "hm440_batch" not in exported


@pytest.mark.parametrize("name", PLANT)
def test_native_win64_binaries_import_only_system_dlls(built, name, tmp_path):
    """win64: a DLL that imports only what every Windows has (no python3.dll)."""
    if native.mingw_compiler() is None:
        if REQUIRED:
            pytest.fail("gcc-mingw-w64-x86-64 is required here (.ci/run installs it)")
        pytest.skip("no MinGW-w64: hm440 build made no win64 binaries (it warned)")
    d = _unzip(built["fmus"] / f"{name}.fmu", tmp_path)
    dll = d / "binaries" / "win64" / f"{name}.dll"
    assert dll.is_file()
    if shutil.which("x86_64-w64-mingw32-objdump"):
        dump = subprocess.run(["x86_64-w64-mingw32-objdump", "-p", str(dll)], capture_output=True,
                              text=True).stdout
        dlls = {line.split()[-1].lower() for line in dump.splitlines() if "DLL Name" in line}
        assert dlls and not [x for x in dlls if "python" in x], dlls
        assert dlls <= {"kernel32.dll", "msvcrt.dll"} | {
            x for x in dlls if x.startswith("api-ms-win-crt-")}, dlls


@pytest.mark.parametrize("name", PLANT)
def test_native_fmus_are_source_fmus(built, name):
    """modelDescription lists the sources; sources/ holds them, with the
    generated interface.h."""
    from fmpy import read_model_description

    md = read_model_description(str(built["fmus"] / f"{name}.fmu"))
    listed = md.buildConfigurations[0].sourceFileSets[0].sourceFiles
    with zipfile.ZipFile(built["fmus"] / f"{name}.fmu") as z:
        names = set(z.namelist())
    assert listed == native.source_files(name)
    assert {f"sources/{f}" for f in listed + ["interface.h", "model.h", "common.h"]} <= names


def test_sources_compile_with_fmpy_to_the_same_numbers(built, tmp_path):
    """binaries/ deleted, the sources compiled by fmpy's own source-FMU build
    (CMake and the system compiler): the same outputs as the shipped binary,
    bit for bit, over the open loop to 10 s."""
    if shutil.which("cmake") is None:
        if REQUIRED:
            pytest.fail("cmake is required here (.ci/run installs it)")
        pytest.skip("needs cmake (fmpy's source-FMU build)")
    from fmpy.build import build_platform_binary
    from hm440.cosim import ssp
    from hm440.fmu.build import ROOT

    fmus = tmp_path / "fmus"
    fmus.mkdir()
    shutil.copy(built["fmus"] / "Controller.fmu", fmus)
    for name in PLANT:
        d = _unzip(built["fmus"] / f"{name}.fmu", tmp_path / name)
        shutil.rmtree(d / "binaries")
        build_platform_binary(d)
        assert (d / "binaries" / "linux64" / f"{name}.so").is_file()
        from hm440.fmu.build import write_fmu

        write_fmu({p.relative_to(d).as_posix(): p.read_bytes()
                   for p in sorted(d.rglob("*")) if p.is_file()}, fmus / f"{name}.fmu")
    [pkg] = [p for p in ssp.package_all(tmp_path, ROOT / "ssp", fmus) if p.name == "HM440.ssp"]
    assert_equal_runs(simulate(built["HM440.ssp"], stop_time=10.0),
                      simulate(pkg, stop_time=10.0), rel=0.0, abs_=0.0)


# ---- win64 under Wine ----------------------------------------------------------
#: per FMU: the inputs set, then stepped, then read (in a C host, no master)
HOST_RUNS = {
    "Engine": ({"throttle": 70.0, "engine_speed": 300.0, "engine_acceleration": 50.0},
               ["engine_torque", "torque_max", "manifold_pressure", "engine_work", "idle_air"]),
    "Transmission": ({"engine_torque": 180.0, "p_C1": 1e6, "p_B12": 1e6, "p_LU": 0.0,
                      "wheel_speed": 2.0, "wheel_acceleration": 3.0},
                     ["engine_speed", "turbine_speed", "w_CR", "shaft_torque", "T_B12", "E_C1",
                      "converter_loss"]),
    "Driveline": ({"shaft_torque": 600.0, "shaft_torque_rate": 20.0},
                  ["wheel_speed", "vehicle_speed_mph", "load_torque", "load_work"]),
}


def _host_commands(d, name):
    from fmpy import read_model_description

    md = read_model_description(str(d))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    sets, reads = HOST_RUNS[name]
    cmds = [f"load:{name}:{md.guid}", "setup:0"]
    cmds += [f"setr:{vr[k]}:{x!r}" for k, x in sets.items()] + ["enter", "exit"]
    for _ in range(4):
        cmds.append("step:500:0.001")
        cmds += [f"getr:{vr[k]}" for k in reads]
    return cmds


def _host_values(out):
    vals = []
    for line in out.splitlines():
        if line.startswith(("getr:", "step:")):
            parts = line.split(" -> ")[1].split()
            assert parts[0] == "0", line  # fmi2OK
            if line.startswith("getr:"):
                vals.append(float(parts[1]))
    return vals


@_ci
def test_win64_binaries_give_the_linux64_numbers_under_wine(built, tmp_path):
    """Each win64 DLL loaded by the C host cross-compiled with MinGW-w64 and
    run under Wine: the values the linux64 library gives in the same host,
    to 1e-12."""
    mingw, wine, gcc = native.mingw_compiler(), shutil.which("wine"), shutil.which("gcc")
    if not (mingw and wine and gcc):
        if REQUIRED:
            pytest.fail("gcc, gcc-mingw-w64-x86-64 and wine64 are required here (.ci/run "
                        "installs them)")
        pytest.skip("needs gcc, MinGW-w64 and Wine")
    from pathlib import Path

    src = Path(__file__).resolve().parent / "c_host" / "host.c"
    subprocess.run([gcc, "-O1", "-Wall", "-o", str(tmp_path / "host"), str(src), "-ldl"],
                   check=True)
    subprocess.run([mingw, "-O1", "-Wall", "-o", str(tmp_path / "host.exe"), str(src)],
                   check=True)
    env = dict(os.environ, WINEDEBUG="-all", WINEPREFIX=str(tmp_path / "wine"))
    for name in PLANT:
        _unzip(built["fmus"] / f"{name}.fmu", tmp_path / name)
        cmds = _host_commands(built["fmus"] / f"{name}.fmu", name)
        lin = subprocess.run([str(tmp_path / "host")] + cmds, cwd=tmp_path, capture_output=True,
                             text=True, timeout=120)
        win = subprocess.run([wine, str(tmp_path / "host.exe")] + cmds, cwd=tmp_path,
                             capture_output=True, text=True, timeout=600, env=env)
        assert lin.returncode == 0 and win.returncode == 0, (lin.stdout, win.stdout, win.stderr)
        a, b = _host_values(lin.stdout), _host_values(win.stdout.replace("\r", ""))
        assert len(a) == len(b) == 4 * len(HOST_RUNS[name][1]), (lin.stdout, win.stdout)
        for x, y in zip(a, b):
            assert math.isfinite(x) and (abs(x - y) <= 1e-12 * abs(x) or abs(x - y) <= 1e-9), (
                name, x, y)


def _engine_run(path, w, start, throttle=10.0, steps=20):
    """[[every output] per step] of an Engine FMU held at speed w."""
    from helpers import Fmu

    f = Fmu(str(path)).init(throttle=throttle, engine_speed=w, start=start)
    names = sorted(n for n, v in f.vars.items() if v.causality == "output")
    rows = []
    for k in range(steps):
        f.f.doStep(k * 1e-3, 1e-3)
        rows.append([float(f.get(n)) for n in names])
    f.f.terminate()
    f.f.freeInstance()
    return names, rows


@pytest.mark.parametrize("start", [False, True])
def test_native_engine_equals_the_python_one_on_each_side_of_its_thresholds(built, built_python,
                                                                            start):
    """The scenarios seldom hold the engine near a threshold of its speed:
    the native Engine against the Python one at 0.99x and 1.01x of each
    (standstill, the stall flag's half firing speed, the firing speed where
    combustion is full, the drag's scale speed, idle, the rev limiter's
    start and cut), starter off and on,
    every output of 20 steps at 1e-12."""
    en = DEFAULT.engine
    speeds = [-1.0, -1e-6, 0.0, 1e-6]
    for w in (0.5 * en.fire_speed, en.fire_speed, en.drag_speed, en.idle_speed, en.rev_limit,
              en.rev_cut):
        speeds += [0.99 * w, w, 1.01 * w]
    for w in speeds:
        py = _engine_run(built_python["fmus"] / "Engine.fmu", w, start)
        na = _engine_run(built["fmus"] / "Engine.fmu", w, start)
        rows = [[k * 1e-3] + r for k, r in enumerate(py[1])]
        rows_n = [[k * 1e-3] + r for k, r in enumerate(na[1])]
        assert_equal_runs((["t"] + py[0], rows), (["t"] + na[0], rows_n))


def test_native_engine_equals_the_python_one_at_closed_throttle(built, built_python):
    """With the throttle closed (0 deg, and at the closed-throttle switch
    idle_throttle): each side of the deceleration cut-off's two speeds, of
    the throttle follower's full speed, of idle and of the idle spark
    reserve's two limits; and just above the switch, where neither acts;
    every output of 20 steps at 1e-12."""
    en = DEFAULT.engine
    spark_full = en.idle_spark_retard / en.idle_spark_gain  # rad/s from idle to a limit
    for theta in (0.0, en.idle_throttle, 1.01 * en.idle_throttle):
        for w in (en.idle_speed, en.fuel_resume_speed, en.fuel_cut_speed, en.idle_decel_speed,
                  en.idle_speed + spark_full, en.idle_speed - 2.0 * spark_full):
            for f in (0.99, 1.0, 1.01):
                py = _engine_run(built_python["fmus"] / "Engine.fmu", f * w, False, theta)
                na = _engine_run(built["fmus"] / "Engine.fmu", f * w, False, theta)
                rows = [[k * 1e-3] + r for k, r in enumerate(py[1])]
                rows_n = [[k * 1e-3] + r for k, r in enumerate(na[1])]
                assert_equal_runs((["t"] + py[0], rows), (["t"] + na[0], rows_n))
