"""FMU statuses a third-party host can rely on: every declared min/max is
the range enforced (a value just outside is refused with fmi2Error, the
bound itself taken), extreme finite inputs and parameters never reach an
output, an output that is not finite is an fmi2Error (never fmi2OK), an
oversized communication step is refused at once, zero-length gets and
sets obey the state machine, and the model description says what a tool
shows (unit factors, ascending dependencies, descriptions, allowed values,
display units)."""
import math
import time

import pytest
from fmpy.fmi1 import FMICallException
from lxml import etree
from helpers import Fmu

from hm440.fmu import bridge, interfaces
from hm440.fmu.slave import MAX_COMMUNICATION_STEP, Hm440Slave

NAMES = ["Engine", "Transmission", "Driveline", "Controller"]


@pytest.fixture(scope="module")
def fmus(any_build):
    """Each build in turn (the native plant, then all four Python)."""
    return {n: str(any_build["fmus"] / f"{n}.fmu") for n in NAMES}


def _outside(x, side):
    """A value just outside bound ``x`` (1 % or one unit of it)."""
    step = max(abs(x) * 0.01, 1.0 if isinstance(x, int) else 1e-9)
    return (x - step if side == "min" else x + step) if not isinstance(x, int) else (
        x - 1 if side == "min" else x + 1)


@pytest.mark.parametrize("name", NAMES)
def test_every_declared_range_is_the_one_enforced(fmus, name, capfd):
    """For each input and parameter with a min or max in modelDescription.xml:
    the bound itself is taken, a value 1 % (or one count) beyond it is
    refused by the set with fmi2Error naming the variable, and the value
    before stays."""
    f = Fmu(fmus[name], "ranges")
    f.f.setupExperiment(startTime=0.0)
    f.f.enterInitializationMode()
    checked = 0
    for v in f.md.modelVariables:
        if v.causality not in ("input", "parameter") or v.type not in ("Real", "Integer"):
            continue
        conv = float if v.type == "Real" else int
        start = conv(v.start)
        if v.min is None and v.max is None:
            continue
        for side in ("min", "max"):
            bound = getattr(v, side)
            if bound is None:
                continue
            bound = conv(bound)
            f.set(**{v.name: bound})
            assert f.get(v.name) == bound
            with pytest.raises(FMICallException) as e:
                f.set(**{v.name: _outside(bound, side)})
            assert e.value.status == 3, v.name
            assert f.get(v.name) == bound, v.name  # nothing changed
            checked += 1
        f.set(**{v.name: start})
    assert checked >= 4
    out = capfd.readouterr().out
    assert "must lie in" in out or "must not be negative" in out
    f.f.exitInitializationMode()  # every value back at its start: a valid FMU
    f.f.doStep(0.0, 1e-3)


@pytest.mark.parametrize("name,what,value", [
    ("Transmission", "wheel_speed", 1e308), ("Engine", "engine_speed", 1e308),
    ("Driveline", "initial_wheel_speed", 1e308), ("Driveline", "driveline.mass", 5e-324),
    ("Transmission", "p_C2", 1e15), ("Controller", "shaft_torque", -1e300)])
def test_extreme_finite_values_are_refused(fmus, name, what, value, capfd):
    """The values the outside test found giving +-inf outputs under fmi2OK."""
    f = Fmu(fmus[name], "extreme")
    f.f.setupExperiment(startTime=0.0)
    f.f.enterInitializationMode()
    with pytest.raises(FMICallException) as e:
        f.set(**{what: value})
    assert e.value.status == 3
    assert f"refused {what}: must lie in" in capfd.readouterr().out
    f.f.exitInitializationMode()
    f.f.doStep(0.0, 1e-3)
    outs = f.outputs()
    assert all(math.isfinite(x) for x in outs.values() if isinstance(x, float))


@pytest.mark.parametrize("name", NAMES)
def test_an_oversized_step_is_refused_at_once(fmus, name, capfd):
    """fmi2DoStep(t, 1e300) returned after 10.7 s of CPU for a 100 s step;
    above the documented maximum it is refused (fmi2Error, nothing done),
    the FMU stays usable, and the maximum itself is taken in bounded time."""
    f = Fmu(fmus[name], "huge-step").init()
    t0 = time.process_time()
    for h in (1e300, 100.0, MAX_COMMUNICATION_STEP * 1.01):
        with pytest.raises(FMICallException) as e:
            f.f.doStep(0.0, h)
        assert e.value.status == 3
    assert time.process_time() - t0 < 1.0
    assert f"above the {MAX_COMMUNICATION_STEP:g} s this FMU takes" in capfd.readouterr().out
    f.f.doStep(0.0, MAX_COMMUNICATION_STEP)  # the maximum is a step like any other
    f.f.doStep(MAX_COMMUNICATION_STEP, 1e-3)


@pytest.mark.parametrize("name", NAMES)
def test_zero_length_gets_and_sets_obey_the_state_machine(fmus, name):
    """fmi2GetReal/SetReal with no value reference: OK where a get (set) is
    allowed, fmi2Error where it is not (a get before initialization, a set
    after fmi2Terminate), as with one or more references."""
    import ctypes

    f = Fmu(fmus[name], "zero")
    vr = (ctypes.c_uint * 1)()
    val = (ctypes.c_double * 1)()

    def call(fn):
        return getattr(f.f.dll, fn)(f.f.component, vr, ctypes.c_size_t(0), val)

    assert call("fmi2GetReal") == 3  # instantiated: no get
    assert call("fmi2SetReal") == 0
    f.f.setupExperiment(startTime=0.0)
    f.f.enterInitializationMode()
    assert call("fmi2GetReal") == 0 and call("fmi2SetReal") == 0
    f.f.exitInitializationMode()
    assert call("fmi2GetReal") == 0 and call("fmi2SetReal") == 0
    f.f.terminate()
    assert call("fmi2GetReal") == 0  # terminated: gets allowed, sets not
    assert call("fmi2SetReal") == 3


class _Overflowing(Hm440Slave):
    """A Driveline whose model gives vehicle_acceleration = inf (no input
    in range reaches an overflow any more: this is the last line)."""

    fmu_name = "Driveline"
    feedthrough = False

    def make_model(self, params, p):
        return object()

    def apply_inputs(self, model, u):
        pass

    def initialize_model(self, model):
        pass

    def read_outputs(self, model, u):
        return {v.name: (math.inf if v.name == "vehicle_acceleration" else 0.0)
                for v in interfaces.ALL["Driveline"] if v.causality == "output"}

    def commit_step(self, model, t, h):
        pass

    def live_output(self, model, name, u):
        return self.read_outputs(model, u)[name]


def test_a_non_finite_output_is_an_error_never_ok(tmp_path):
    inst = bridge.Instance(_Overflowing, "overflow", str(tmp_path), False, True)
    for call in (lambda: inst.setup_experiment(0.0, None, None),
                 inst.enter_initialization_mode, inst.exit_initialization_mode):
        assert call()[0] == 0
    by_name = {v[1]: vr for vr, v in inst.vars.items()}
    for names in (["vehicle_acceleration"], ["wheel_speed", "vehicle_acceleration"]):
        status, values, msgs = inst.get("Real", [by_name[n] for n in names])
        assert status == 3 and values is None, names
        text = " ".join(m[2] for m in msgs)
        assert "vehicle_acceleration = inf" in text and "not finite" in text
    # one evaluation: none of it is served
    assert inst.get("Real", [by_name["wheel_speed"]])[0] == 3


def _md(fmus, name):
    import zipfile

    with zipfile.ZipFile(fmus[name]) as z:
        return etree.fromstring(z.read("modelDescription.xml"))


@pytest.mark.parametrize("name", NAMES)
def test_the_model_description_says_what_a_tool_shows(fmus, name):
    md = _md(fmus, name)
    units = {u.get("name"): u for u in md.iter("Unit")}
    svs = md.find("ModelVariables").findall("ScalarVariable")
    for sv in svs:
        d = sv.get("description") or ""
        assert d and not d.startswith("core parameter"), sv.get("name")
        assert "issue " not in d and " M8" not in d, (sv.get("name"), d)
        child = sv[0]
        if child.tag == "String" and sv.get("name") in interfaces.CHOICES:
            for c in interfaces.CHOICES[sv.get("name")]:
                assert f'"{c}"' in d
        if child.get("unit") == "rad/s":
            assert child.get("displayUnit") == "rpm"
        if child.get("unit") == "Pa":
            assert child.get("displayUnit") == "bar"
    for u in md.find("ModelStructure").iter("Unknown"):
        deps = [int(x) for x in (u.get("dependencies") or "").split()]
        assert deps == sorted(deps), u.get("index")
    if "N.h2/km2" in units:  # 1 N/(km/h)^2 = 12.96 kg/m
        assert float(units["N.h2/km2"].find("BaseUnit").get("factor")) == pytest.approx(12.96)
    for u, shown in (("rad/s", "rpm"), ("Pa", "bar"), ("m/s", "km/h")):
        if u in units:
            assert shown in [d.get("name") for d in units[u].findall("DisplayUnit")]
    rpm = [d for d in md.iter("DisplayUnit") if d.get("name") == "rpm"]
    if rpm:
        assert float(rpm[0].get("factor")) == pytest.approx(60 / (2 * math.pi))


def test_the_load_coefficient_in_si_is_what_the_thesis_gives(fmus):
    """driveline.load_c2 = 4.479e-2 N/(km/h)^2 is 0.5805 kg/m in SI: a tool
    converting with the declared factor shows that, not 580.5."""
    md = _md(fmus, "Driveline")
    sv = next(s for s in md.iter("ScalarVariable") if s.get("name") == "driveline.load_c2")
    unit = next(u for u in md.iter("Unit") if u.get("name") == sv[0].get("unit"))
    si = float(sv[0].get("start")) * float(unit.find("BaseUnit").get("factor"))
    assert si == pytest.approx(4.479e-2 * 3.6 ** 2)
    assert si == pytest.approx(0.5805, rel=1e-3)


def test_a_parameter_with_an_infinite_default_reads_and_takes_it(fmus):
    """valves.rate = inf ("ideal valves") is read with fmi2OK (libcosim reads
    every variable) and can be set back; an infinite output still cannot."""
    f = Fmu(fmus["Transmission"], "inf-param")
    f.f.setupExperiment(startTime=0.0)
    f.f.enterInitializationMode()
    assert f.get("valves.rate") == math.inf
    f.set(**{"valves.rate": math.inf})
    f.f.exitInitializationMode()
    assert f.get("valves.rate") == math.inf
