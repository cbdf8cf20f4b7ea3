"""Controller FMU: throttle schedule, shift schedule, open-loop pressure
profiles (chapter 3), the sliding-mode 1-2 shift (chapter 4), every
upshift closed loop, and the driver of a drive cycle."""
import importlib
from types import MappingProxyType

_RT = "hm440"  # the build replaces this with the FMU's private copy of the runtime
_slave = importlib.import_module(_RT + ".fmu.slave")
_schedule = importlib.import_module(_RT + ".control.schedule")
_sliding = importlib.import_module(_RT + ".control.sliding_mode")
_upshift = importlib.import_module(_RT + ".control.upshift_sequence")
_driver = importlib.import_module(_RT + ".control.driver")
_cycles = importlib.import_module(_RT + ".cycles")
ELEMENTS = importlib.import_module(_RT + ".physics.elements").ELEMENTS
_P_KEYS = tuple(f"p_{n}" for n in ELEMENTS)
_OPTIONAL = ("torque_request", "T_SD", "dw_tD", "eps1", "eps2", "brake_torque", "t1", "phi",
             "Delta", "target_speed_mph")
#: the outputs a decision may leave out, at their default
_DEFAULTS = {**dict.fromkeys(_OPTIONAL, 0.0), "torque_request_active": False}


class Controller(_slave.Hm440Slave):
    """HM440 shift controller: driver throttle and brake, up- and downshifts, clutch pressures."""

    fmu_name = "Controller"
    #: the driver's service brake is a function of time: read without a
    #: decision (a Gauss-Seidel master reads it before it sets the measurements)
    live_outputs = ("brake_torque",)

    def make_model(self, params, p):
        if p["control_mode"] == 1:
            return _sliding.ClosedLoop12Controller(params)
        if p["control_mode"] == 2:
            return _upshift.ClosedLoopUpshifts(params)
        if p["control_mode"] == 3:
            _, t, v = _cycles.load(p["drive_cycle"])  # (a CycleError names the file and line)
            return _driver.DriveCycleController(params, t, v, gear=p["initial_gear"])
        if p["control_mode"] != 0:
            raise ValueError(f"control_mode must be 0, 1, 2 or 3, got {p['control_mode']}")
        return _schedule.OpenLoopController(params, gear=p["initial_gear"])

    def apply_inputs(self, m, u):
        pass  # a sampled controller: it reads its inputs when it decides

    def initialize_model(self, m):
        self._decision = None

    def read_outputs(self, m, u):
        # decide when read, with the measurements' age (0 when the master set
        # them at this communication point, one step in a Jacobi master); the
        # step commits the decision the master delivered: in a run the first
        # read at this point (a master that reads again after it has set the
        # inputs -- Ecos, whose observers read after its transfer -- has
        # delivered the first already: it transfers what it read after the
        # step); in initialization the last, the inputs' values settle there
        # (the measurements as a read-only view: a decision keeps none of them)
        decision = m.decide(self._t, MappingProxyType(u), self._input_age())
        if getattr(self, "_decision", None) is None or self._phase != "run":
            self._decision = decision
        cmd = decision[0]
        out = dict(_DEFAULTS)
        out.update(cmd)  # (the keys the contract has not are never read)
        out.update(zip(_P_KEYS, map(cmd["pressures"].__getitem__, ELEMENTS)))
        return out

    def live_output(self, m, name, u):
        # the open-loop driver's (the drive cycle's: its last decision's); none in the closed loop
        brake = getattr(m, "brake", None)
        return brake(self._t) if brake is not None else 0.0

    def commit_step(self, m, t, h):
        if getattr(self, "_decision", None) is None:  # not read at this point: decide now
            self._decision = m.decide(self._t, MappingProxyType(self._u), self._input_age())
        m.commit(self._decision[1])
        for msg in m.warnings(self._decision[1]):
            self.log(msg, _slave.Fmi2Status.warning)
        for msg in m.notes(self._decision[1]):
            self.log(msg, _slave.Fmi2Status.ok)
        self._decision = None
