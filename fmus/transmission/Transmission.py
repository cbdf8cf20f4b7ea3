"""Transmission FMU: torque converter with lock-up + HM440 gearbox + engine
inertia + output shaft spring (T_S a state; the cut to the Driveline is at
the vehicle)."""
import importlib

_RT = "hm440"  # the build replaces this with the FMU's private copy of the runtime
_slave = importlib.import_module(_RT + ".fmu.slave")
_models = importlib.import_module(_RT + ".models")
ELEMENTS = importlib.import_module(_RT + ".physics.elements").ELEMENTS
_P_KEYS = tuple(f"p_{n}" for n in ELEMENTS)


class Transmission(_slave.Hm440Slave):
    """HM440 transmission: converter, lock-up clutch, compound planetary, C1-C4, B12, BR, output shaft."""

    fmu_name = "Transmission"
    feedthrough = False  # T_X: evaluated with the inputs of the last step (no algebraic loop)

    def make_model(self, params, p):
        w0 = [p[f"initial_{c}"] for c in ("w_P", "w_T", "w_SI", "w_RR", "w_SR", "w_CR")]
        return _models.TransmissionModel(params, w0=w0, T_S0=p["initial_shaft_torque"])

    def apply_inputs(self, m, u):
        m.set_inputs(T_E=u["engine_torque"], dT_E=u["engine_torque_rate"], w_V=u["wheel_speed"],
                     dw_V=u["wheel_acceleration"],
                     pressures=dict(zip(ELEMENTS, map(u.__getitem__, _P_KEYS))))

    def read_outputs(self, m, u):
        return m.outputs()

    def live_output(self, m, name, u):
        # the one output with feedthrough: dT_S/dt for the wheel speed now,
        # the input carried forward with its rate if it was set a step ago
        # (a master that reads outputs before it sets the inputs)
        w_V = u["wheel_speed"] + u["wheel_acceleration"] * self._input_age()
        return m.shaft_torque_rate(w_V)
