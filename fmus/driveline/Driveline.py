"""Driveline FMU: output shaft spring, vehicle inertia, road load (thesis 2.3)."""
import importlib

_RT = "hm440"  # the build replaces this with the FMU's private copy of the runtime
_slave = importlib.import_module(_RT + ".fmu.slave")
_models = importlib.import_module(_RT + ".models")


class Driveline(_slave.Hm440Slave):
    """HM440 driveline: shaft spring k, vehicle inertia m r^2, road load."""

    fmu_name = "Driveline"

    def make_model(self, params, p):
        return _models.DrivelineModel(params, T_S0=p["initial_shaft_torque"],
                                      w_V0=p["initial_wheel_speed"],
                                      angle_coupling=p["angle_coupling"])

    def apply_inputs(self, m, u):
        m.set_inputs(w_o=u["output_speed"], theta_o=u["output_angle"])

    def read_outputs(self, m, u):
        return m.outputs()
