"""Driveline FMU: the vehicle side of the output shaft, vehicle inertia and
road load (thesis 2.3), driven by the shaft torque."""
import importlib

_RT = "hm440"  # the build replaces this with the FMU's private copy of the runtime
_slave = importlib.import_module(_RT + ".fmu.slave")
_models = importlib.import_module(_RT + ".models")


class Driveline(_slave.Hm440Slave):
    """HM440 driveline: vehicle inertia m r^2 and road load, driven by the shaft torque."""

    fmu_name = "Driveline"
    #: the speeds and works are the state's: a Gauss-Seidel master reads them
    #: before it sets the shaft torque, and reading them alone spares
    #: evaluating every output twice per step
    live_outputs = ("wheel_speed", "vehicle_speed", "vehicle_speed_mph", "load_work",
                    "shaft_work")

    def make_model(self, params, p):
        return _models.DrivelineModel(params, w_V0=p["initial_wheel_speed"])

    def apply_inputs(self, m, u):
        m.set_inputs(T_S=u["shaft_torque"], dT_S=u["shaft_torque_rate"], brake=u["brake_torque"])

    def read_outputs(self, m, u):
        return m.outputs()

    def live_output(self, m, name, u):
        return m.state_outputs()[name]

    def live_values(self, m, names, u):
        return list(map(m.state_outputs().__getitem__, names))
