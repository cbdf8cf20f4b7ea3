"""The Python half of the HM440 Python FMUs' binary (``fmu/c/``).

The contract between the binary and this module is the whole of what
follows; neither side reads the other's data.

* The binary imports this module from the FMU's private runtime and calls
  :func:`instantiate` ``(model, instance_name, guid, resource_uri,
  own_resources, visible, logging_on)``.
* Every later fmi2 call is one call of the :class:`Instance` method of the
  same name, with plain arguments:

  ======================================  ====================================
  ``setup_experiment(start, stop, tol)``  ``stop``, ``tol``: float or None
  ``enter_initialization_mode()``         ``exit_initialization_mode()``
  ``do_step(t, h)``                       ``terminate()``, ``reset()``
  ``set_debug_logging(on)``               ``free()``
  ``get(kind, vrs)``                      result: list of values
  ``set(kind, vrs, values)``
  ``get_state(sid)``                      result: the state's id (sid 0: new)
  ``set_state(sid)``, ``free_state(sid)``
  ``serialize(sid)``                      result: bytes
  ``deserialize(blob)``                   result: a new state's id
  ======================================  ====================================

  ``kind`` is "Real", "Integer", "Boolean" or "String"; ``vrs`` a list of
  value references; ``values`` a list of float, int, bool or str.
* Each returns ``(status, result, messages)``: the fmi2Status as an int, the
  result above (None where there is none) and the messages to log, in
  order, as ``(status, category, text)``.  Nothing raises out of a call; a
  refused call changes nothing.
* The binary's own share, so that a step costs a few calls, not one per
  fmi2 call: ``layout()`` (a plain method, once per instance) gives
  ``[(vr, kind, role, lo, hi)]``: ``kind`` 0-3 for Real, Integer, Boolean,
  String; ``role`` 0 for an input any value ``lo <= x <= hi`` of which is
  valid, 1 for an output never evaluated live (not a String), 2 for
  anything else.  A set of inputs only, each inside its bounds, while
  ``settable`` (an attribute, true when the state allows a set) is kept by
  the binary and handed over with its next call of any other method, as
  ``with_inputs(vrs, values, method, args)``; any other set goes to
  ``set``.  ``outputs(kind, vrs)`` gives the values of the outputs of role
  1 in ``layout()``'s order (evaluated as ``get`` would) and those of
  ``vrs`` (the others a get asks for) as ``get`` gives them; the binary
  serves the first until its next set or call of a method other than
  ``get`` (nothing else can change the model).

FMI semantics live here: the co-simulation state machine of FMI 2.0
(section 4.2.4), value references and types, all-or-nothing sets, the
fixed-parameter rule, the FMU state and its serialization.  The model side
(validation, evaluation, stepping) is :class:`hm440.fmu.slave.Hm440Slave`.
"""
from __future__ import annotations

import math
import traceback

from . import fmu_state
from .loading import Refused as _Refused
from .loading import guid_of, resources_path, slave_class
from .slave import FmiError, OutputError

OK, WARNING, DISCARD, ERROR, FATAL = 0, 1, 2, 3, 4
_STATUS_NAMES = ("OK", "Warning", "Discard", "Error", "Fatal")

# FMI 2.0 co-simulation states and the calls each allows (section 4.2.4,
# table of allowed function calls; stepFailed/stepCanceled do not occur:
# a failed step ends in "error", steps are synchronous).  The native FMUs'
# table is generated from this one.
_ALL = {"instantiated", "initializationMode", "stepComplete", "terminated", "error"}
ALLOWED = {
    "setup_experiment": {"instantiated"},
    "enter_initialization_mode": {"instantiated"},
    "exit_initialization_mode": {"initializationMode"},
    "do_step": {"stepComplete"},
    "terminate": {"stepComplete", "error"},
    "get": {"initializationMode", "stepComplete", "terminated", "error"},
    "set": {"instantiated", "initializationMode", "stepComplete"},
    "get_state": _ALL,
    "set_state": _ALL,
    "serialize": _ALL,
    "deserialize": _ALL,
    "free_state": _ALL,
    "reset": _ALL,
    "set_debug_logging": _ALL,
}
_FMI_NAMES = {
    "setup_experiment": "fmi2SetupExperiment", "do_step": "fmi2DoStep",
    "enter_initialization_mode": "fmi2EnterInitializationMode",
    "exit_initialization_mode": "fmi2ExitInitializationMode", "terminate": "fmi2Terminate",
    "get": "fmi2Get", "set": "fmi2Set",
}
_CONVERT = {"Real": float, "Integer": int, "Boolean": bool, "String": str}
_KINDS = tuple(_CONVERT)  # (the binary's K_REAL, K_INTEGER, K_BOOLEAN, K_STRING)


def instantiate(model, instance_name, guid, uri, own_resources, visible, logging_on):
    """(status, Instance or None, messages)."""
    try:
        resources = resources_path(uri, own_resources)
        expected = guid_of(resources)
        if expected is not None and guid != expected:
            return ERROR, None, [(ERROR, "logStatusError", f"fmi2Instantiate: GUID {guid!r} "
                                  f"is not this FMU's ({expected!r})")]
        cls = slave_class(resources, model)
        inst = Instance(cls, instance_name, resources, bool(visible), bool(logging_on))
        return OK, inst, inst._drain()
    except BaseException as e:  # noqa: BLE001 - nothing may raise into the host
        return ERROR, None, [(ERROR, "logStatusError", f"fmi2Instantiate: {type(e).__name__}: "
                              f"{e}\n{traceback.format_exc()}")]


class Instance:
    """One FMU instance as the binary sees it (see the module docstring)."""

    def __init__(self, cls, instance_name, resources, visible, logging_on):
        self.cls = cls
        self.instance_name = instance_name
        self.resources = resources
        self.visible = visible
        self.logging_on = logging_on
        self.state = "instantiated"
        self._msgs = []
        self._states = {}
        self._next_id = 1
        self.slave = self._new_slave()
        self.guid = guid_of(self.resources) or ""
        #: a set is allowed in this state (the binary reads it after each call)
        self.settable = True

    def _new_slave(self):
        s = self.cls(instance_name=self.instance_name, resources=self.resources,
                     visible=self.visible)
        #: value reference -> (type, name, causality)
        self.vars = {vr: (type(v).__name__, v.name, v.causality.name) for vr, v in s.vars.items()}
        #: type -> {value reference: (name, causality, its validation or
        #: None)}: the variables a call of that type may name
        self.refs = {kind: {} for kind in _CONVERT}
        #: [(value reference, name, type)] of the outputs never evaluated
        #: live, in layout() order: those outputs() gives
        live = s.live_in_some_phase()
        self.outs = [(vr, v[1], v[0]) for vr, v in sorted(self.vars.items())
                     if v[2] == "output" and v[1] not in live and v[0] != "String"]
        self._out_names = [n for _, n, _ in self.outs]
        for vr, (kind, name, caus) in self.vars.items():
            check = s.validator(name) if caus != "output" else None
            self.refs[kind][vr] = (name, caus, check)
        return s

    # -- plumbing -----------------------------------------------------------
    def _log(self, status, msg):
        self._msgs.append((status, f"logStatus{_STATUS_NAMES[status]}", msg))

    def _drain(self):
        """The messages of this call: ours and the slave's (those with status
        OK only when debug logging is on)."""
        queue = self.slave.log_queue
        if not queue and not self._msgs:
            return []
        for m in queue:
            st = int(m.status)
            if st != OK or self.logging_on:
                self._msgs.append((st, m.category or "logAll", str(m.msg)))
        queue.clear()
        out, self._msgs = self._msgs, []
        return out

    def _run(self, what, fn, *args):
        """One FMI call: the state machine checked, ``fn`` run, its result
        returned as (status, result, messages); a warning among the
        messages makes an OK status a warning."""
        result, status = None, OK
        try:
            if self.state not in ALLOWED[what]:
                raise _Refused(f"{_FMI_NAMES.get(what, what)} is not allowed in state "
                               f"{self.state} (FMI 2.0, section 4.2.4)")
            result = fn(*args)
        except (_Refused, FmiError) as e:
            status = e.status
            self._log(status, str(e))
            if isinstance(e, FmiError) and e.model_failed:
                self.state = "error"  # FMI 2.0: then only fmi2SetFMUstate or fmi2Reset
        except BaseException as e:  # noqa: BLE001 - a bug must not kill the host
            status = ERROR
            self._log(ERROR, f"internal error in {what}: {type(e).__name__}: {e}\n"
                             f"{traceback.format_exc()}")
        msgs = self._drain()
        self.settable = self.state in ALLOWED["set"]
        if msgs and status == OK and any(st == WARNING for st, _, _ in msgs):
            status = WARNING
        return status, (result if status <= WARNING else None), msgs

    # -- lifecycle ------------------------------------------------------------
    def setup_experiment(self, start, stop, tolerance):
        def f():
            if not math.isfinite(start):
                raise _Refused(f"fmi2SetupExperiment: startTime must be finite, got {start!r}")
            self.slave.setup_experiment(start, stop, tolerance)
        return self._run("setup_experiment", f)

    def enter_initialization_mode(self):
        def f():
            self.slave.enter_initialization_mode()
            self.state = "initializationMode"
        return self._run("enter_initialization_mode", f)

    def exit_initialization_mode(self):
        def f():
            self.slave.fmi_exit_initialization()
            self.state = "stepComplete"
        return self._run("exit_initialization_mode", f)

    def do_step(self, t, h):
        return self._run("do_step", self.slave.fmi_step, t, h)

    def terminate(self):
        def f():
            self.slave.terminate()
            self.state = "terminated"
        return self._run("terminate", f)

    def reset(self):
        def f():
            self.slave = self._new_slave()
            self.state = "instantiated"
        return self._run("reset", f)

    def set_debug_logging(self, on):
        def f():
            self.logging_on = bool(on)
        return self._run("set_debug_logging", f)

    def free(self):
        self._states.clear()
        self.slave = None
        return OK, None, []

    # -- values -----------------------------------------------------------------
    def _lookup(self, kind, vrs):
        """[(name, causality, validation)] of the value references
        (each known and of the type asked for)."""
        table = self.refs[kind]
        try:
            return [table[vr] for vr in vrs]
        except (KeyError, TypeError):
            for vr in vrs:
                v = self.vars.get(vr)
                if v is None:
                    raise _Refused(f"fmi2Get/Set{kind}: unknown value reference {vr}") from None
                if v[0] != kind:
                    raise _Refused(f"fmi2Get/Set{kind}: value reference {vr} ({v[1]}) is a "
                                   f"{v[0]}") from None
            raise

    def get(self, kind, vrs):
        return self._run("get", self._get, kind, vrs)

    def _get(self, kind, vrs):
        vals = self._values(kind, self.slave.values, [v[0] for v in self._lookup(kind, vrs)])
        # (Real values are floats already: checked finite where they are outputs)
        return vals if kind == "Real" else list(map(_CONVERT[kind], vals))

    def _values(self, kind, values, names):
        try:
            return values(names)
        except OutputError as e:
            self._log(ERROR, str(e))
            raise _Refused(f"fmi2Get{kind}: {e.name} not finite (the model could not "
                           "evaluate it; see the messages above)") from None

    def layout(self):
        """[(vr, kind, role, lo, hi)] of every variable (the module docstring)."""
        out, cached = [], {vr for vr, _, _ in self.outs}
        for vr, (kind, name, caus) in sorted(self.vars.items()):
            role, lo, hi = (1 if vr in cached else 2), 0.0, 0.0
            if caus == "input" and kind != "String":
                role = 0
                if kind != "Boolean":  # (a Boolean input takes any value)
                    lo, hi = self.slave.valid_range(name)
            out.append((vr, _KINDS.index(kind), role, float(lo), float(hi)))
        return out

    def set_inputs(self, vrs, values):
        """Inputs the binary took on its fast path: each known, an input and
        inside its valid range (the module docstring)."""
        return self._run("set", lambda: self.slave.set_inputs(
            [self.vars[vr][1] for vr in vrs], values))

    def with_inputs(self, vrs, values, method, args):
        """set_inputs(vrs, values), then, unless that was refused, the
        method ``method`` with ``args``: one call of the binary for both."""
        status, _, msgs = self.set_inputs(vrs, values)
        if status > WARNING:
            return status, None, msgs
        st, result, more = getattr(self, method)(*args)
        return max(status, st), result, msgs + more

    def outputs(self, kind, vrs):
        """[the values of the outputs of role 1 in layout(), the values of
        ``vrs`` as get gives them], for an fmi2Get<kind>."""
        return self._run("get", self._outputs, kind, vrs)

    def _outputs(self, kind, vrs):
        # (the binary takes each value as its type: a float's, an int's or a truth value)
        return [self._values(kind, self.slave.evaluated, self._out_names),
                self._get(kind, vrs) if vrs else []]

    def set(self, kind, vrs, values):
        return self._run("set", self._set, kind, vrs, values)

    def _set(self, kind, vrs, values):
        """All or nothing: every value checked before any is stored."""
        found = self._lookup(kind, vrs)
        if len(values) != len(found):
            raise _Refused(f"fmi2Set{kind}: {len(found)} value references, {len(values)} values")
        fixed = self.state not in ("instantiated", "initializationMode")
        names, vals, params = [], [], []
        for (name, caus, check), x in zip(found, values):
            if check is None:
                raise _Refused(f"fmi2Set{kind}: {name} is an output; it cannot be set")
            if caus == "parameter" and fixed:
                raise _Refused(f"fmi2Set{kind}: {name} is a fixed parameter; set it before "
                               "fmi2ExitInitializationMode (or after fmi2Reset). Nothing "
                               "was changed")
            ok, val = check(x)
            if not ok:
                raise _Refused(f"fmi2Set{kind}: refused {val}; nothing was changed")
            if caus == "parameter":
                params.append((name, val))
            else:
                names.append(name)
                vals.append(val)
        for name, val in params:
            self.slave.set_parameter(name, val)
        if names:
            self.slave.set_inputs(names, vals)

    # -- FMU state ----------------------------------------------------------------
    def _snapshot(self):
        return {"fmi_state": self.state, "slave": self.slave.get_fmu_state()}

    def _restore(self, snap):
        before = self._snapshot()
        try:
            if snap.get("fmi_state") not in _ALL:
                raise ValueError(f"unknown FMI state {snap.get('fmi_state')!r}")
            self.slave.set_fmu_state(snap["slave"])
            self.state = snap["fmi_state"]
        except Exception as e:
            self.slave.set_fmu_state(before["slave"])
            self.state = before["fmi_state"]
            raise _Refused(f"fmi2SetFMUstate: the state does not fit this FMU "
                           f"({type(e).__name__}: {e}); nothing was changed") from None

    def get_state(self, sid):
        def f():
            new = sid if sid > 0 else self._next_id
            if sid <= 0:
                self._next_id += 1
            self._states[new] = self._snapshot()
            return new
        return self._run("get_state", f)

    def set_state(self, sid):
        def f():
            if sid not in self._states:
                raise _Refused(f"fmi2SetFMUstate: {sid} is not a state of this instance")
            self._restore(self._states[sid])
        return self._run("set_state", f)

    def free_state(self, sid):
        return self._run("free_state", self._states.pop, sid, None)

    def serialize(self, sid):
        def f():
            if sid not in self._states:
                raise _Refused(f"fmi2SerializeFMUstate: {sid} is not a state of this instance")
            return fmu_state.pack(self.guid, self._states[sid])
        return self._run("serialize", f)

    def deserialize(self, blob):
        def f():
            try:
                snap = fmu_state.unpack(self.guid, bytes(blob))
            except ValueError as e:
                raise _Refused(f"fmi2DeSerializeFMUstate: {e}") from None
            self._restore_check(snap)  # a state that does not fit is refused here
            sid = self._next_id
            self._next_id += 1
            self._states[sid] = snap
            return sid
        return self._run("deserialize", f)

    def _restore_check(self, snap):
        before = self._snapshot()
        self._restore(snap)
        self._restore(before)
