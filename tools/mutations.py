"""A mutation run you can repeat: physical mutations of listed parameters,
laws and thresholds, FMI rules and the master, one at a time, each in a copy
of src/ and tests/, against the fast physics and thesis tests (or the tests
a mutant names: the FMU-level ones build the FMUs); prints which test caught
each mutant and the caught/total score.

Run: python tools/mutations.py [name ...]    (about 30 min for all)
A mutant is caught when pytest fails (the first failing test is named).  A
parameter mutant caught by the transcription check (test_thesis_constants)
is run again without it, so the score also says how many mutants a test of
the model's behaviour catches.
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
         "tests/test_closed_loop.py", "tests/test_thresholds.py"]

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
    ("engine air coefficient +2 %", "params_engine.py", "c_ma: float = 379.36",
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
    ("C3 piston area 0.0059 -> 0.0065", "params.py",
     "C3: PlateClutch = PlateClutch(N=8, R=0.050, A=0.0059)",
     "C3: PlateClutch = PlateClutch(N=8, R=0.050, A=0.0065)"),
    ("reverse band wrap angle 6.0 -> 6.6", "params.py",
     "BR: Band = Band(theta=6.0, R=0.075, A=0.0044)", "BR: Band = Band(theta=6.6, R=0.075, A=0.0044)"),
    ("reaction carrier inertia +10 %", "params.py", "I_CR: float = 0.005806",
     "I_CR: float = 0.0063866"),
    ("reaction sun modulus 0.3621 -> 0.37", "params.py", "R_SR: float = 0.3621",
     "R_SR: float = 0.37"),
    ("mu decay 0.033 -> 0.030", "params.py", "mu_decay: float = 0.033",
     "mu_decay: float = 0.030"),
    ("rolling resistance 158.2 -> 140", "params.py", "load_c0: float = 158.2",
     "load_c0: float = 140.0"),
    ("turbine coefficient w_P^2 +5 %", "params.py", "turbine: tuple = (5.7656e-3,",
     "turbine: tuple = (6.05388e-3,"),
    ("coupling coefficient w_P w_T +5 %", "params.py",
     "coupling: tuple = (-6.7644e-3, 3.20084e-2,", "coupling: tuple = (-6.7644e-3, 3.360882e-2,"),
    ("manifold volume +20 % (ours)", "params_engine.py", "V_m: float = 3.0e-3",
     "V_m: float = 3.6e-3"),
    ("shaft spring law sign", "physics/driveline.py",
     "return self.dl.k * (w_o - w_V), dw_V, T_L  # eq. 2.3.3",
     "return self.dl.k * (w_V - w_o), dw_V, T_L  # eq. 2.3.3"),
    ("converter: no coupling phase", "physics/torque_converter.py",
     "if t_t < t_p:  # torque ratio below one: fluid coupling", "if False:"),
    ("eq. 4.1.1.8 Sat without |S|", "control/trajectory.py",
     "return s / phi if abs(s) < phi else math.copysign(1.0, s)",
     "return s / phi if s < phi else math.copysign(1.0, s)"),
    ("eq. 4.2.4 Delta = shift time (no phase)", "control/trajectory.py",
     "delta = shift_time / (1.0 - phi / math.pi)", "delta = shift_time"),
    ("eq. 4.2.4 amplitude as printed (dw_t1/2)", "control/trajectory.py",
     "A = 2.0 * dw_t1 / (1.0 + math.cos(phi))", "A = dw_t1"),
    ("eq. 4.2.5 as printed (2 dT_S / T_S)", "control/sliding_mode.py",
     'T = -2.0 * m["dT_S"] / d2m if d2m != 0.0 else 0.0',
     'T = 2.0 * m["dT_S"] / m["T_S"] if d2m != 0.0 else 0.0'),
    ("eq. 4.1.1.7 eta1 term sign", "control/trajectory.py",
     "- self.cl.eta1 * sat(S1, self.cl.phi1)) / self.k",
     "+ self.cl.eta1 * sat(S1, self.cl.phi1)) / self.k"),
    ("eq. 4.1.2.10 eta2 term sign", "control/sliding_mode.py",
     "- self.cl.eta2 * sat(S2, self.cl.phi2)) / md.b_E",
     "+ self.cl.eta2 * sat(S2, self.cl.phi2)) / md.b_E"),
    # thresholds, each moved a little or by orders of magnitude
    ("static capacity +20 %", "physics/friction.py",
     "return p * geometry_factor(elem, fr.mu_static)",
     "return 1.2 * p * geometry_factor(elem, fr.mu_static)"),
    ("break-away at 1.02x the capacity", "physics/transmission.py",
     "worst, worst_v = None, 1.0 + 1e-12", "worst, worst_v = None, 1.02"),
    ("locking band 1000x slip_zero", "physics/transmission.py",
     "near_zero = abs(slip[n]) <= eps", "near_zero = abs(slip[n]) <= 1000 * eps"),
    ("slip_zero 1e-9 -> 1e-6", "params.py", "slip_zero: float = 1e-9", "slip_zero: float = 1e-6"),
    ("combustion at and below standstill", "physics/engine.py",
     "        if x <= 0.0:\n            return 0.0\n", ""),
    ("full combustion from 1.05x fire_speed", "physics/engine.py",
     "        if x >= 1.0:", "        if x >= 1.05:"),
    ("speed limit 1e4 -> 1e5 rad/s", "units.py", "SPEED_LIMIT = 1.0e4", "SPEED_LIMIT = 1.0e5"),
    # chapter 4 after the shift: a 1 % engine-torque step at the shift end
    ("engine torque held 1 % high after the 1-2", "control/sliding_mode.py",
     'T_eng, T_C2 = (m["T_max"] if self.engine_limited else s.T_hold), None',
     'T_eng, T_C2 = (m["T_max"] if self.engine_limited else 1.01 * s.T_hold), None'),
    # FMI rules and the master (these build the FMUs: a few minutes each)
    ("fmi2DoStep at any time", "fmu/slave.py",
     "if abs(t - self._t) > 1e-9 * max(1.0, abs(t)):", "if False:",
     ["tests/test_any_host.py::test_a_mistimed_step_and_the_first_reference_past_the_last_are_errors"]),
    ("declared max not enforced", "fmu/interfaces.py",
     "if kind == \"finite\" or lo <= x <= hi:", "if kind == \"finite\" or lo <= x:",
     ["tests/test_fmu_statuses.py::test_every_declared_range_is_the_one_enforced"]),
    ("master drops the last SSD connection", "cosim/connections.py",
     "        for a, b, c, d in self.system.connections:",
     "        for a, b, c, d in self.system.connections[:-1]:",
     ["tests/test_ssp_master.py::test_every_ssd_connection_is_made"]),
    ("a state restore keeps the gear mode", "models/transmission.py",
     '        self.mode = Mode(frozenset(s["locked"]), tuple(tuple(v) for v in s["signs"]))\n',
     "",
     ["tests/test_fmus.py::test_a_state_restored_across_a_gear_change_is_the_gear_it_was_saved_in"]),
    ("non-finite outputs served", "fmu/slave.py",
     "    if x != x or x in (math.inf, -math.inf):", "    if False:",
     ["tests/test_fmu_statuses.py::test_a_non_finite_output_is_an_error_never_ok"]),
    # the master's stepper running many points a call
    ("master: a block's kept rows one point late", "cosim/stepper.c",
     "(p->offered + d->offered) % p->every == 0", "(p->offered + d->offered + 1) % p->every == 0",
     ["tests/test_streaming.py"]),
    ("master: a failed step's row dropped", "cosim/stepper.c",
     "                d->rows++; /* a step failed: the point's row is complete */",
     "                (void)0;",
     ["tests/test_streaming.py"]),
    # the Python FMUs' binary: its fast path and its cache of outputs
    ("Python binary: outputs kept across a step", "fmu/c/bridge_call.c",
     '    if (c->npend || strcmp(method, "get") != 0) /* (a get reads; it changes nothing) */',
     '    if (c->npend || (strcmp(method, "get") != 0 && strcmp(method, "do_step") != 0))',
     ["tests/test_python_binary.py"]),
    ("Python binary: an input's range not checked", "fmu/c/fmi2Functions.c",
     "(kind != K_BOOLEAN && !(x >= v->lo && x <= v->hi)))", "(0))",
     ["tests/test_python_binary.py"]),
    # the native plant FMUs: their FMI layer, and their C physics (the twin of
    # the Python model, caught by the native-against-Python comparison)
    ("native: fmi2DoStep at any time", "fmu/native/fmi2Functions.c",
     "if (!(fabs(t - c->d.t) <= 1e-9 * fmax(1.0, fabs(t))))", "if (0)",
     ["tests/test_any_host.py::test_a_mistimed_step_and_the_first_reference_past_the_last_are_errors"]),
    ("native: the first reference past the last taken", "fmu/native/fmi2Functions.c",
     "if (vr[i] >= N_VARS) {", "if (vr[i] > N_VARS) {",
     ["tests/test_any_host.py::test_a_mistimed_step_and_the_first_reference_past_the_last_are_errors"]),
    ("native: declared max not enforced", "fmu/native/fmi2Functions.c",
     "(v->lo <= x && x <= v->hi)", "(v->lo <= x)",
     ["tests/test_fmu_statuses.py::test_every_declared_range_is_the_one_enforced"]),
    ("native: full combustion from 1.05x fire_speed", "fmu/native/engine.c",
     "    if (x >= 1.0)\n        return fuel_factor(g, N, theta);",
     "    if (x >= 1.05)\n        return fuel_factor(g, N, theta);",
     ["tests/test_native.py::test_native_plant_equals_the_python_model",
      "tests/test_native.py::test_native_engine_equals_the_python_one_on_each_side_of_its_thresholds"]),
    ("native: converter without its coupling phase", "fmu/native/transmission.c",
     "    if (t_t < t_p) {", "    if (0) {",
     ["tests/test_native.py::test_native_plant_equals_the_python_model"]),
    ("native: no fuel cut-off at closed throttle", "fmu/native/engine.c",
     "        f *= fade(N, g->fuel_resume_speed, g->fuel_cut_speed);", "        f *= 1.0;",
     ["tests/test_native.py::test_native_engine_equals_the_python_one_at_closed_throttle"]),
    ("the 1-2 shift's last command held after it", "control/sliding_mode.py",
     "s.update(phase=NONE, done=True, t_f=t, T_hold=T_hold)",
     "s.update(phase=NONE, done=True, t_f=t, T_hold=s.T_eng)",
     ["tests/test_any_master.py::test_closed_loop_in_every_master"]),
    ("lock-up: the engine's inertia torque not taken off", "control/lockup.py",
     "        return max(T_max + self.I * min(ds_D, 0.0), T_min)", "        return None",
     ["tests/test_upshifts.py::test_the_lock_up_closes_on_the_slip_without_a_shock"]),
    ("no deceleration fuel cut-off", "physics/engine.py",
     "            f *= self._fade(N, en.fuel_resume_speed, en.fuel_cut_speed)", "            f *= 1.0",
     ["tests/test_thresholds.py", "tests/test_scenarios.py"]),
    ("the shaft damper's heat not counted", "models/powertrain.py",
     "self.params.driveline.c * (w_o - w_V) ** 2] + lag)",
     "0.0 * self.params.driveline.c * (w_o - w_V) ** 2] + lag)", ["tests/test_driveline.py"]),
    ("the damped profile's damper halved", "profiles.py", '"driveline.c": 35.0',
     '"driveline.c": 17.5', ["tests/test_driveline.py"]),
    ("the converter's stall ratio ignored", "physics/torque_converter.py",
     "    w_t = max(w_t, cv.stall_ratio * w_p)", "    w_t = w_t",
     ["tests/test_converter_friction.py"]),
    ("the converter lag's turbine torque led by the pump's", "physics/torque_converter.py",
     "(T_T - T_conv[1]) / cv.time_constant", "(T_P - T_conv[1]) / cv.time_constant",
     ["tests/test_converter_friction.py"]),
    ("native: the converter lag's turbine torque led by the pump's",
     "fmu/native/transmission.c", "dx[IX_TT] = (tt - x[IX_TT]) / m->time_constant;",
     "dx[IX_TT] = (tp - x[IX_TT]) / m->time_constant;",
     ["tests/test_native.py::test_native_plant_equals_the_python_model"]),
    ("downshifts one gear at a time (no skip shifts)", "control/schedule.py",
     "        while h > 1 and v < map_speed(self.map, h, th, down=True):",
     "        if h > 1 and v < map_speed(self.map, h, th, down=True):",
     ["tests/test_downshifts.py"]),
    ("no shift timer", "control/schedule.py",
     "        held = self.last_end is not None and t - self.last_end < self.map.min_time_in_gear",
     "        held = False", ["tests/test_downshifts.py"]),
    ("closed-loop downshift without the model's feed-forward", "control/downshift.py",
     "            return (ds_D - lam * e - 0.25 * lam * lam * ie - A) / (B * k)",
     "            return (ds_D - lam * e - 0.25 * lam * lam * ie) / (B * k)",
     ["tests/test_downshifts.py"]),
    ("closed-loop downshift: the on-coming applied before synchronism", "control/downshift.py",
     "        p_on = self.line[on] if on in SPRAG else 0.0",
     "        p_on = self.line[on]", ["tests/test_downshifts.py"]),
    ("closed-loop downshift carried on after the driver lifts", "control/downshift.py",
     "                               or not power_on or t - t0 >= sm.down_max_time):",
     "                               or t - t0 >= sm.down_max_time):", ["tests/test_downshifts.py"]),
    ("the converter clutch without its hysteresis", "control/driver.py",
     "        return v_mph >= (on - m.tcc_hysteresis if self._tcc is not None else on)",
     "        return v_mph >= on", ["tests/test_driver.py"]),
    ("the converter clutch held while the driver brakes", "control/driver.py",
     "        if g < 3 or self.phase != NONE or self._brake > 0.0 or \\",
     "        if g < 3 or self.phase != NONE or \\", ["tests/test_driver.py"]),
    ("no idle spark reserve (the spark fixed at its idle retard)", "physics/engine.py",
     "        offset = min(max(en.idle_spark_gain * (en.idle_speed - N), -R), 2.0 * R) - R",
     "        offset = -R", ["tests/test_engine.py", "tests/test_downshifts.py"]),
    ("the idle spark reserve kept under the fuel cut-off", "physics/engine.py",
     "        return spark + self.fuel_factor(N, theta) * offset",
     "        return spark + offset", ["tests/test_engine.py", "tests/test_scenarios.py"]),
    ("a skip downshift keeps C3 applied", "control/schedule.py",
     "            for n in self._idle_sprags(g, h):\n                p[n] = 0.0",
     "            for n in self._idle_sprags(g, h):\n                pass",
     ["tests/test_downshifts.py"]),
    ("C1 applied at a skip downshift's command", "control/schedule.py",
     '            if all(meas[f"locked_{n}"] for n in GEARS[h]):',
     "            if True:", ["tests/test_downshifts.py"]),
    ("the damped shaft's loop on T_S itself", "control/trajectory.py",
     "        e1 = m[\"T_S\"] - T_SD\n        if self.c > 0.0:",
     "        e1 = m[\"T_S\"] - T_SD\n        if False:",
     ["tests/test_upshifts.py::test_every_upshift_closed_loop_completes_without_flare_or_tie_up"]),
    ("the upshift's end not re-aimed", "control/upshift.py",
     "                self._aim_end(m)\n", "",
     ["tests/test_upshifts.py::test_every_upshift_closed_loop_completes_without_flare_or_tie_up"]),
    ("an upshift's lost loop kept on", "control/upshift.py",
     "        if not self._loop_lost(e1, T_S):\n            return\n        self._warn(",
     "        if True:\n            return\n        self._warn(",
     ["tests/test_upshifts.py::test_an_upshift_that_cannot_be_planned_is_postponed_not_an_error"]),
    ("a lost loop completed by a step to line pressure", "control/trajectory.py",
     "        if not s.fallback or self.ramp_rate <= 0.0:",
     "        if True:",
     ["tests/test_any_master.py::test_commands_two_steps_late_give_the_loop_up_and_complete_every_shift"]),
    ("a calibration undoes the damped vehicle", "cosim/ssp.py",
     '    return {k for k in extra.get(comp, {}) if k in sc.get("fixed", ()) and k in own}',
     "    return set()", ["tests/test_calibration.py"]),
    ("a cycle's shifts from the gear only (back-to-back shifts merged)", "cycle_summary.py",
     "        if gc[i] != gc[i - 1]:",
     "        if gc[i] != gc[i - 1] and phase[i] == 0:",
     ["tests/test_drive_cycle.py::test_shifts_are_counted_from_the_gear_command"]),
]

#: the transcription check: a parameter mutant it catches is also run without
#: it, to show whether the model's behaviour (a thesis number, a pin) moves
CONSTANTS_TEST = "tests/test_thesis_constants.py"


def run_one(name, rel, old, new, python, tests=TESTS):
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
                            *tests], cwd=tmp, capture_output=True, text=True,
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
    base = run_one("(none)", "params.py", "mass: float = 1644.0", "mass: float = 1644.0", python)
    print(f"{'unmutated':45s} {base[1] if base[1] != 'SURVIVED' else 'passes'} ({base[2]:.0f} s)")
    if base[1] != "SURVIVED":
        raise SystemExit("the unmutated copy fails its tests: fix that first")
    caught = behaviour = 0
    for name, rel, old, new, *own in chosen:
        tests = own[0] if own else TESTS  # a mutant may name the tests of its kind
        n, res, dt = run_one(name, rel, old, new, python, tests)
        caught += res.startswith("caught")
        line = f"{n:45s} {res} ({dt:.0f} s)"
        if CONSTANTS_TEST in res:  # also without the transcription check
            others = [t for t in tests if t != CONSTANTS_TEST]
            _, res2, dt2 = run_one(name, rel, old, new, python, others)
            behaviour += res2.startswith("caught")
            line += f"; without it: {res2} ({dt2:.0f} s)"
        else:
            behaviour += res.startswith("caught")
        print(line, flush=True)
    print(f"score: {caught}/{len(chosen)} mutants caught; {behaviour}/{len(chosen)} by a test "
          f"of the model's behaviour (not only the transcription check)")
    return 0 if caught == len(chosen) else 1


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
