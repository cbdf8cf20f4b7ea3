"""The Python FMUs' binary keeps some of the work in C: sets of inputs inside
their valid range are kept there and handed to the Python part before its
next call, and the outputs that are never evaluated live are served from one
evaluation until the next set or step.  Here the binary (through fmpy) and
the bridge called directly in Python (the oracle: no fast path, no cache)
take the same calls: every value read and every status must be the same."""
import importlib.util
import math
import random

import pytest
from fmpy import read_model_description
from fmpy.fmi1 import FMICallException

from helpers import Fmu
from hm440.fmu import bridge
from hm440.fmu.build import ROOT

KINDS = ("Real", "Integer", "Boolean")


def _slave_class(name):
    path = ROOT / "fmus" / name.lower() / f"{name}.py"
    spec = importlib.util.spec_from_file_location(f"oracle_{name}", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return getattr(mod, name)


class Twins:
    """One FMU through its binary and its bridge in Python, called alike."""

    def __init__(self, path, name, tmp_path):
        self.fmu = Fmu(str(path), instance="binary")
        self.inst = bridge.Instance(_slave_class(name), "oracle", str(tmp_path), False, False)
        self.md = read_model_description(str(path))
        self.vars = {v.name: v for v in self.md.modelVariables}

    def _binary(self, fn, *args):
        try:
            return 0, fn(*args)
        except FMICallException as e:
            return e.status, None

    def call(self, what, *args):
        f = self.fmu.f
        b = {"setup": lambda: f.setupExperiment(startTime=0.0),
             "enter": f.enterInitializationMode, "exit": f.exitInitializationMode,
             "step": lambda t, h: f.doStep(t, h), "terminate": f.terminate}[what]
        o = {"setup": lambda: self.inst.setup_experiment(0.0, None, None),
             "enter": self.inst.enter_initialization_mode,
             "exit": self.inst.exit_initialization_mode, "step": self.inst.do_step,
             "terminate": self.inst.terminate}[what]
        sb, _ = self._binary(b, *args)
        so = o(*args)[0]
        assert (sb > 1) == (so > 1), (what, args, sb, so)

    def set(self, kind, names, values):
        vrs = [self.vars[n].valueReference for n in names]
        sb, _ = self._binary(getattr(self.fmu.f, f"set{kind}"), vrs, values)
        so = self.inst.set(kind, vrs, values)[0]
        assert (sb > 1) == (so > 1), (names, values, sb, so)
        return sb

    def get(self, kind, names):
        vrs = [self.vars[n].valueReference for n in names]
        sb, vb = self._binary(getattr(self.fmu.f, f"get{kind}"), vrs)
        so, vo, _ = self.inst.get(kind, vrs)
        assert (sb > 1) == (so > 1), (names, sb, so)
        if so <= 1:
            vo = [bool(x) for x in vo] if kind == "Boolean" else vo
            vb = [bool(x) for x in vb] if kind == "Boolean" else list(vb)
            assert vb == vo, [(n, b, o) for n, b, o in zip(names, vb, vo) if b != o]
        return vb

    def names(self, kind, causality):
        return [n for n, v in self.vars.items() if v.type == kind and v.causality == causality]


def _inputs(tw, k):
    """Real inputs near their start values (the Controller's vehicle speed
    ramping through the 1-2 and 2-3 shift points), Boolean inputs random."""
    names = tw.names("Real", "input")
    vals = []
    for n in names:
        x0 = float(tw.vars[n].start or 0.0)
        x = 0.12 * k if n == "vehicle_speed_mph" else x0 * (1.0 + 0.01 * math.sin(0.1 * k))
        vals.append(x)
    return names, vals


@pytest.mark.parametrize("fmu,build", [("Controller", "built"), ("Transmission", "built_python")])
def test_the_binary_answers_as_the_bridge(request, fmu, build, tmp_path):
    tw = Twins(request.getfixturevalue(build)["fmus"] / f"{fmu}.fmu", fmu, tmp_path)
    rng = random.Random(1)
    tw.call("setup")
    tw.call("enter")
    if fmu == "Controller":  # the closed 1-2 shift: outputs that follow the inputs at every step
        tw.set("Integer", ["control_mode"], [1])
    tw.call("exit")
    outs = {k: tw.names(k, "output") for k in KINDS}
    every = [n for n, v in tw.vars.items() if v.type == "Real"]
    t, h, seen = 0.0, 1e-3, set()
    for k in range(400):
        names, vals = _inputs(tw, k)
        tw.set("Real", names, vals)
        bools = tw.names("Boolean", "input")
        if bools:
            tw.set("Boolean", bools, [rng.random() < 0.5 for _ in bools])
        # the same outputs read in different batches: each answer the bridge's
        for kind in KINDS:
            if outs[kind]:
                tw.get(kind, outs[kind])
                tw.get(kind, rng.sample(outs[kind], max(1, len(outs[kind]) // 3)))
        # a mixed read: outputs (live ones too), inputs and parameters in one call
        got = tw.get("Real", rng.sample(every, 12))
        if k % 37 == 5:  # refused (not finite): nothing changes, in either
            assert tw.set("Real", names[:1], [math.nan]) > 1
            tw.get("Real", names[:3] + outs["Real"][:3])
        if k % 53 == 7:  # a set of the values an input has already
            tw.set("Real", names, vals)
        tw.call("step", t, h)
        t += h
        seen.add(tuple(tw.get("Real", outs["Real"])))
        assert got is not None
    # (the outputs moved, so a value served stale would have shown: the
    # Controller's as its shift runs, the Transmission's at every step)
    assert len(seen) >= (4 if fmu == "Controller" else 400), len(seen)
    tw.call("terminate")
    # after fmi2Terminate a set is refused by both, whatever its value
    assert tw.set("Real", names[:1], vals[:1]) > 1
    tw.get("Real", outs["Real"])
