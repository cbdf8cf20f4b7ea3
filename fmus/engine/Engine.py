"""Engine FMU: 3.8 L mean-value engine; throttle -> torque."""
import importlib

_RT = "hm440"  # the build replaces this with the FMU's private copy of the runtime
_slave = importlib.import_module(_RT + ".fmu.slave")
_models = importlib.import_module(_RT + ".models")


class Engine(_slave.Hm440Slave):
    """HM440 engine: 3.8 L V6 mean-value model, throttle and speed in, torque out."""

    fmu_name = "Engine"
    #: the limits depend on the engine speed but not on the torque request: a
    #: Gauss-Seidel master reads them for the Controller before it sets the
    #: request, and reading them alone spares a second evaluation of every
    #: output after the request is set
    live_outputs = ("torque_max", "torque_min")

    def make_model(self, params, p):
        return _models.EngineModel(params, speed0=p["initial_engine_speed"],
                                   throttle0=p["initial_throttle"])

    def apply_inputs(self, m, u):
        m.set_inputs(speed=u["engine_speed"], acc=u["engine_acceleration"],
                     throttle=u["throttle"],
                     spark=u["spark_advance"], afr=u["air_fuel_ratio"],
                     torque_request=u["torque_request"], start=u["start"],
                     request_active=u["torque_request_active"])

    def read_outputs(self, m, u):
        return m.outputs()

    def live_output(self, m, name, u):
        lo, hi = m.limits_at(u["engine_speed"], u["spark_advance"], u["air_fuel_ratio"],
                             u["start"])
        return hi if name == "torque_max" else lo

    def live_values(self, m, names, u):
        lo, hi = m.limits_at(u["engine_speed"], u["spark_advance"], u["air_fuel_ratio"],
                             u["start"])
        return [hi if n == "torque_max" else lo for n in names]
