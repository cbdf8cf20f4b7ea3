"""pythonfmu base class of the four HM440 FMUs: registers the variables of
:mod:`.interfaces`, validates every input, follows the FMI call order, and
saves the whole internal state.  The wrappers in ``fmus/`` only say which
model to build and how inputs and outputs map onto it.

Bad input never raises out of a setter (pythonfmu turns an exception into
fmi2Fatal): the value is refused, an error naming the variable is logged,
the previous value is kept, and the next fmi2DoStep returns fmi2Discard.
"""
from __future__ import annotations

import copy
import math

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


_TYPES = {"Real": Real, "Integer": Integer, "Boolean": Boolean, "String": String}
_CAUS = {"input": Fmi2Causality.input, "output": Fmi2Causality.output,
         "parameter": Fmi2Causality.parameter}


class Hm440Slave(Fmi2Slave):
    """Subclasses set ``fmu_name`` and implement make_model, apply_inputs,
    read_outputs (and optionally commit_step)."""

    fmu_name = ""
    #: outputs see inputs set since the last step (declared dependencies);
    #: False: outputs are those of the end of the last step, with the inputs
    #: held over it, except those declared with dependencies, which
    #: :meth:`live_output` evaluates with the inputs given now
    feedthrough = True
    #: with feedthrough: outputs :meth:`live_output` gives without evaluating
    #: the others (e.g. the Controller's driver brake, a function of time)
    live_outputs: tuple = ()
    #: with feedthrough: a get of live outputs in the run phase evaluates the
    #: others too, with the inputs as they are then (:meth:`prefetch_outputs`),
    #: for a master that sets the remaining inputs to the values they have
    #: (the binary then serves the outputs without entering Python; a set
    #: that changes a value makes them stale as always)
    prefetch_with_live = False
    author = "HM440 FMU set"
    license = "see the project README"
    version = __version__
    #: the chapter-3 run each FMU is part of: 25 s at the thesis's 1 ms
    default_experiment = DefaultExperiment(start_time=0.0, stop_time=25.0, step_size=0.001)

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.description = self.__doc__.strip().splitlines()[0] if self.__doc__ else None
        table = interfaces.ALL[self.fmu_name]
        cls = type(self)
        if cls.__dict__.get("_vars_of") != self.fmu_name:
            # the interface's variables and input checks: the class's (the
            # same for every instance), so that an instance keeps few enough
            # attributes for Python's per-class shared attribute keys (at
            # most 30: beyond, each attribute and method look-up on it is a
            # dict look-up)
            cls._vars = {v.name: v for v in table}
            cls._checks = {v.name: interfaces.checker(v) for v in table
                           if v.causality in ("input", "parameter")}
            cls._vars_of = self.fmu_name
        self._u = {v.name: v.start for v in table if v.causality == "input"}
        self._p = {v.name: v.start for v in table if v.causality == "parameter"}
        self._bad = {}
        self._phase = "instantiated"
        self._model = None
        self._t = 0.0
        self._u_time = 0.0  # FMU time at which an input was last set
        self._u_dirty = True  # an input was set since the last step
        self._u_applied = False  # the model holds the inputs _u (apply_inputs since a change)
        self._h_last = None
        self._age_warned = False
        self._out = None
        self._live = set(self.live_outputs) if self.feedthrough else {
            v.name for v in table if v.causality == "output" and v.depends}
        for v in table:
            self._register(v)

    # -- variables ---------------------------------------------------------
    def _register(self, v):
        cls = _TYPES[v.type]
        kw = dict(causality=_CAUS[v.causality], description=v.description)
        if v.causality == "parameter":
            kw["variability"] = Fmi2Variability.fixed
            kw["initial"] = Fmi2Initial.exact
            kw["start"] = v.start
            getter = lambda n=v.name: self._p[n]
            setter = lambda x, n=v.name: self._set_param(n, x)
        elif v.causality == "input":
            kw["variability"] = (Fmi2Variability.continuous if v.type == "Real"
                                 else Fmi2Variability.discrete)
            kw["start"] = v.start
            getter = lambda n=v.name: self._u[n]
            setter = lambda x, n=v.name: self._set_input(n, x)
        else:
            kw["variability"] = (Fmi2Variability.continuous if v.type == "Real"
                                 else Fmi2Variability.discrete)
            kw["initial"] = Fmi2Initial.calculated
            getter = lambda n=v.name: self._output(n)
            setter = None
        self.register_variable(cls(v.name, getter=getter, setter=setter, **kw))

    def _valid(self, name, x):
        """(ok, value or message)."""
        v = self._vars[name]
        if v.type == "Boolean":
            return True, bool(x)
        kind, lo, hi = self._checks[name]
        if v.type == "String":
            x = str(x)
            if kind == "choice" and x not in lo:
                return False, f"{name}: must be one of {', '.join(map(repr, lo))}, got {x!r}"
            return True, x
        try:
            x = float(x) if v.type == "Real" else int(x)
        except (TypeError, ValueError):
            return False, f"{name}: not a number ({x!r})"
        if v.type == "Real" and not math.isfinite(x) and not (
                v.causality == "parameter" and x == v.start):
            # (a parameter whose default is infinite -- "never", "no limit" --
            # takes that value back)
            return False, f"{name}: must be finite, got {x!r}"
        if kind == "finite" or lo <= x <= hi:
            return True, x
        unit = f" {v.unit}" if v.unit and v.unit != "1" else ""
        if lo == 0.0 and x < 0.0:
            return False, f"{name}: must not be negative, got {x!r}{unit} (range [0, {hi:g}])"
        return False, f"{name}: must lie in [{lo:g}, {hi:g}]{unit}, got {x!r}"

    def _set_input(self, name, x):
        ok, val = self._valid(name, x)
        if not ok:
            self._bad[name] = val
            self.log(f"refused {val}; keeping {self._u[name]!r}", Fmi2Status.error)
            return
        self._bad.pop(name, None)
        self.store_input(name, val)

    def store_input(self, name, val):
        """Store a validated input value (see :meth:`store_inputs`)."""
        self.store_inputs((name,), (val,))

    def store_inputs(self, names, vals):
        """Store validated input values.  Outputs already evaluated at this
        point stay valid when every value is the one they were evaluated with
        (a master sets every input at every point; most do not change)."""
        u = self._u
        changed = False
        for n, x in zip(names, vals):
            if u[n] != x or type(u[n]) is not type(x):
                u[n] = x
                changed = True
        self._stored(changed)

    def store_changed(self, names, vals):
        """Inputs set by the binary's shared values in the run phase (see
        :mod:`hm440.fmu.bridge`): validated there, and ``names`` the ones
        whose value changed (the others were set to the value they had).
        The same effect as :meth:`store_inputs` without comparing again.
        ``names``, ``vals``: iterables of at least one input (one pass);
        :meth:`store_unchanged` when none changed."""
        self._u.update(zip(names, vals))
        self._stored(True)

    def store_stored(self):
        """Inputs set by the binary's shared values and stored into the
        inputs by it (see :mod:`hm440.fmu.bridge`), at least one changed."""
        self._stored(True)

    def store_unchanged(self):
        """Inputs set by the binary's shared values, none to a new value."""
        self._stored(False)

    def _stored(self, changed: bool):
        """Inputs were set now (``changed``: a value differs from before)."""
        self._u_time = self._t
        self._u_dirty = True
        if changed:
            self._u_applied = False
            if self.feedthrough or self._phase != "run":
                self._out = None

    def _set_param(self, name, x):
        if self._phase == "run":
            self._bad[name] = f"{name}: a fixed parameter cannot change after initialization"
            self.log(self._bad[name], Fmi2Status.error)
            return
        ok, val = self._valid(name, x)
        if not ok:
            self._bad[name] = val
            self.log(f"refused {val}; keeping {self._p[name]!r}", Fmi2Status.error)
            return
        self._bad.pop(name, None)
        self.store_param(name, val)

    def store_param(self, name, val):
        """Store a validated parameter value (before initialization ends)."""
        self._p[name] = val
        self._model = None
        self._out = None

    # -- model -------------------------------------------------------------
    def _ensure_model(self):
        if self._model is None:
            params = interfaces.params_from(self._p)
            self._model = self.make_model(params, self._p)
            self._out = None
            self._u_applied = False
        return self._model

    def _output(self, name):
        """An output's value.  Reading never changes the model's state, time
        or held inputs of a step already taken."""
        # (the explicitly live ones in initialization too: a master may read
        # them before it has set the inputs a decision needs)
        if name in self._live and (self._phase == "run" or (
                name in self.live_outputs and self._phase != "instantiated")):
            try:
                return _finite(name, self.live_output(self._ensure_model(), name, self._u),
                               self._t)
            except (ValueError, ArithmeticError) as e:
                self.log(f"cannot evaluate {name}: {e}", Fmi2Status.error)
                return math.nan
        if self._out is None:
            try:
                self._evaluate()
            except (ValueError, ArithmeticError) as e:
                self.log(f"cannot evaluate the outputs: {e}", Fmi2Status.error)
                return math.nan if self._vars[name].type == "Real" else 0
        return self._out[name]

    def output_values(self, names) -> list:
        """The values of the outputs ``names``, each as :meth:`_output` gives
        it: the live ones evaluated each, the others from one evaluation."""
        live = self._live
        vals = []
        out = None
        for n in names:
            if n in live:
                vals.append(self._output(n))
            elif out is None:
                vals.append(self._output(n))  # evaluates the outputs
                out = self._out
                if out is None:  # it failed: the rest one by one, as each reports
                    return vals + [self._output(m) for m in names[len(vals):]]
            else:
                vals.append(out[n])
        return vals

    def _evaluate(self):
        """The outputs evaluated into ``_out``; the model's error raised."""
        m = self._ensure_model()
        # inputs set since the last step apply from now; otherwise the
        # model's held inputs (and their ramps) over the step stand
        if self._phase != "run" or (self.feedthrough and self._u_dirty):
            self.apply_inputs(m, self._u)
            self._u_applied = True
        self._out = self._checked_outputs(m)

    def _checked_outputs(self, m) -> dict:
        """:meth:`read_outputs` with every value checked finite (ArithmeticError
        naming the first that is not)."""
        out = self.read_outputs(m, self._u)
        for n, x in out.items():
            _finite(n, x, self._t)
        return out

    def prefetch_outputs(self):
        """The outputs evaluated now, with the inputs as set (see
        ``prefetch_with_live``); nothing, and nothing logged, when they
        cannot be (a get evaluates them again and reports it)."""
        if self._out is not None or self._phase != "run":
            return
        try:
            self._evaluate()
        except (ValueError, ArithmeticError):
            self._out = None

    def live_values(self, names) -> list:
        """The live outputs ``names`` in the run phase, as :meth:`_output`
        gives each; an error raises (the caller then reads them one by one,
        each reporting)."""
        return self.live_output_list(self._ensure_model(), names, self._u)

    def step_outputs(self):
        """The outputs that depend on no input (no declared dependency): in
        an FMU without feedthrough every one not evaluated live, in one with
        feedthrough the live ones.  Their values do not change until the next
        step, whatever is set: :meth:`step_values` evaluates them at the end of
        a step."""
        outs = [v.name for v in self._vars.values() if v.causality == "output" and not v.depends]
        if self.feedthrough:
            return [n for n in outs if n in self._live]
        return [n for n in outs if n not in self._live]

    def step_values(self, names):
        """The values of the step outputs ``names`` (see :meth:`step_outputs`)
        at the end of a step, as a get would read them; None, and nothing
        logged, when the model cannot evaluate them (a get then reports it)."""
        m, u = self._model, self._u
        try:
            if self.feedthrough:  # the live ones
                vals = self.live_output_list(m, names, u)
            else:
                if self._out is None:  # with the held inputs (no feedthrough)
                    self._out = self._checked_outputs(m)
                vals = list(map(self._out.__getitem__, names))
            for n, x in zip(names, vals):
                _finite(n, x, self._t)
            return vals
        except (ValueError, ArithmeticError):
            return None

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

    def exit_initialization_mode(self):
        try:
            self.fmi_exit_initialization()
        except FmiError as e:
            self._bad["initialization"] = str(e)
            self.log(self._bad["initialization"], Fmi2Status.error)
        self._phase = "run"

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

    def do_step(self, current_time, step_size):
        if self._phase != "run":
            self.log(f"fmi2DoStep called before initialization was completed (state "
                     f"{self._phase}); call fmi2EnterInitializationMode and "
                     f"fmi2ExitInitializationMode first", Fmi2Status.error)
            return False
        if self._bad:
            for msg in self._bad.values():
                self.log(f"step refused: {msg}", Fmi2Status.error)
            return False
        try:
            self.fmi_step(current_time, step_size)
        except FmiError as e:
            self.log(str(e), Fmi2Status.error)
            return False
        return True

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

    # -- state ---------------------------------------------------------------
    def _get_fmu_state(self):
        m = self._model
        return copy.deepcopy({"u": self._u, "p": self._p, "bad": self._bad,
                              "phase": self._phase, "t": self._t, "u_time": self._u_time,
                              "h_last": self._h_last,
                              "model": None if m is None else m.get_state()})

    def _set_fmu_state(self, state):
        s = copy.deepcopy(state)
        self._u, self._p, self._bad = s["u"], s["p"], s["bad"]
        self._phase, self._t = s["phase"], s["t"]
        self._u_time, self._h_last = s["u_time"], s["h_last"]
        self._decision = None
        self._model = None
        self._out = None
        self._u_applied = False
        if s["model"] is not None:
            m = self._ensure_model()
            m.set_state(s["model"])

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

    def live_output_list(self, model, names, u) -> list:
        """:meth:`live_output` of each of ``names`` (an FMU may evaluate
        what they share once)."""
        return [self.live_output(model, n, u) for n in names]
