"""The Python half of the HM440 FMI 2.0 binary (``fmu/c/hm440fmi2.c``).

The C binary finds or starts a Python, imports this module from the FMU's
private runtime and forwards every fmi2 call to one :class:`Instance`.  All
FMI semantics live here, in Python: the co-simulation state machine of
FMI 2.0 (section 4.2.4), value references and types, the fixed-parameter
rule, the FMU state and its serialization.  Nothing a caller passes can
raise out of this module: every call returns a status and the messages to
log, and a refused call leaves the instance as it was.

Each method returns ``bytes``: a header ``<ii`` (status, payload length),
the payload (packed values), then the messages, each ``<i`` status followed
by category and text, both UTF-8 and NUL-terminated.  One Python call per
FMI call, whatever the number of values.

Shared values (:meth:`Instance.shared`): in stepComplete the C binary
stores valid input values in memory this module owns (checked there
against the ranges given here) and serves gets of outputs from the values
this module evaluated, without a call into Python; the inputs are read at
the next call that enters Python (:meth:`Instance._sync`), and the outputs
are served only while this module marks them current.  What qualifies, and
when, is decided here; everything else is a call as above.
"""
from __future__ import annotations

import ctypes
import hashlib
import importlib.util
import json
import math
import os
import struct
import sys
import traceback
import urllib.parse
import urllib.request
import xml.etree.ElementTree as ET
from array import array

from .slave import FmiError

OK, WARNING, DISCARD, ERROR, FATAL = 0, 1, 2, 3, 4
_STATUS_NAMES = ("OK", "Warning", "Discard", "Error", "Fatal")
_HEADER = struct.Struct("<ii")
_OK_EMPTY = _HEADER.pack(0, 0)
_STATE_MAGIC = b"HM440-FMUSTATE-1\n"

# FMI 2.0 co-simulation states and the calls each allows (section 4.2.4,
# table of allowed function calls; stepFailed/stepCanceled do not occur:
# a failed step ends in "error", steps are synchronous)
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
_ARRAY = {"Real": "d", "Integer": "i", "Boolean": "i"}
_GET_STATES = ALLOWED["get"]
_SET_STATES = ALLOWED["set"]
#: type codes of the shared tables (0: not shared), and each type's value
#: from the shared doubles
_KCODE = {"Real": 1, "Integer": 2, "Boolean": 3}
_CONV = (None, float, int, bool)
#: the shared control flags (hm440fmi2.c SH_*): fast path on, Integer and
#: Boolean outputs current, inputs set since the last call, feedthrough,
#: Real outputs current, number of inputs changed, the step outputs current,
#: the generation of the changed list (an input is listed once per generation),
#: the changed inputs stored into the slave's inputs by the binary already
(SH_FAST, SH_VALID, SH_PENDING, SH_FEEDTHROUGH, SH_VALID_REAL, SH_NCHANGED,
 SH_VALID_STEP, SH_GEN, SH_SYNCED) = range(9)
#: the changed-input marks count generations (one per read of the list) up
#: to this, then start again from cleared marks
_GEN_WRAP = 1 << 30
#: output type code bits (hm440fmi2.c OUT_*): a step output (evaluated at the
#: end of each step too), one that is current only as such (live otherwise)
OUT_STEP, OUT_STEP_ONLY = 8, 16
#: value references up to this are shared (ours are a few hundred)
_SHARED_MAX_VR = 65535


def _buffer(fmt, n):
    """(bytearray of n items of struct format fmt, a typed view of it, its
    address): pinned while the view lives (a bytearray with an export
    cannot be resized, so its address stays)."""
    size = struct.calcsize(fmt)
    raw = bytearray(size * max(n, 1))
    view = memoryview(raw).cast(fmt)
    addr = ctypes.addressof(ctypes.c_char.from_buffer(raw))
    return raw, view, addr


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
    """(Instance or None, response bytes with the messages)."""
    msgs = []
    try:
        resources = resources_path(uri, own_resources)
        expected = _guid_of(resources)
        if expected is not None and guid != expected:
            msgs.append((ERROR, "logStatusError",
                         f"fmi2Instantiate: GUID {guid!r} is not this FMU's ({expected!r})"))
            return None, _pack(ERROR, b"", msgs)
        cls = _slave_class(resources, model)
        inst = Instance(cls, instance_name, resources, bool(visible), bool(logging_on))
        return inst, _pack(OK, b"", inst._drain())
    except BaseException as e:  # noqa: BLE001 - nothing may raise into the host
        msgs.append((ERROR, "logStatusError",
                     f"fmi2Instantiate: {type(e).__name__}: {e}\n{traceback.format_exc()}"))
        return None, _pack(ERROR, b"", msgs)


def _pack(status, payload, msgs):
    out = [_HEADER.pack(status, len(payload)), payload]
    for st, cat, text in msgs:
        out.append(struct.pack("<i", st))
        out.append(cat.encode("utf-8", "replace").replace(b"\0", b"") + b"\0")
        out.append(text.encode("utf-8", "replace").replace(b"\0", b"") + b"\0")
    return b"".join(out)


class Instance:
    """One FMU instance as the C binary sees it."""

    # (slots: attribute and method look-ups specialized by the interpreter;
    # an instance dict of this many keys would be looked up as a dict)
    __slots__ = ("cls", "instance_name", "resources", "visible", "logging_on", "slave", "vars",
                 "guid", "_state", "_msgs", "_states", "_next_id", "_plans",
                 "_ctl_raw", "_ctl", "_sh_n", "_sh_raw", "_sh_addr", "_stepv_raw", "_outv_raw",
                 "_ink", "_outk", "_lo", "_hi", "_inv", "_outv", "_chg", "_mark", "_step_idx",
                 "_stepv", "_step_vr", "_step_covers", "_fast_in", "_step_names",
                 "_step_pack", "_name_of", "_conv_of", "_cached_names", "_cached_pack",
                 "_filled", "_filled_real")

    def __init__(self, cls, instance_name, resources, visible, logging_on):
        self.cls = cls
        self.instance_name = instance_name
        self.resources = resources
        self.visible = visible
        self.logging_on = logging_on
        self._ctl_raw, self._ctl, ctl_addr = _buffer("i", SH_SYNCED + 1)
        self._sh_n = 0
        self._state = "instantiated"
        self._msgs = []
        self._states = {}
        self._next_id = 1
        self.slave = self._new_slave()
        n = max(self.vars, default=-1) + 1
        self._sh_n = n if n <= _SHARED_MAX_VR + 1 else 0
        bufs = [_buffer("i", self._sh_n), _buffer("i", self._sh_n)] + [
            _buffer("d", self._sh_n) for _ in range(4)] + [
            _buffer("i", self._sh_n) for _ in range(3)] + [_buffer("d", self._sh_n)]
        self._sh_raw = [b[0] for b in bufs]
        self._stepv_raw = self._sh_raw[-1]  # (the step outputs' doubles)
        self._outv_raw = self._sh_raw[5]  # (the outputs' doubles)
        (self._ink, self._outk, self._lo, self._hi, self._inv, self._outv, self._chg,
         self._mark, self._step_idx, self._stepv) = [b[1] for b in bufs]
        self._sh_addr = [ctl_addr] + [b[2] for b in bufs]
        self._share()

    # -- shared values (see the module docstring) ---------------------------------
    @property
    def state(self):
        return self._state

    @state.setter
    def state(self, value):
        """The FMI state; the shared fast path is on in stepComplete only (the
        inputs written there first, so that the C side compares with them)."""
        self._sync()
        self._state = value
        if value == "stepComplete" and self._sh_n:
            self._push_inputs()
            self._ctl[SH_FAST] = 1
        else:
            self._ctl[SH_FAST] = 0
        self._ctl[SH_VALID] = self._ctl[SH_VALID_REAL] = self._ctl[SH_VALID_STEP] = 0

    def shared(self):
        """The shared memory for the C binary: addresses of the control flags,
        input and output type tables, input ranges, input and output values,
        the list of changed inputs and its marks, the step outputs' indices
        and values, and the number of value references (12 little-endian
        uint64); empty (nothing shared) when the value references are too
        many."""
        if not self._sh_n:
            return b""
        return struct.pack("<12Q", *self._sh_addr, self._sh_n)

    def _share(self):
        """The shared tables of this slave's variables: inputs with the
        ranges every valid value lies within, outputs that are not evaluated
        live; the feedthrough flag."""
        self._step_vr = []
        self._step_covers = False
        if not self._sh_n:
            return
        s = self.slave
        for i in range(self._sh_n):
            self._ink[i] = self._outk[i] = 0
        fast_in, cached, step = [], [], []
        step_names = set(s.step_outputs())
        for vr, (kind, name, caus, _) in sorted(self.vars.items()):
            code = _KCODE.get(kind)
            if code is None:
                continue
            if caus == "input":
                lo, hi = (0, 1) if kind == "Boolean" else self._bounds(name)
                self._ink[vr] = code
                self._lo[vr], self._hi[vr] = float(lo), float(hi)
                fast_in.append((vr, name, code))
            elif caus == "output":
                live = name in s._live
                if not live:
                    cached.append((vr, name, code))
                if name in step_names:
                    step.append((vr, name, code))
                    code |= OUT_STEP_ONLY if live else OUT_STEP
                if not live or name in step_names:
                    self._outk[vr] = code
        self._fast_in = fast_in
        #: every output served from evaluations is a step output (no feedthrough)
        self._step_covers = {vr for vr, _, _ in cached} <= {vr for vr, _, _ in step}
        self._step_vr = [vr for vr, _, _ in step]
        self._step_names = [name for _, name, _ in step]
        for j, vr in enumerate(self._step_vr):
            self._step_idx[vr] = j
        #: the step outputs written into the shared doubles in one C call
        self._step_pack = struct.Struct(f"={len(step)}d").pack_into
        self._name_of = {vr: name for vr, name, _ in fast_in}
        # (a Real read from the shared doubles is a float already)
        self._conv_of = {vr: _CONV[code] for vr, _, code in fast_in if code != 1}
        #: the outputs served from evaluations, written into the shared
        #: doubles in one C call: each at its value reference's slot (the
        #: pad bytes between fall on slots the binary never reads as outputs)
        self._cached_names = [name for _, name, _ in cached]
        fmt, pos = "=", 0
        for vr, _, _ in cached:
            fmt += (f"{8 * (vr - pos)}x" if vr > pos else "") + "d"
            pos = vr + 1
        self._cached_pack = struct.Struct(fmt).pack_into
        self._filled = None
        self._filled_real = False
        ctl = self._ctl
        ctl[SH_FEEDTHROUGH] = 1 if s.feedthrough else 0
        self._clear_marks()
        ctl[SH_PENDING] = ctl[SH_NCHANGED] = ctl[SH_VALID] = ctl[SH_VALID_REAL] = 0
        ctl[SH_SYNCED] = 0
        ctl[SH_VALID_STEP] = 0
        self._push_inputs()

    def _push_inputs(self):
        """The slave's inputs into the shared values (each as its FMI type)."""
        if not self._sh_n:
            return
        u = self.slave._u
        inv = self._inv
        for vr, name, code in self._fast_in:
            x = _CONV[code](u[name])
            if type(u[name]) is not type(x):
                u[name] = x
            inv[vr] = float(x)

    def _clear_marks(self):
        """No input listed as changed; the next generation of the list is 1
        (a mark is the generation in which its input was last listed)."""
        mark = self._mark
        for i in range(self._sh_n):
            mark[i] = 0
        self._ctl[SH_GEN] = 1

    def input_names(self):
        """For the binary: each value reference's name if it is a shared
        input, else "" (a tuple indexed by value reference).  Before a get
        or an fmi2DoStep enters Python, the binary stores the changed inputs
        into the slave's inputs (``slave._u``) under these names, each as
        its FMI type's Python value (float, int, bool), clears the list and
        sets SH_SYNCED: what :meth:`_sync` does, without the Python loop."""
        names = [""] * self._sh_n
        for vr, name in self._name_of.items():
            names[vr] = name
        return tuple(names)

    def _sync(self):
        """The inputs the C side stored since the last call into the slave
        (those that changed; a set of unchanged values still counts as set).
        The list is read without a loop in Python: value references to names
        and values by ``map``, a type converted only where an Integer or
        Boolean input changed."""
        ctl = self._ctl
        if ctl[SH_PENDING]:
            ctl[SH_PENDING] = 0
            n = ctl[SH_NCHANGED]
            if not n:
                if ctl[SH_SYNCED]:  # the binary stored the changed ones (input_names)
                    ctl[SH_SYNCED] = 0
                    self.slave.store_stored()
                else:
                    self.slave.store_unchanged()
                return
            ctl[SH_NCHANGED] = 0
            if ctl[SH_GEN] + 1 >= _GEN_WRAP:
                self._clear_marks()
            else:
                ctl[SH_GEN] += 1  # the marks of this list are stale from now
            if n == 1:  # (the most common: one input of a set changed)
                vr = self._chg[0]
                x = self._inv[vr]
                conv = self._conv_of.get(vr)
                self.slave.store_changed((self._name_of[vr],), (x if conv is None else conv(x),))
                return
            vrs = self._chg[:n].tolist()
            names = map(self._name_of.__getitem__, vrs)
            vals = map(self._inv.__getitem__, vrs)
            conv = self._conv_of
            if conv and not conv.keys().isdisjoint(vrs):
                vals = [conv[vr](x) if vr in conv else x for vr, x in zip(vrs, vals)]
            self.slave.store_changed(names, vals)  # (iterators: no lists built)

    def _share_outputs(self, out):
        """The evaluated outputs ``out`` served from the shared values until
        anything but a get enters Python: written in one pass (an evaluation
        once), the Integer and Boolean ones marked current, the Real ones too
        unless one is NaN (the slow path reports it when it is read)."""
        if out is not self._filled:
            try:
                vals = list(map(out.__getitem__, self._cached_names))
                self._cached_pack(self._outv_raw, 0, *vals)
            except (KeyError, TypeError, struct.error):
                return
            total = sum(vals)  # (Integers and Booleans are never NaN)
            self._filled, self._filled_real = out, total == total
        ctl = self._ctl
        ctl[SH_VALID] = 1
        if self._filled_real:
            ctl[SH_VALID_REAL] = 1

    def _share_step(self):
        """After a step: the step outputs (they depend on no input) evaluated
        and served from the shared values until anything but a get or a set
        enters Python; none when one cannot be evaluated or is NaN (a get
        reports it)."""
        vals = self.slave.step_values(self._step_names)
        if vals is None:
            return
        total = sum(vals)  # (Integers and Booleans are never NaN)
        if total != total:
            return
        self._step_pack(self._stepv_raw, 0, *vals)
        self._ctl[SH_VALID_STEP] = 1

    def _new_slave(self):
        s = self.cls(instance_name=self.instance_name, resources=self.resources,
                     visible=self.visible)
        self.vars = {}
        self._plans = {}
        for vr, v in s.vars.items():
            self.vars[vr] = (type(v).__name__, v.name, v.causality.name, v)
        self.guid = _guid_of(self.resources) or ""
        return s

    # -- plumbing -----------------------------------------------------------
    def _log(self, status, msg):
        cat = f"logStatus{_STATUS_NAMES[status]}"
        self._msgs.append((status, cat, msg))

    def _drain(self):
        q = getattr(self.slave, "log_queue", [])
        for m in q:
            st = int(m.status)
            if st == OK and not self.logging_on:
                continue
            self._msgs.append((st, m.category or "logAll", str(m.msg)))
        q.clear()
        out, self._msgs = self._msgs, []
        return out

    def _run(self, what, fn, *args):
        """Run one FMI call: check the state machine, call fn, pack the
        result.  fn returns the payload (bytes) or None."""
        payload = b""
        status = OK
        self._sync()
        try:
            if self._state not in ALLOWED[what]:
                raise _Refused(f"{_FMI_NAMES.get(what, what)} is not allowed in state "
                               f"{self.state} (FMI 2.0, section 4.2.4)")
            payload = fn(*args) or b""
        except (_Refused, FmiError) as e:
            status = e.status
            self._log(status, str(e))
        except BaseException as e:  # noqa: BLE001 - a bug must not kill the host
            status = ERROR
            self._log(ERROR, f"internal error in {what}: {type(e).__name__}: {e}\n"
                             f"{traceback.format_exc()}")
        return self._reply(status, payload)

    # -- lifecycle ------------------------------------------------------------
    def setup_experiment(self, start, has_stop, stop, has_tol, tol):
        def f():
            if not math.isfinite(start):
                raise _Refused(f"fmi2SetupExperiment: startTime must be finite, got {start!r}")
            self.slave.setup_experiment(start, stop if has_stop else None,
                                        tol if has_tol else None)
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

    def do_step(self, t, h, no_prior=True):
        if self._ctl[SH_PENDING]:
            self._sync()
        if self._state != "stepComplete":
            return self._run("do_step", lambda: None)  # refused: the state machine says why
        status = OK
        try:
            self.slave.fmi_step(t, h)
            if self._step_vr:
                self._share_step()
            if not self._msgs and not self.slave.log_queue:
                return _OK_EMPTY
        except FmiError as e:
            if e.model_failed:  # FMI 2.0: after fmi2Error, fmi2SetFMUstate or fmi2Reset
                self.state = "error"
            status = e.status
            self._log(status, str(e))
        except BaseException as e:  # noqa: BLE001
            status = ERROR
            self._log(ERROR, f"internal error in do_step: {type(e).__name__}: {e}\n"
                             f"{traceback.format_exc()}")
        return self._reply(status, b"")

    def _reply(self, status, payload):
        """The packed reply; the messages drained (fast when there are none)."""
        if not self._msgs and not self.slave.log_queue:
            return _HEADER.pack(status, len(payload)) + payload
        msgs = self._drain()
        if status == OK and any(st == WARNING for st, _, _ in msgs):
            status = WARNING
        return _pack(status, payload, msgs)

    def terminate(self):
        def f():
            self.slave.terminate()
            self.state = "terminated"
        return self._run("terminate", f)

    def reset(self):
        def f():
            self.slave = self._new_slave()
            self._share()
            self.state = "instantiated"
        return self._run("reset", f)

    def set_debug_logging(self, on):
        def f():
            self.logging_on = bool(on)
        return self._run("set_debug_logging", f)

    # -- values -----------------------------------------------------------------
    def _lookup(self, vrb, kind):
        """The variables of packed value references (checked: known, of the
        type asked for)."""
        out = []
        vrs = array("I", vrb)
        for vr in vrs:
            v = self.vars.get(vr)
            if v is None:
                raise _Refused(f"fmi2Get/Set{kind}: unknown value reference {vr}")
            if v[0] != kind:
                raise _Refused(f"fmi2Get/Set{kind}: value reference {vr} ({v[1]}) is a {v[0]}")
            out.append(v)
        return out

    def _plan(self, kind, vrb):
        """What a get or set of packed value references needs, computed once
        (masters pass the same arrays at every point): (variables, getters,
        output names when all are plain outputs, packer, the OK header of a
        get's reply, and for a set of inputs only: (lo, hi) bounds that every
        valid value lies within (0, 1 for Booleans: other values go the slow
        way), the names, the names when they are outputs not all plain, and
        the names when all are live outputs)."""
        key = (kind, vrb)
        plan = self._plans.get(key)
        if plan is None:
            found = self._lookup(vrb, kind)
            getters = [v[3].getter for v in found]
            names = [v[1] for v in found]
            outputs = all(v[2] == "output" for v in found)
            plain = outputs and all(v[1] not in self.slave._live for v in found)
            live = outputs and all(v[1] in self.slave._live for v in found)
            fmt = _ARRAY.get(kind)
            packed = struct.Struct(f"<{len(found)}{fmt}") if fmt else None
            bounds = None
            if all(v[2] == "input" for v in found) and kind != "String":
                bounds = [(0, 1) if kind == "Boolean" else self._bounds(n) for n in names]
            plan = (found, getters, names if plain else None,
                    packed.pack if packed else None,
                    _HEADER.pack(OK, packed.size if packed else 0), bounds, names,
                    names if outputs and not plain else None, names if live else None)
            if len(self._plans) < 4096:
                self._plans[key] = plan
        return plan

    def _bounds(self, name):
        """(lo, hi) with lo <= x <= hi exactly for the valid values of an
        input (finite: the largest doubles, so NaN and infinities fail)."""
        kind, lo, hi = self.slave._checks[name]
        big = sys.float_info.max
        if kind == "range":
            return (max(lo, -big), min(hi, big))
        return (-big, big)

    def get(self, kind, vrb):
        ctl = self._ctl
        if ctl[SH_PENDING]:
            self._sync()
        ctl[SH_VALID] = ctl[SH_VALID_REAL] = 0  # marked current again below
        if self._state in _GET_STATES:
            try:
                plan = self._plans.get((kind, vrb)) or self._plan(kind, vrb)
                _, getters, plain, packer, header, _, _, mixed, live = plan
                vals = None
                s = self.slave
                if plain:  # outputs from the cached evaluation, one dict look-up each
                    if s._out is None:
                        s._output(plain[0])  # evaluates the outputs (None again if it failed)
                    out = s._out
                    if out is not None:
                        vals = list(map(out.__getitem__, plain))
                elif live and s._phase == "run":  # live outputs only (an error: one by one)
                    vals = s.live_values(live)
                    if s.prefetch_with_live:
                        s.prefetch_outputs()
                elif mixed:  # outputs, some live: those each, the rest from one evaluation
                    vals = s.output_values(mixed)
                if vals is None:
                    vals = [g() for g in getters]
                if kind == "Real" and not math.isfinite(sum(vals)):
                    raise ValueError  # a NaN or an infinity (or a sum beyond the doubles): the
                    # slow path checks each and says which
                payload = packer(*vals)
                out = s._out
                if out is not None and ctl[SH_FAST] and not (
                        self._step_covers and ctl[SH_VALID_STEP]):
                    self._share_outputs(out)
                if not self._msgs and not s.log_queue:
                    return header + payload
            except Exception:  # noqa: BLE001 - the slow path reports it
                pass
            else:
                return self._reply(OK, payload)
        return self._run("get", self._get_slow, kind, vrb)

    def _get_slow(self, kind, vrb):
        found = self._plan(kind, vrb)[0]
        vals = [v[3].getter() for v in found]
        if kind == "Real":
            # (a parameter whose default is infinite -- "no limit" -- reads as such)
            bad = [v[1] for v, x in zip(found, vals)
                   if x != x or (v[2] == "output" and not math.isfinite(x))]
            if bad:
                raise _Refused(f"fmi2GetReal: {', '.join(bad)} not finite (the model "
                               "could not evaluate it; see the messages above)")
            return array("d", vals).tobytes()
        if kind in ("Integer", "Boolean"):
            return array("i", [int(x) for x in vals]).tobytes()
        return b"".join(str(x).encode("utf-8").replace(b"\0", b"") + b"\0" for x in vals)

    def set(self, kind, vrb, valb):
        self._sync()
        reply = self._set(kind, vrb, valb)
        if self._state == "stepComplete":
            self._push_inputs()
        return reply

    def _set(self, kind, vrb, valb):
        if self._state in _SET_STATES:
            try:
                plan = self._plans.get((kind, vrb)) or self._plan(kind, vrb)
                bounds, names = plan[5], plan[6]
                if bounds is not None:
                    vals = array(_ARRAY[kind], valb)
                    if len(vals) == len(names):
                        for x, (lo, hi) in zip(vals, bounds):
                            if not lo <= x <= hi:
                                break
                        else:
                            if kind == "Boolean":
                                vals = [bool(x) for x in vals]
                            self.slave.store_inputs(names, vals)
                            return self._reply(OK, b"")
            except Exception:  # noqa: BLE001 - the slow path reports it
                pass
        return self._run("set", self._set_slow, kind, vrb, valb)

    def _set_slow(self, kind, vrb, valb):
        found = self._plan(kind, vrb)[0]
        if kind == "String":
            vals = [x.decode("utf-8") for x in valb.split(b"\0")[:len(found)]]
        else:
            vals = list(array(_ARRAY[kind], valb))
        if len(vals) != len(found):
            raise _Refused(f"fmi2Set{kind}: {len(found)} value references, {len(vals)} values")
        if kind == "Boolean":
            vals = [bool(x) for x in vals]
        s = self.slave
        checked = []
        for v, x in zip(found, vals):
            _, name, caus, _ = v
            if caus == "output":
                raise _Refused(f"fmi2Set{kind}: {name} is an output; it cannot be set")
            if caus == "parameter" and self.state not in ("instantiated", "initializationMode"):
                raise _Refused(f"fmi2Set{kind}: {name} is a fixed parameter; set it before "
                               "fmi2ExitInitializationMode (or after fmi2Reset). Nothing "
                               "was changed")
            ok, val = s._valid(name, x)
            if not ok:
                raise _Refused(f"fmi2Set{kind}: refused {val}; nothing was changed")
            checked.append((name, caus, val))
        for name, caus, val in checked:
            (s.store_param if caus == "parameter" else s.store_input)(name, val)

    # -- FMU state ----------------------------------------------------------------
    def _snapshot(self):
        return {"fmi_state": self.state, "slave": self.slave._get_fmu_state()}

    def _restore(self, snap):
        before = self._snapshot()
        try:
            if snap.get("fmi_state") not in _ALL:
                raise ValueError(f"unknown FMI state {snap.get('fmi_state')!r}")
            self.slave._set_fmu_state(snap["slave"])
            self.state = snap["fmi_state"]
        except Exception as e:
            self.slave._set_fmu_state(before["slave"])
            self.state = before["fmi_state"]
            raise _Refused(f"fmi2SetFMUstate: the state does not fit this FMU "
                           f"({type(e).__name__}: {e}); nothing was changed") from None

    def get_state(self, sid):
        def f():
            nonlocal sid
            if sid <= 0:
                sid = self._next_id
                self._next_id += 1
            self._states[sid] = self._snapshot()
            return struct.pack("<q", sid)
        return self._run("get_state", f)

    def set_state(self, sid):
        def f():
            if sid not in self._states:
                raise _Refused(f"fmi2SetFMUstate: {sid} is not a state of this instance")
            self._restore(self._states[sid])
        return self._run("set_state", f)

    def free_state(self, sid):
        def f():
            self._states.pop(sid, None)
        return self._run("free_state", f)

    def serialize(self, sid):
        def f():
            if sid not in self._states:
                raise _Refused(f"fmi2SerializeFMUstate: {sid} is not a state of this instance")
            body = json.dumps(self._states[sid], sort_keys=True).encode()
            digest = hashlib.sha256(body).hexdigest()[:32].encode()
            return _STATE_MAGIC + self.guid.encode() + b"\n" + digest + b"\n" + body
        return self._run("serialize", f)

    def deserialize(self, blob):
        def f():
            parts = blob.split(b"\n", 3)
            if len(parts) != 4 or parts[0] + b"\n" != _STATE_MAGIC:
                raise _Refused("fmi2DeSerializeFMUstate: not a serialized HM440 FMU state "
                               f"({len(blob)} bytes)")
            _, guid, digest, body = parts
            if guid.decode("utf-8", "replace") != self.guid:
                raise _Refused("fmi2DeSerializeFMUstate: the state is of another FMU or build "
                               f"(GUID {guid.decode('utf-8', 'replace')}, this FMU {self.guid})")
            if hashlib.sha256(body).hexdigest()[:32].encode() != digest:
                raise _Refused("fmi2DeSerializeFMUstate: the state is corrupted "
                               "(checksum mismatch)")
            try:
                snap = json.loads(body)
            except ValueError as e:
                raise _Refused(f"fmi2DeSerializeFMUstate: unreadable state ({e})") from None
            if not isinstance(snap, dict) or "slave" not in snap:
                raise _Refused("fmi2DeSerializeFMUstate: unreadable state (no slave part)")
            # try it now so that a state that does not fit is refused here
            self._restore_check(snap)
            sid = self._next_id
            self._next_id += 1
            self._states[sid] = snap
            return struct.pack("<q", sid)
        return self._run("deserialize", f)

    def _restore_check(self, snap):
        before = self._snapshot()
        self._restore(snap)
        self._restore(before)

    def free(self):
        self._states.clear()
        self.slave = None
        return _pack(OK, b"", [])
