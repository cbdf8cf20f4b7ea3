"""Helpers shared by the test modules (fixtures are in conftest.py)."""
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave


def first_gear_powertrain(params, w_T=369.71, w_P=400.0, T_S=1569.8, throttle=70.0,
                          p_line=1.0e6):
    """A PowertrainModel in 1st gear (C1 and B12 locked) at a kinematically
    consistent state near the thesis's 1-2 shift point (Table 4.2.1)."""
    from hm440.models import PowertrainModel
    from hm440.physics.gearbox import GEARS, GearboxSolver
    from hm440.physics import planetary as pl

    s = GearboxSolver(params)
    w = s.kinematic_speeds(GEARS[1], w_T)
    w[pl.P] = w_P
    w_V = params.planetary.R_D * w[pl.CR]
    m = PowertrainModel(params, w0=w, T_S0=T_S, w_V0=w_V, throttle0=throttle)
    m.set_inputs(pressures={"C1": p_line, "B12": p_line}, throttle=throttle)
    m.initialize()
    return m


def c2_ramp(m, t0, rate=4.0e6, p0=2.0e5, p_max=1.5e6):
    return min(p_max, p0 + rate * (m.t - t0))


def run_shift(params, seconds=1.5, h_max=None):
    m = first_gear_powertrain(params)
    if h_max is not None:
        m.h_max = h_max
    t0 = m.t
    history = []
    for _ in range(int(round(seconds / 1e-3))):
        m.set_inputs(pressures={"C2": c2_ramp(m, t0)})
        m.advance(1e-3)
        history.append((m.t, frozenset(m.mode[0].locked)))
    return m, history


class Fmu:
    """An instantiated FMU with name-based access (fmpy's FMU2Slave)."""

    _unzipped = {}

    def __init__(self, path, instance="a"):
        self.md = read_model_description(path)
        if path not in Fmu._unzipped:
            Fmu._unzipped[path] = extract(path)
        self.vars = {v.name: v for v in self.md.modelVariables}
        self.f = FMU2Slave(guid=self.md.guid, unzipDirectory=Fmu._unzipped[path],
                           modelIdentifier=self.md.coSimulation.modelIdentifier,
                           instanceName=instance)
        # fmpy's default logger prints the FMU's messages to stdout (capfd reads them)
        self.f.instantiate(loggingOn=True)

    def set(self, **values):
        for name, v in values.items():
            var = self.vars[name]
            if var.type == "Real":
                self.f.setReal([var.valueReference], [float(v)])
            elif var.type == "Integer":
                self.f.setInteger([var.valueReference], [int(v)])
            elif var.type == "Boolean":
                self.f.setBoolean([var.valueReference], [bool(v)])
            else:
                self.f.setString([var.valueReference], [str(v)])

    def get(self, *names):
        out = []
        for name in names:
            var = self.vars[name]
            if var.type == "Real":
                out.append(self.f.getReal([var.valueReference])[0])
            elif var.type == "Integer":
                out.append(self.f.getInteger([var.valueReference])[0])
            else:
                out.append(self.f.getBoolean([var.valueReference])[0])
        return out if len(out) > 1 else out[0]

    def init(self, **start):
        self.f.setupExperiment(startTime=0.0)
        self.f.enterInitializationMode()
        self.set(**start)
        self.f.exitInitializationMode()
        return self

    def outputs(self):
        return {n: self.get(n) for n, v in self.vars.items() if v.causality == "output"}
