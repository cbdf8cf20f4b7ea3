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

FMI semantics live here: the co-simulation state machine of FMI 2.0
(section 4.2.4), value references and types, all-or-nothing sets, the
fixed-parameter rule, the FMU state and its serialization.  The model side
(validation, evaluation, stepping) is :class:`hm440.fmu.slave.Hm440Slave`.
"""
from __future__ import annotations

import importlib.util
import math
import os
import sys
import traceback
import urllib.parse
import urllib.request
import xml.etree.ElementTree as ET

from . import fmu_state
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


class _Refused(Exception):
    def __init__(self, msg, status=ERROR):
        super().__init__(msg)
        self.status = status


def resources_path(uri: str, fallback: str) -> str:
    """The folder of an fmuResourceLocation URI (file:///..., file:/...,
    file://localhost/...); the binary's own ../../resources when the URI is
    empty or names no folder."""
    if uri:
        parsed = urllib.parse.urlparse(uri)
        if parsed.scheme == "file" and parsed.netloc in ("", "localhost"):
            path = urllib.request.url2pathname(parsed.path)
            if os.path.isdir(path):
                return path
    return fallback


def _guid_of(resources: str):
    md = os.path.join(os.path.dirname(os.path.abspath(resources)), "modelDescription.xml")
    try:
        return ET.parse(md).getroot().get("guid")
    except (OSError, ET.ParseError):
        return None


_CLASSES = {}


def _slave_class(resources: str, model: str):
    """The FMU's slave class, from resources/<model>.py loaded under a name
    unique to this runtime (two builds of one FMU in a process never share
    a module)."""
    path = os.path.join(resources, model + ".py")
    key = (os.path.realpath(path), __name__)
    if key not in _CLASSES:
        if resources not in sys.path:
            sys.path.insert(0, resources)
        name = __name__.split(".")[0] + "_wrapper_" + model
        spec = importlib.util.spec_from_file_location(name, path)
        if spec is None:
            raise _Refused(f"cannot load {path}")
        mod = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(mod)
        _CLASSES[key] = getattr(mod, model)
    return _CLASSES[key]


def instantiate(model, instance_name, guid, uri, own_resources, visible, logging_on):
    """(status, Instance or None, messages)."""
    try:
        resources = resources_path(uri, own_resources)
        expected = _guid_of(resources)
        if expected is not None and guid != expected:
            return ERROR, None, [(ERROR, "logStatusError", f"fmi2Instantiate: GUID {guid!r} "
                                  f"is not this FMU's ({expected!r})")]
        cls = _slave_class(resources, model)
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
        self.guid = _guid_of(self.resources) or ""

    def _new_slave(self):
        s = self.cls(instance_name=self.instance_name, resources=self.resources,
                     visible=self.visible)
        #: value reference -> (type, name, causality)
        self.vars = {vr: (type(v).__name__, v.name, v.causality.name) for vr, v in s.vars.items()}
        #: type -> {value reference: (name, causality, its validation or None,
        #: (lo, hi) within which every float is valid or None)}: the variables
        #: a call of that type may name
        self.refs = {kind: {} for kind in _CONVERT}
        for vr, (kind, name, caus) in self.vars.items():
            check = s.validator(name) if caus != "output" else None
            self.refs[kind][vr] = (name, caus, check, s.valid_range(name) if check else None)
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
        """[(name, causality, validation, valid range)] of the value references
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
        found = self._lookup(kind, vrs)
        try:
            vals = self.slave.values([v[0] for v in found])
        except OutputError as e:
            self._log(ERROR, str(e))
            raise _Refused(f"fmi2Get{kind}: {e.name} not finite (the model could not "
                           "evaluate it; see the messages above)") from None
        # (Real values are floats already: checked finite where they are outputs)
        return vals if kind == "Real" else list(map(_CONVERT[kind], vals))

    def set(self, kind, vrs, values):
        return self._run("set", self._set, kind, vrs, values)

    def _set(self, kind, vrs, values):
        """All or nothing: every value checked before any is stored."""
        found = self._lookup(kind, vrs)
        if len(values) != len(found):
            raise _Refused(f"fmi2Set{kind}: {len(found)} value references, {len(values)} values")
        fixed = self.state not in ("instantiated", "initializationMode")
        names, vals, params = [], [], []
        for (name, caus, check, bounds), x in zip(found, values):
            if check is None:
                raise _Refused(f"fmi2Set{kind}: {name} is an output; it cannot be set")
            if caus == "parameter" and fixed:
                raise _Refused(f"fmi2Set{kind}: {name} is a fixed parameter; set it before "
                               "fmi2ExitInitializationMode (or after fmi2Reset). Nothing "
                               "was changed")
            if bounds is not None and type(x) is float and bounds[0] <= x <= bounds[1]:
                val = x  # (inside the valid range: the validation's verdict too)
            else:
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
