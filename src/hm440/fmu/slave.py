"""Base class of the HM440 Python FMUs: the variables of :mod:`.interfaces`,
input and parameter validation, output evaluation, the step and the whole
internal state.  The wrappers in ``fmus/`` only say which model to build and
how inputs and outputs map onto it; :mod:`.bridge` turns FMI calls into calls
of the methods below.

Outputs.  An output is evaluated by the model when it is read: all of them
at once, once per communication point and set of input values (a read after
an input changed evaluates them again; a set of the values an input already
has changes nothing).  ``live_outputs`` are evaluated each on its own, with
the inputs as they are at the read (an FMU without feedthrough: those with
declared dependencies).  A value that is not finite is never returned as
valid: the read is an error naming it.
"""
from __future__ import annotations

import copy
import math
import sys

from pythonfmu import Boolean, Fmi2Causality, Fmi2Slave, Fmi2Variability, Integer, Real, String
from pythonfmu.default_experiment import DefaultExperiment
from pythonfmu.enums import Fmi2Initial, Fmi2Status

from .. import __version__
from . import interfaces

#: s, the longest communication step fmi2DoStep takes: the plant FMUs
#: integrate it in internal steps of at most 1 ms, so that a step returns
#: within bounded time (about a millisecond of CPU per internal step here)
MAX_COMMUNICATION_STEP = 1.0


def _finite(name, x, t):
    """``x``, or ArithmeticError naming the output when it is not finite
    (an input or parameter far outside this model's scale overflowed it)."""
    if x != x or x in (math.inf, -math.inf):
        raise ArithmeticError(f"{name} = {x!r} at t = {t!r} s is not finite (an input or "
                              "parameter beyond this model's scale?)")
    return x


class FmiError(Exception):
    """A refused FMI call: the message names the cause; status 3 = fmi2Error,
    2 = fmi2Discard."""

    def __init__(self, msg, status=3, model_failed=False):
        super().__init__(msg)
        self.status = status
        #: the model could not take the step (it kept its last good state);
        #: False: the call's arguments were refused and nothing changed
        self.model_failed = model_failed


class OutputError(Exception):
    """An output the model cannot evaluate: ``name`` and the reason."""

    def __init__(self, name, msg):
        super().__init__(msg)
        self.name = name


_TYPES = {"Real": Real, "Integer": Integer, "Boolean": Boolean, "String": String}
_CAUS = {"input": Fmi2Causality.input, "output": Fmi2Causality.output,
         "parameter": Fmi2Causality.parameter}


class Hm440Slave(Fmi2Slave):
    """Subclasses set ``fmu_name`` and implement make_model, apply_inputs,
    read_outputs, live_output (and optionally commit_step)."""

    fmu_name = ""
    #: outputs see inputs set since the last step (declared dependencies);
    #: False: outputs are those of the end of the last step, with the inputs
    #: held over it, except those declared with dependencies, which
    #: :meth:`live_output` evaluates with the inputs given now
    feedthrough = True
    #: with feedthrough: outputs :meth:`live_output` gives without evaluating
    #: the others (e.g. the Controller's driver brake, a function of time)
    live_outputs: tuple = ()
    author = "HM440 FMU set"
    license = "see the project README"
    version = __version__
    #: the chapter-3 run each FMU is part of: 25 s at 1 ms
    default_experiment = DefaultExperiment(start_time=0.0, stop_time=25.0, step_size=0.001)

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.description = self.__doc__.strip().splitlines()[0] if self.__doc__ else None
        table = interfaces.ALL[self.fmu_name]
        self._vars = {v.name: v for v in table}
        #: each input's and parameter's validation rule as a function of the value
        self._validators = {v.name: interfaces.validator(v) for v in table
                            if v.causality in ("input", "parameter")}
        self._u = {v.name: v.start for v in table if v.causality == "input"}
        self._p = {v.name: v.start for v in table if v.causality == "parameter"}
        self._phase = "instantiated"
        self._model = None
        self._t = 0.0
        self._u_time = 0.0  # FMU time at which an input was last set
        self._u_dirty = True  # an input was set since the last step
        self._u_applied = False  # the model holds the inputs _u (apply_inputs since a change)
        self._h_last = None
        self._age_warned = False
        self._out = None  # the outputs evaluated at this point with these inputs
        self._live = set(self.live_outputs) if self.feedthrough else {
            v.name for v in table if v.causality == "output" and v.depends}
        self._live_init = self._live & set(self.live_outputs)
        for v in table:
            self._register(v)

    # -- variables ---------------------------------------------------------
    def _register(self, v):
        """The variable for pythonfmu: its build reads the getters for the
        model description, its own (Windows) binary reads and writes through
        them; our binary goes through :mod:`.bridge`."""
        kw = dict(causality=_CAUS[v.causality], description=v.description)
        if v.causality == "parameter":
            kw.update(variability=Fmi2Variability.fixed, initial=Fmi2Initial.exact, start=v.start)
        elif v.causality == "input":
            kw.update(start=v.start, variability=Fmi2Variability.continuous
                      if v.type == "Real" else Fmi2Variability.discrete)
        else:
            kw.update(initial=Fmi2Initial.calculated, variability=Fmi2Variability.continuous
                      if v.type == "Real" else Fmi2Variability.discrete)
        setter = None if v.causality == "output" else (lambda x, n=v.name: self._set_one(n, x))
        self.register_variable(_TYPES[v.type](v.name, getter=lambda n=v.name: self.values([n])[0],
                                              setter=setter, **kw))

    def causality(self, name) -> str:
        return self._vars[name].causality

    def valid_range(self, name):
        """(lo, hi): every number x with lo <= x <= hi is a valid value of the
        Real or Integer input or parameter ``name`` (finite bounds: NaN and
        infinities are outside); None for other types."""
        v = self._vars[name]
        if v.type not in ("Real", "Integer"):
            return None
        kind, lo, hi = interfaces.checker(v)
        big = sys.float_info.max
        return (max(lo, -big), min(hi, big)) if kind == "range" else (-big, big)

    def validator(self, name):
        """check(x) -> (True, x as its type) or (False, the reason): the
        validation of the input or parameter ``name``."""
        return self._validators[name]

    def set_inputs(self, names, vals):
        """Store validated input values.  The outputs evaluated at this point
        stay when every value is the one they were evaluated with."""
        u = self._u
        changed = False
        for n, x in zip(names, vals):
            if u[n] != x or type(u[n]) is not type(x):
                u[n] = x
                changed = True
        self._u_time = self._t
        self._u_dirty = True
        if changed:
            self._u_applied = False
            if self.feedthrough or self._phase != "run":
                self._out = None

    def set_parameter(self, name, val):
        """Store a validated parameter value (before initialization ends)."""
        self._p[name] = val
        self._model = None
        self._out = None

    def values(self, names) -> list:
        """The values of the variables ``names``: inputs and parameters as
        stored, the live outputs asked for from one :meth:`live_values`, the
        other outputs from one evaluation.  :class:`OutputError` names the
        first output the model cannot evaluate or that is not finite."""
        u, p, live_now = self._u, self._p, self._live_now()
        got = self._live_values([n for n in names if n in live_now]) \
            if not live_now.isdisjoint(names) else {}
        out, res = self._out, []
        for n in names:
            if n in got:
                res.append(got[n])
            elif n in u:
                res.append(u[n])
            elif n in p:
                res.append(p[n])
            else:
                if out is None:
                    out = self._evaluated_for(n)
                res.append(out[n])
        return res

    def evaluated(self, names) -> list:
        """The values of the outputs ``names``, none of them live, from one
        evaluation (:meth:`values` for outputs only)."""
        out = self._out if self._out is not None else self._evaluated_for(names[0])
        return list(map(out.__getitem__, names))

    def _evaluated_for(self, name) -> dict:
        """The outputs evaluated now; :class:`OutputError` naming ``name``, the
        output asked for, when the model cannot evaluate them."""
        try:
            self._evaluate()
        except (ValueError, ArithmeticError) as e:
            raise OutputError(name, f"cannot evaluate the outputs: {e}") from None
        return self._out

    def _live_values(self, live) -> dict:
        """{name: value} of the live outputs ``live``, each checked finite."""
        try:
            got = dict(zip(live, self.live_values(self._ensure_model(), live, self._u)))
            for n, x in got.items():
                _finite(n, x, self._t)
        except (ValueError, ArithmeticError) as e:
            raise OutputError(live[0], f"cannot evaluate {live[0]}: {e}") from None
        return got

    # -- model -------------------------------------------------------------
    def _ensure_model(self):
        if self._model is None:
            params = interfaces.params_from(self._p)
            self._model = self.make_model(params, self._p)
            self._out = None
            self._u_applied = False
        return self._model

    def live_in_some_phase(self) -> set:
        """The outputs that may be evaluated live (each on its own, with the
        inputs as they are at the read): never served from a cache."""
        return self._live | self._live_init

    def _live_now(self):
        """The outputs evaluated live in this phase (the explicitly live ones
        in initialization too: a master may read them before it has set the
        inputs a decision needs)."""
        if self._phase == "run":
            return self._live
        return self._live_init if self._phase != "instantiated" else frozenset()

    def _evaluate(self):
        """The outputs evaluated into ``_out``, each checked finite."""
        m = self._ensure_model()
        # inputs set since the last step apply from now; otherwise the
        # model's held inputs (and their ramps) over the step stand
        if self._phase != "run" or (self.feedthrough and self._u_dirty):
            self.apply_inputs(m, self._u)
            self._u_applied = True
        out = self.read_outputs(m, self._u)
        # (every float finite; ints and truth values always are)
        bad = [n for n, x in out.items() if isinstance(x, float) and not math.isfinite(x)]
        if bad:
            _finite(bad[0], out[bad[0]], self._t)
        self._out = out

    # -- FMI calls ---------------------------------------------------------
    def _input_age(self) -> float:
        """How old the inputs are: 0 when set at this communication point,
        one step when set before the last fmi2DoStep (a Jacobi master reads
        outputs before it sets the inputs of the same point).  Inputs older
        than 2.5 steps are not being updated (an FMU run alone on its start
        values, or inputs left unconnected: legal FMI use): no prediction
        over such a span, said once as information (status OK, shown with
        debug logging on)."""
        age = max(self._t - self._u_time, 0.0)
        if self._h_last and age > 2.5 * self._h_last:
            if not self._age_warned:
                self.log(f"inputs not set for {age:.6g} s: taken as current (no prediction "
                         "over their age)", Fmi2Status.ok)
                self._age_warned = True
            return 0.0
        return age

    def setup_experiment(self, start_time, stop_time=None, tolerance=None):
        self._t = float(start_time)
        self._u_time = self._t

    def enter_initialization_mode(self):
        self._phase = "init"

    def fmi_exit_initialization(self):
        """Build the model from the parameters (each checked against its
        range) and initialize it; FmiError naming what is wrong.  On failure
        the FMU stays in initialization mode (parameters may be corrected)."""
        try:
            m = self._ensure_model()
            if hasattr(m, "t"):
                m.t = self._t  # the model's clock is the FMU's (messages name FMU times)
            self.apply_inputs(m, self._u)
            self._u_applied = True
            self.initialize_model(m)
            self._out = None
        except (ValueError, ArithmeticError, KeyError) as e:
            self._model = None
            raise FmiError(f"initialization failed: {e}") from None
        self._phase = "run"

    def fmi_step(self, current_time, step_size):
        """One communication step; FmiError (the model keeps its last good
        state) for a bad step size, a time that is not the FMU's, or a step
        the model cannot take (non-finite or out-of-bounds state)."""
        h = float(step_size)
        if not 0.0 < h < math.inf:  # (NaN fails too)
            raise FmiError(f"communication step size must be positive and finite, got {h!r}")
        if h > MAX_COMMUNICATION_STEP:
            raise FmiError(f"communication step size {h!r} s is above the "
                           f"{MAX_COMMUNICATION_STEP:g} s this FMU takes in one fmi2DoStep "
                           "(take several steps)")
        t = float(current_time)
        if abs(t - self._t) > 1e-9 * max(1.0, abs(t)):
            raise FmiError(f"fmi2DoStep at t = {t!r} but the FMU is at t = {self._t!r} "
                           "(use fmi2SetFMUstate to go back)")
        m = self._ensure_model()
        try:
            if not self._u_applied:  # (applied already when the outputs were read)
                self.apply_inputs(m, self._u)
                self._u_applied = True
            self.commit_step(m, t, h)
        except (ValueError, ArithmeticError, RuntimeError, KeyError) as e:
            raise FmiError(f"step from t = {t!r} failed: {e}; the FMU keeps its state at "
                           f"t = {t!r} (fmi2SetFMUstate or fmi2Reset to go on)",
                           model_failed=True) from None
        self._t = t + h
        self._h_last = h
        self._u_dirty = False
        self._out = None

    # -- pythonfmu's own binary (the Windows build) calls these ------------------
    def exit_initialization_mode(self):
        try:
            self.fmi_exit_initialization()
        except FmiError as e:
            self.log(str(e), Fmi2Status.error)

    def do_step(self, current_time, step_size) -> bool:
        try:
            self.fmi_step(current_time, step_size)
        except FmiError as e:
            self.log(str(e), Fmi2Status.error)
            return False
        return True

    def _set_one(self, name, x):
        """pythonfmu's setter of ``name``: the value validated, stored or
        refused with an error message (the previous value kept)."""
        ok, val = self._validators[name](x)
        if not ok:
            self.log(f"refused {val}", Fmi2Status.error)
        elif self._vars[name].causality == "parameter":
            self.set_parameter(name, val)
        else:
            self.set_inputs([name], [val])

    # -- state ---------------------------------------------------------------
    def get_fmu_state(self) -> dict:
        """Everything a restore needs, as plain data (JSON-serializable)."""
        m = self._model
        return copy.deepcopy({"u": self._u, "p": self._p, "phase": self._phase, "t": self._t,
                              "u_time": self._u_time, "h_last": self._h_last,
                              "model": None if m is None else m.get_state()})

    def set_fmu_state(self, state: dict):
        s = copy.deepcopy(state)
        self._u, self._p = s["u"], s["p"]
        self._phase, self._t = s["phase"], s["t"]
        self._u_time, self._h_last = s["u_time"], s["h_last"]
        self._model = None
        self._out = None
        self._u_applied = False
        if s["model"] is not None:
            self._ensure_model().set_state(s["model"])

    _get_fmu_state, _set_fmu_state = get_fmu_state, set_fmu_state  # (pythonfmu's names)

    # -- hooks -----------------------------------------------------------------
    def make_model(self, params, p):
        raise NotImplementedError

    def apply_inputs(self, model, u):
        raise NotImplementedError

    def initialize_model(self, model):
        model.initialize()

    def read_outputs(self, model, u):
        raise NotImplementedError

    def commit_step(self, model, t, h):
        model.advance(h)

    def live_output(self, model, name, u):
        raise NotImplementedError

    def live_values(self, model, names, u) -> list:
        """The live outputs ``names`` with the inputs ``u`` (a wrapper whose
        live outputs share work evaluates it once here)."""
        return [self.live_output(model, n, u) for n in names]
