"""Controller FMU: throttle schedule, shift schedule, open-loop pressure profiles."""
import importlib

_RT = "hm440"  # the build replaces this with the FMU's private copy of the runtime
_slave = importlib.import_module(_RT + ".fmu.slave")
_schedule = importlib.import_module(_RT + ".control.schedule")
ELEMENTS = ("C1", "C2", "C3", "C4", "B12", "BR", "LU")


class Controller(_slave.Hm440Slave):
    """HM440 shift controller: driver throttle, 1-2-3-4 upshifts, clutch pressures."""

    fmu_name = "Controller"

    def make_model(self, params, p):
        if p["control_mode"] != 0:
            raise ValueError("control_mode 1 (closed-loop 1-2) is not implemented yet")
        return _schedule.OpenLoopController(params, gear=p["initial_gear"])

    def apply_inputs(self, m, u):
        pass  # a sampled controller: it reads its inputs when it decides

    def initialize_model(self, m):
        pass

    def _decide(self, m, u, commit):
        meas = dict(u)
        f = m.step if commit else m.peek
        return f(self._t, meas)

    def read_outputs(self, m, u):
        cmd = self._decide(m, u, commit=False)
        out = {"throttle": cmd["throttle"], "shift_phase": cmd["shift_phase"],
               "gear_command": cmd["gear_command"], "torque_request": 0.0,
               "torque_request_active": False, "T_SD": 0.0, "dw_tD": 0.0, "eps1": 0.0,
               "eps2": 0.0}
        out.update({f"p_{n}": cmd["pressures"][n] for n in ELEMENTS})
        return out

    def commit_step(self, m, t, h):
        self._decide(m, self._u, commit=True)
