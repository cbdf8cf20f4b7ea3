"""Co-simulation master on fmpy's FMU2Slave (DESIGN.md 5).

* reads an SSD from an .ssp package or folder (lxml, validated against the
  SSP 1.0 XSD), its components, connectors, connections, parameter bindings
  (.ssv, component- and system-level, SSP precedence) and DefaultExperiment;
  the step size from the OSP or OpenModelica annotation unless given;
* checks every connection: known components and connectors, output to input,
  matching types and units; refuses an algebraic loop among direct-feedthrough
  outputs (from the FMUs' declared dependencies);
* applies parameters before initialization, exchanges values in
  initialization mode in dependency order, then at every communication point
  propagates outputs to inputs along the feedthrough order ("gauss-seidel")
  or with all outputs read before any input is set ("jacobi", the plain
  one-step-delay schedule, for comparison);
* counts steps as integers, records ``time`` and ``<component>.<variable>``
  for every output at every communication point, shows progress;
* batches the exchange (``batched=True``, the default): one fmi2Get/Set call
  per FMU, type and round of the feedthrough order, value-reference and value
  arrays built once, the whole communication point one generated function on
  raw ctypes pointers, the record taken from the values fetched.  Results
  equal one call per value (``batched=False``) to the last bit (tested);
* runs each step in one ctypes call when an FMU's binary exports
  ``hm440_batch`` (ours do; ``native=True``, the default): the exchange, the
  record and every fmi2DoStep of the point as one list of operations that
  the binary carries out in C (the same calls in the same order, on the same
  buffers: the same results to the last bit, tested).
"""
from __future__ import annotations

import ctypes
import math
import pathlib
import shutil
import zipfile

from fmpy import extract, read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import FMU2Slave
from lxml import etree

from .. import tempdirs
from . import ssp as sspmod

Q = sspmod._q


_LABELS = ["OK", "WARNING", "DISCARD", "ERROR", "FATAL", "PENDING"]
#: instance name -> its last warnings and errors; instance names echoed
_MESSAGES: dict = {}
_ECHO: set = set()


def _logger(component, instance, status, category, message):
    name = instance.decode("utf-8", "replace") if instance else "?"
    text = message.decode("utf-8", "replace") if message else ""
    label = _LABELS[status] if 0 <= status < len(_LABELS) else str(status)
    if status >= 1:
        msgs = _MESSAGES.setdefault(name, [])
        msgs.append(f"[{label}] {text}")
        del msgs[:-20]
    if name in _ECHO:
        print(f"[{label}] {name}: {text}")


def _make_callbacks():
    """One fmi2CallbackFunctions for the process, alive as long as it is (an
    FMU may keep the pointer): its logger keeps each instance's warnings and
    errors, so that a failed step says why with logging on or off.  No
    fmpy logger proxy: it keeps one global logger pointer, which a second
    struct would overwrite (and pythonfmu's messages are plain strings)."""
    from fmpy import calloc, free
    from fmpy.fmi2 import (fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE,
                           fmi2CallbackFunctions, fmi2CallbackLoggerTYPE)

    cb = fmi2CallbackFunctions()
    cb.logger = fmi2CallbackLoggerTYPE(_logger)
    cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
    cb.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
    return cb


_CALLBACKS = None


def callbacks():
    global _CALLBACKS
    if _CALLBACKS is None:
        _CALLBACKS = _make_callbacks()
    return _CALLBACKS


class MasterError(RuntimeError):
    """A problem with the system: missing FMU, bad connection, loop, failed step."""


def _float(x):
    return float(x) if x is not None else None


class System:
    """An SSD read from an .ssp file or an unpacked folder."""

    def __init__(self, path, ssd_name: str | None = None):
        self.path = pathlib.Path(path)
        if not self.path.exists():
            raise MasterError(f"no such SSP: {self.path}")
        self._tmp = None
        tempdirs.remove_orphans()  # those of killed runs, once per system read
        if self.path.is_dir():
            self.root = self.path
        else:
            self._tmp = tempdirs.make("ssp")
            try:
                with zipfile.ZipFile(self.path) as z:
                    z.extractall(self._tmp)
            except (zipfile.BadZipFile, OSError, EOFError) as e:
                self.close()
                raise MasterError(f"{self.path} is not a readable SSP package (a zip "
                                  f"file): {e}") from None
            self.root = pathlib.Path(self._tmp)
        try:
            self._read(ssd_name)
        except BaseException:
            self.close()  # no extracted folder left behind
            raise

    def _read(self, ssd_name):
        name = (ssd_name or "SystemStructure")
        if not name.endswith(".ssd"):
            name += ".ssd"
        ssd = self.root / name
        if not ssd.exists():
            have = sorted(p.name for p in self.root.glob("*.ssd"))
            raise MasterError(f"{name} not in {self.path} (it has {', '.join(have)})")
        data = ssd.read_bytes()
        problems = sspmod.validate(data, "ssd")
        if problems:
            raise MasterError(f"{name} is not valid SSP 1.0: " + "; ".join(problems[:5]))
        self.ssd = etree.fromstring(data)
        self.name = name
        self._parse()

    def close(self):
        """Remove the extracted package (idempotent)."""
        if self._tmp:
            shutil.rmtree(self._tmp, ignore_errors=True)
            self._tmp = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
        return False

    def _parse(self):
        sysel = self.ssd.find(Q("ssd", "System"))
        self.components = {}
        for c in sysel.find(Q("ssd", "Elements")).findall(Q("ssd", "Component")):
            name = c.get("name")
            conns = {}
            ce = c.find(Q("ssd", "Connectors"))
            for con in (ce if ce is not None else []):
                typ = con[0] if len(con) else None
                conns[con.get("name")] = {
                    "kind": con.get("kind"),
                    "type": etree.QName(typ).localname if typ is not None else None,
                    "unit": typ.get("unit") if typ is not None else None}
            self.components[name] = {"source": c.get("source"), "connectors": conns,
                                     "bindings": self._bindings(c)}
        self.system_bindings = self._bindings(sysel)
        self.connections = []
        for c in sysel.find(Q("ssd", "Connections")).findall(Q("ssd", "Connection")):
            self.connections.append((c.get("startElement"), c.get("startConnector"),
                                     c.get("endElement"), c.get("endConnector")))
        de = self.ssd.find(Q("ssd", "DefaultExperiment"))
        self.start_time = _float(de.get("startTime")) if de is not None else 0.0
        self.stop_time = _float(de.get("stopTime")) if de is not None else None
        self.step_size = None
        for fs in self.ssd.iter(Q("osp", "FixedStepAlgorithm")):
            self.step_size = float(fs.get("baseStepSize"))
        if self.step_size is None:
            for fs in self.ssd.iter(Q("oms", "FixedStepMaster")):
                self.step_size = float(fs.get("stepSize"))

    def _bindings(self, el) -> list[dict]:
        """[{name: value}] in document order (a later binding wins)."""
        out = []
        pbs = el.find(Q("ssd", "ParameterBindings"))
        if pbs is None:
            return out
        for pb in pbs.findall(Q("ssd", "ParameterBinding")):
            prefix = pb.get("prefix") or ""
            src = pb.get("source")
            if src:
                f = self.root / src
                if not f.exists():
                    raise MasterError(f"parameter set {src} not found in {self.path}")
                data = f.read_bytes()
                problems = sspmod.validate(data, "ssv")
                if problems:
                    raise MasterError(f"{src} is not valid SSP 1.0: " + "; ".join(problems[:5]))
                ps = etree.fromstring(data)
            else:
                pv = pb.find(Q("ssd", "ParameterValues"))
                ps = pv.find(Q("ssv", "ParameterSet")) if pv is not None else None
                if ps is None:
                    continue
            values = {}
            for p in ps.iter(Q("ssv", "Parameter")):
                name = p.get("name")
                if prefix:
                    if not name.startswith(prefix):
                        continue
                    name = name[len(prefix):]
                v = p[0]
                kind = etree.QName(v).localname
                raw = v.get("value")
                val = {"Real": float, "Integer": int, "Boolean": lambda s: s == "true",
                       "String": str}.get(kind, str)(raw)
                values[name] = (kind, val, v.get("unit"))
            out.append(values)
        return out

    def fmu_path(self, comp) -> pathlib.Path:
        src = self.components[comp]["source"]
        p = self.root / src
        if not p.exists():
            raise MasterError(f"component {comp}: FMU {src} not found in {self.path}")
        return p


_CTYPES = {"Real": ctypes.c_double, "Integer": ctypes.c_int, "Boolean": ctypes.c_int}
_PY = {"Real": float, "Integer": int, "Boolean": bool}
#: hm440_batch's operations (fmu/c/hm440fmi2.c HB_*)
_HB_GET, _HB_SET, _HB_STEP, _HB_COPY8, _HB_COPY4, _HB_INT2DBL, _HB_TIME = range(7)


class _HBOp(ctypes.Structure):
    _fields_ = [("op", ctypes.c_int32), ("pad", ctypes.c_int32), ("fn", ctypes.c_void_p),
                ("comp", ctypes.c_void_p), ("vr", ctypes.c_void_p), ("n", ctypes.c_size_t),
                ("a", ctypes.c_void_p), ("b", ctypes.c_void_p)]


class _Batch:
    """One fmi2Get<Type> or fmi2Set<Type> of several values of one FMU:
    value-reference and value arrays built once, the FMU's function called
    straight through ctypes."""

    def __init__(self, master, comp, kind, typ, keys, sources=None):
        self.master = master
        self.comp = comp
        self.kind = kind  # "get" or "set"
        self.typ = typ
        self.keys = keys  # [(comp, name)] read (get) or written (set)
        self.sources = sources  # set: [(comp, name)] of the values to write
        f = master.fmus[comp]
        vars_ = master.vars[comp]
        n = len(keys)
        self.n = n
        self.vr = (ctypes.c_uint * n)(*[vars_[name].valueReference for _, name in keys])
        self.f = f
        self.cf = f.component
        if typ in _CTYPES:
            self.buf = (_CTYPES[typ] * n)()
            self.fn = getattr(f.dll, f"fmi2{kind.capitalize()}{typ}")
        self.conv = _PY.get(typ)

    def __call__(self, values):
        f = self.f
        if self.typ not in _CTYPES:  # strings: fmpy's own call
            vrs = list(self.vr)
            if self.kind == "get":
                for key, x in zip(self.keys, f.getString(vrs)):
                    values[key] = x
            else:
                f.setString(vrs, [str(values[k]) for k in self.sources])
            return
        buf = self.buf
        if self.kind == "get":
            st = self.fn(f.component, self.vr, self.n, buf)
            if st > 1:
                self.master._failed(self.comp, f"fmi2Get{self.typ}", st)
            conv = self.conv
            for i, key in enumerate(self.keys):
                values[key] = conv(buf[i])
        else:
            conv = self.conv
            for i, key in enumerate(self.sources):
                buf[i] = conv(values[key])
            st = self.fn(f.component, self.vr, self.n, buf)
            if st > 1:
                self.master._failed(self.comp, f"fmi2Set{self.typ}", st)


class Master:
    """The FMUs of a :class:`System`, instantiated and owned.

    Use it as a context manager (``with Master(system) as m: m.run()``) or
    call :meth:`close`: that terminates and frees every instance and removes
    the extracted FMUs, also after an error.  A failed constructor leaves
    nothing behind.  :meth:`run` may be called again: the FMUs are reset
    (fmi2Reset) and the parameters applied anew.

    Schedules.  Both step every FMU from the same communication point t to
    t + h (the FMUs' doStep calls do not depend on each other); they differ in
    the exchange at t.  "gauss-seidel" (the default): outputs are read and
    propagated to inputs in the order of the declared direct feedthrough, so a
    feedthrough output (the Engine's torque from its request) is read after
    its inputs were set at t -- ordered propagation, parallel stepping (libcosim
    calls the stepping part "fixed-step Jacobi"; our name is kept because the
    CLI and the report use it).  "jacobi": every output is read before any
    input is set, the plain one-step-delay exchange, as libcosim does it.
    """

    def __init__(self, system: System, step_size: float | None = None,
                 schedule: str = "gauss-seidel", logging: bool = False, overrides=None,
                 batched: bool = True, native: bool = True):
        if schedule not in ("gauss-seidel", "jacobi"):
            raise MasterError(f"unknown schedule {schedule!r}")
        self.sys = system
        self.schedule = schedule
        h = step_size if step_size is not None else system.step_size
        if h is None or not (h > 0 and math.isfinite(h)):
            raise MasterError(f"step size must be positive (SSD gives {system.step_size!r})")
        self.h = float(h)
        self.logging = logging
        self.overrides = dict(overrides or {})
        #: one FMI call per FMU, type and direction per communication point
        #: (False: one call per value, the plain reading of the schedule; same
        #: results to the last bit, tested)
        self.batched = batched
        #: run each step through a binary's hm440_batch when one exports it
        #: (only with batched; the generated Python exchange otherwise)
        self.native = native
        self._plans = {}
        self.fmus = {}
        self.md = {}
        self.vars = {}
        self._dirs = []
        #: instance -> "instantiated", "terminated" or "failed" (the last FMI
        #: call failed: only fmi2Reset or fmi2FreeInstance are allowed)
        self._state = {}
        self.messages = _MESSAGES
        try:
            self._load()
            self._check_connections()
            self.order = self._order()
        except BaseException:
            self.close()  # no instance or extracted folder left behind
            raise

    # -- loading and checks ----------------------------------------------
    def _load(self):
        for comp in self.sys.components:
            path = self.sys.fmu_path(comp)
            try:
                md = read_model_description(str(path))
            except Exception as e:  # fmpy's ValidationError, a bad zip, ...
                raise MasterError(f"component {comp}: {path.name} is not a loadable FMU: "
                                  f"{type(e).__name__}: {e}") from None
            d = extract(str(path), unzipdir=tempdirs.make("fmu"))
            self._dirs.append(d)
            f = FMU2Slave(guid=md.guid, unzipDirectory=d,
                          modelIdentifier=md.coSimulation.modelIdentifier, instanceName=comp)
            _MESSAGES.pop(comp, None)
            if self.logging:
                _ECHO.add(comp)
            else:
                _ECHO.discard(comp)
            f.instantiate(callbacks=callbacks(), loggingOn=True)
            self.fmus[comp] = f
            self._state[comp] = "instantiated"
            self.md[comp] = md
            self.vars[comp] = {v.name: v for v in md.modelVariables}

    def _var(self, comp, name, kind):
        if comp not in self.vars:
            raise MasterError(f"connection names unknown component {comp!r}")
        v = self.vars[comp].get(name)
        if v is None:
            raise MasterError(f"{comp}.{name}: no such variable in {comp}'s FMU")
        con = self.sys.components[comp]["connectors"].get(name)
        if con is None:
            raise MasterError(f"{comp}.{name}: no such connector in the SSD")
        if con["kind"] != kind or v.causality != kind:
            raise MasterError(f"{comp}.{name} is a {v.causality}, used as an {kind}")
        if con["type"] and con["type"] != v.type:
            raise MasterError(f"{comp}.{name}: connector type {con['type']} but the FMU "
                              f"variable is {v.type}")
        if v.type == "Real" and con["unit"] and v.unit and con["unit"] != v.unit:
            raise MasterError(f"{comp}.{name}: connector unit {con['unit']} but the FMU "
                              f"variable has {v.unit}")
        return v

    def _check_connections(self):
        seen = {}
        self.links = []
        for a, b, c, d in self.sys.connections:
            va = self._var(a, b, "output")
            vc = self._var(c, d, "input")
            if va.type != vc.type:
                raise MasterError(f"{a}.{b} ({va.type}) -> {c}.{d} ({vc.type}): type mismatch")
            if va.type == "Real" and (va.unit or "") != (vc.unit or ""):
                raise MasterError(f"{a}.{b} ({va.unit}) -> {c}.{d} ({vc.unit}): unit mismatch")
            if (c, d) in seen:
                raise MasterError(f"{c}.{d} has two inbound connections")
            seen[(c, d)] = (a, b)
            self.links.append(((a, va), (c, vc)))
        self.source_of = {(c, vc.name): (a, va) for (a, va), (c, vc) in self.links}
        self.connected_outputs = {(a, va.name) for (a, va), _ in self.links}

    def _input_deps(self):
        """[(comp, output name, [input variables it depends on directly])]:
        the declared dependencies; all inputs where none are declared."""
        out = []
        for comp, md in self.md.items():
            for u in md.outputs:
                ins = [d for d in (u.dependencies or []) if d.causality == "input"] \
                    if u.dependencies is not None else [
                        x for x in md.modelVariables if x.causality == "input"]
                out.append((comp, u.variable.name, ins))
        return out

    def _order(self):
        """Evaluation order of (component, output) and (component, input) nodes
        along direct-feedthrough dependencies; an algebraic loop is an error."""
        deps = {}
        for comp, name, ins in self._input_deps():
            deps[("out", comp, name)] = [("in", comp, d.name) for d in ins]
        for (c, name), (a, va) in self.source_of.items():
            deps[("in", c, name)] = [("out", a, va.name)]
        order, state = [], {}

        def visit(n, path):
            s = state.get(n)
            if s == 1:
                return
            if s == 0:
                loop = path[path.index(n):] + [n]
                raise MasterError("algebraic loop among feedthrough outputs: " + " -> ".join(
                    f"{x[1]}.{x[2]}" for x in loop))
            state[n] = 0
            for m in deps.get(n, []):
                visit(m, path + [n])
            state[n] = 1
            order.append(n)

        for n in sorted(deps):
            visit(n, [])
        return order

    # -- values -------------------------------------------------------------
    def get(self, comp, v):
        f = self.fmus[comp]
        try:
            if v.type == "Real":
                return f.getReal([v.valueReference])[0]
            if v.type == "Integer":
                return f.getInteger([v.valueReference])[0]
            if v.type == "Boolean":
                return f.getBoolean([v.valueReference])[0]
            return f.getString([v.valueReference])[0]
        except FMICallException as e:
            self._failed(comp, f"fmi2Get{v.type} of {v.name}", None, e)

    def set(self, comp, v, value):
        f = self.fmus[comp]
        try:
            if v.type == "Real":
                f.setReal([v.valueReference], [float(value)])
            elif v.type == "Integer":
                f.setInteger([v.valueReference], [int(value)])
            elif v.type == "Boolean":
                f.setBoolean([v.valueReference], [bool(value)])
            else:
                f.setString([v.valueReference], [str(value)])
        except FMICallException as e:
            self._failed(comp, f"fmi2Set{v.type} of {v.name} = {value!r}", None, e)

    def propagate(self, outputs=()) -> dict:
        """Exchange values at a communication point; returns every value read,
        {(component, output): value}.  ``outputs``: [(component, variable)]
        also to be read (for recording): under Jacobi with the connected ones,
        before any input is set (so the record holds what was delivered);
        under Gauss-Seidel after the propagation."""
        if self.batched:
            return self._run_plan(tuple((c, v.name) for c, v in outputs))
        if self.schedule == "jacobi":
            values = {(a, va.name): self.get(a, va) for (a, va), _ in self.links}
            for c, v in outputs:
                if (c, v.name) not in values:
                    values[(c, v.name)] = self.get(c, v)
            for (a, va), (c, vc) in self.links:
                self.set(c, vc, values[(a, va.name)])
            return values
        values = {}
        for kind, comp, name in self.order:
            if kind == "out":
                if (comp, name) in self.connected_outputs:
                    values[(comp, name)] = self.get(comp, self.vars[comp][name])
            elif (comp, name) in self.source_of:
                a, va = self.source_of[(comp, name)]
                self.set(comp, self.vars[comp][name], values[(a, va.name)])
        for c, v in outputs:
            if (c, v.name) not in values:
                values[(c, v.name)] = self.get(c, v)
        return values

    # -- batched exchange ------------------------------------------------------
    def _failed(self, comp, call, status, cause=None):
        """Raise the MasterError of a failed FMI call: the FMU, the call, its
        status (or fmpy's exception ``cause``) and the FMU's last messages;
        the FMU is in error from here."""
        self._state[comp] = "failed"
        why = "; ".join(self.messages.get(comp, [])[-3:])
        what = f"returned status {status}" if cause is None else f"failed ({cause})"
        raise MasterError(f"{comp}: {call} {what}" + (f": {why}" if why else "")) from cause

    def _group(self, kind, items):
        """[(key, source)] -> one _Batch per FMU and type (in first-seen order)."""
        by = {}
        for key, src in items:
            comp = key[0]
            typ = self.vars[comp][key[1]].type
            by.setdefault((comp, typ), []).append((key, src))
        return [_Batch(self, comp, kind, typ, [k for k, _ in its],
                       [s_ for _, s_ in its] if kind == "set" else None)
                for (comp, typ), its in by.items()]

    def _feedthrough(self):
        """{(comp, output): {(comp, input)}}: the connected inputs each output
        depends on directly (declared dependencies; all inputs if undeclared)."""
        return {(comp, name): {(comp, d.name) for d in ins if (comp, d.name) in self.source_of}
                for comp, name, ins in self._input_deps()}

    def _plan(self, record):
        """The batches of one communication point (cached per schedule and
        recorded outputs).  Jacobi: every get, then every set.  Gauss-Seidel:
        in rounds along the feedthrough dependencies: the outputs (connected
        or recorded; recorded-only ones once their FMU's inputs are set, or
        with its first outputs when they depend on no input) whose inputs
        are all set, then the inputs whose sources are read,
        until all are exchanged; inputs that no output depends on are set
        with a set of the same FMU and type once their sources are read, or
        else last, together."""
        key = (self.schedule, record)
        if key in self._plans:
            return self._plans[key]
        sets = [((c, vc.name), (a, va.name)) for (a, va), (c, vc) in self.links]
        gets = list(dict.fromkeys((a, va.name) for (a, va), _ in self.links))
        if self.schedule == "jacobi":
            gets += [k for k in record if k not in set(gets)]
            plan = self._group("get", [(k, None) for k in gets]) + self._group("set", sets)
        else:
            deps = self._feedthrough()
            # recorded outputs join the rounds too: each is read with its FMU's
            # other outputs once all of that FMU's inputs are set (as late as
            # an unbatched record, and no evaluation is spent on outputs that
            # a later set would make stale)
            connected = set(gets)
            gets += [k for k in record if k not in connected]
            # inputs no output depends on directly: set once, at the end of
            # the point (nothing read before depends on them)
            needed = set().union(*deps.values()) if deps else set()
            late = [(k, src) for k, src in sets if k not in needed]
            sets = [(k, src) for k, src in sets if k in needed]
            inputs_of = {}
            for k, _ in sets:
                inputs_of.setdefault(k[0], set()).add(k)
            # (one that depends on no input is read with its FMU's first
            # outputs: the same value at any time of the point)
            first = {g[0] for g in connected if not deps.get(g)}
            for g in gets:
                if g not in connected:
                    own = deps.get(g)
                    deps[g] = set() if own is not None and not own and g[0] in first \
                        else inputs_of.get(g[0], set())
            done_get, done_set, plan = set(), set(), []
            while len(done_get) < len(gets) or len(done_set) < len(sets):
                ready_g = [g for g in gets if g not in done_get and deps.get(g, set()) <= done_set]
                avail = done_get | set(ready_g)
                ready_s = [(k, src) for k, src in sets if k not in done_set and src in avail]
                if not ready_g and not ready_s:  # _order refuses loops; never here
                    raise MasterError("no exchange order (algebraic loop)")
                # a late input whose source is read joins a set its FMU gets of
                # the same type in this round (no call more; its FMU then has
                # all its inputs before it is read or stepped)
                joined = {(k[0], self.vars[k[0]][k[1]].type) for k, _ in ready_s}
                ready_late = [(k, src) for k, src in late if src in avail
                              and (k[0], self.vars[k[0]][k[1]].type) in joined]
                late = [item for item in late if item not in ready_late]
                plan += self._group("get", [(g, None) for g in ready_g])
                plan += self._group("set", ready_s + ready_late)
                done_get |= set(ready_g)
                done_set |= {k for k, _ in ready_s}
            plan += self._group("set", late)
        self._plans[key] = plan
        return plan

    def _link(self, plan, record):
        """The exchange of one communication point as one generated function
        of t: the plan's calls in order on raw ctypes function pointers
        (no argument conversion), each set's values copied from the buffer
        of the get that fetched them, and the row [t, outputs...] built from
        the buffers (the values exchanged).  None when a batch is not
        numeric (strings: the dict path)."""
        if any(b.typ not in _CTYPES for b in plan):
            return None
        ns = {"fail": self._failed}
        lines = ["def exchange(t):"]
        where = {}
        for k, b in enumerate(plan):
            raw = b.f.dll[f"fmi2{b.kind.capitalize()}{b.typ}"]  # a new pointer: argtypes None
            raw.restype = ctypes.c_int
            ns.update({f"F{k}": raw, f"C{k}": ctypes.c_void_p(b.cf), f"V{k}": b.vr,
                       f"N{k}": ctypes.c_size_t(b.n), f"B{k}": b.buf,
                       f"L{k}": (b.comp, f"fmi2{b.kind.capitalize()}{b.typ}")})
            if b.kind == "set":
                for i, src in enumerate(b.sources):
                    j, m = where[src]
                    lines.append(f"    B{k}[{i}] = B{j}[{m}]")
            lines.append(f"    st = F{k}(C{k}, V{k}, N{k}, B{k})")
            lines.append("    if st > 1:")
            lines.append(f"        fail(*L{k}, st)")
            if b.kind == "get":
                for i, key in enumerate(b.keys):
                    where[key] = (k, i)
        cols = []
        for key in record:
            j, m = where[key]
            cols.append(f"B{j}[{m}]" if plan[j].typ == "Real" else f"float(B{j}[{m}])")
        lines.append("    return [t, " + ", ".join(cols) + "]")
        exec(compile("\n".join(lines) + "\n", "<hm440 master exchange>", "exec"), ns)
        return ns["exchange"]

    def _runner(self):
        """hm440_batch of the first FMU binary that exports it, or None.
        When every FMU of the system exports it (all are ours), it is called
        with the GIL held (a PYFUNCTYPE prototype): our FMUs' calls into
        Python then take a GIL this thread has, no hand-over at each of them
        (other Python threads still run while the FMUs' Python runs: the
        interpreter's switch interval applies there as anywhere).  With a
        third-party FMU in the system the GIL is released for the call, as
        ctypes calls any C function (such an FMU may wait for threads of its
        own that need it)."""
        addrs = []
        for f in self.fmus.values():
            try:
                addrs.append(ctypes.cast(f.dll.hm440_batch, ctypes.c_void_p).value)
            except AttributeError:
                addrs.append(None)
        found = [a for a in addrs if a]
        if not found:
            return None
        make = ctypes.PYFUNCTYPE if len(found) == len(addrs) else ctypes.CFUNCTYPE
        proto = make(ctypes.c_int, ctypes.c_void_p, ctypes.c_size_t, ctypes.c_double,
                     ctypes.c_double, ctypes.POINTER(ctypes.c_int32))
        return proto(found[0])

    def _native(self, plan, record, runner):
        """One communication point as operations for ``hm440_batch`` (see
        fmu/c/hm440fmi2.c): the plan's calls in order, each set's values
        copied from the buffer of the get that fetched them, the row
        [t, outputs...] written into a double array, then every fmi2DoStep.
        Returns ``point(t, step)``: the row as a list (the steps taken when
        ``step``); a failed call raises as the Python exchange does (a row
        whose exchange completed is passed to ``emit_failed`` first).  None
        when a batch is not numeric."""
        if any(b.typ not in _CTYPES for b in plan):
            return None
        ops, labels, where = [], [], {}

        def addr(buf, i, typ):
            return ctypes.addressof(buf) + i * ctypes.sizeof(_CTYPES[typ])

        for k, b in enumerate(plan):
            kind = f"fmi2{b.kind.capitalize()}{b.typ}"
            fn = ctypes.cast(b.f.dll[kind], ctypes.c_void_p).value
            if b.kind == "set":
                for i, src in enumerate(b.sources):
                    j, m = where[src]
                    ops.append((_HB_COPY8 if b.typ == "Real" else _HB_COPY4, None, None, None,
                                0, addr(b.buf, i, b.typ), addr(plan[j].buf, m, b.typ)))
                    labels.append(None)
            ops.append((_HB_GET if b.kind == "get" else _HB_SET, fn, b.cf, ctypes.addressof(b.vr),
                        b.n, ctypes.addressof(b.buf), None))
            labels.append((b.comp, kind))
            if b.kind == "get":
                for i, key in enumerate(b.keys):
                    where[key] = (k, i)
        row = (ctypes.c_double * (len(record) + 1))()
        ops.append((_HB_TIME, None, None, None, 0, ctypes.addressof(row), None))
        labels.append(None)
        for c, key in enumerate(record, start=1):
            j, m = where[key]
            typ = plan[j].typ
            ops.append((_HB_COPY8 if typ == "Real" else _HB_INT2DBL, None, None, None, 0,
                        addr(row, c, "Real"), addr(plan[j].buf, m, typ)))
            labels.append(None)
        n_point = len(ops)
        for comp, f in self.fmus.items():
            ops.append((_HB_STEP, ctypes.cast(f.dll.fmi2DoStep, ctypes.c_void_p).value,
                        f.component, None, 0, None, None))
            labels.append((comp, "fmi2DoStep"))
        arr = (_HBOp * len(ops))(*[_HBOp(op, 0, fn, cf, vr, n, a, b_)
                                  for op, fn, cf, vr, n, a, b_ in ops])
        st = ctypes.c_int32()
        keep = (plan, row, arr)  # the buffers the operations point into
        values = memoryview(row).cast("B").cast("d")  # (tolist: one C loop)
        st_ref, n_all, n_ex, h = ctypes.byref(st), ctypes.c_size_t(len(ops)), \
            ctypes.c_size_t(n_point), self.h

        def point(t, step, emit_failed=None):
            i = runner(arr, n_all if step else n_ex, t, h, st_ref)
            if i < 0:
                return values.tolist()
            comp, call = labels[i]
            if i >= n_point:  # a step failed: the point's row is complete
                if emit_failed is not None:
                    emit_failed(values.tolist())
                self._failed(comp, f"{call} at t = {t:.6f} s", st.value)
            self._failed(comp, call, st.value)

        point.keep = keep
        return point

    def _run_plan(self, record) -> dict:
        values = {}
        for batch in self._plan(record):
            batch(values)
        return values

    def apply_parameters(self):
        """Component-level bindings, then system-level ones ("comp.name"), which
        win (SSP: a higher level wins; a later binding at one level wins), then
        the master's own ``overrides`` ({"comp.name": value}), which win over
        both (a name that matches no variable is an error there)."""
        values = {}
        for comp, c in self.sys.components.items():
            for b in c["bindings"]:
                for name, val in b.items():
                    values[(comp, name)] = val
        for b in self.sys.system_bindings:
            for name, val in b.items():
                comp, _, var = name.partition(".")
                if comp in self.sys.components:
                    values[(comp, var)] = val
        for key, val in self.overrides.items():
            comp, _, var = key.partition(".")
            v = self.vars.get(comp, {}).get(var)
            if v is None or v.causality not in ("parameter", "input"):
                raise MasterError(f"override {key}: no such parameter or input")
            values[(comp, var)] = (v.type, val, None)
        for (comp, name), (kind, val, unit) in values.items():
            v = self.vars[comp].get(name)
            if v is None or v.variability == "constant" or v.initial not in (None, "exact", "approx"):
                continue  # unmatched names are ignored (SSP)
            if v.causality not in ("parameter", "input"):
                continue
            if v.type == "Real" and unit and v.unit and unit != v.unit:
                raise MasterError(f"parameter {comp}.{name}: unit {unit} but the FMU has {v.unit}")
            self.set(comp, v, val)

    # -- run ---------------------------------------------------------------
    def outputs(self):
        """[(component, variable)] of every output, in column order."""
        return [(comp, v) for comp, md in self.md.items() for v in md.modelVariables
                if v.causality == "output"]

    def columns(self, record=True) -> list[str]:
        """The column names of a run with ``record`` (see :meth:`recorded`)."""
        return ["time"] + [f"{c}.{v.name}" for c, v in self.recorded(record)]

    def recorded(self, record=True):
        """[(component, variable)] that a run with ``record`` records: every
        output (True), none (False), or the outputs named in ``record`` (an
        iterable of column names "component.variable", in that order)."""
        if record is True:
            return self.outputs()
        if record is False or record is None:
            return []
        if isinstance(record, str):
            raise MasterError("record: a list of column names, not one string")
        by_name = {f"{c}.{v.name}": (c, v) for c, v in self.outputs()}
        names = list(record)
        unknown = [n for n in names if n not in by_name]
        if unknown:
            raise MasterError(f"record: no such output {', '.join(map(repr, unknown))} "
                              f"(outputs are {', '.join(by_name)})")
        twice = sorted({n for n in names if names.count(n) > 1})
        if twice:
            raise MasterError(f"record: {', '.join(twice)} named more than once")
        return [by_name[n] for n in names]

    def run(self, stop_time: float | None = None, progress=None, record=True, sink=None):
        """Initialize and step to stop_time.  Returns (columns, rows); with
        ``sink`` (``.row(values)``, e.g. :class:`hm440.results.CsvSink`, or
        a function of the column names that makes one once initialization has
        succeeded) each row goes there as it is recorded and ``rows`` is
        empty, so memory does not grow with the stop time; on a failed step
        the rows up to it are in the sink when MasterError is raised.  ``record``: every output
        (True, the default), none (False: ``rows`` stays empty), or the
        column names listed ("component.variable", in that order, after
        time):
        an output neither connected nor recorded is not read, so an FMU
        evaluates it only when it must (see :meth:`recorded`)."""
        t0 = self.sys.start_time or 0.0
        t_stop = stop_time if stop_time is not None else self.sys.stop_time
        if t_stop is None or not t0 < t_stop < math.inf:  # (NaN fails too)
            raise MasterError(f"stop time must be finite and after the start time {t0:g} s, "
                              f"got {t_stop!r}")
        n = int(round((t_stop - t0) / self.h))
        outputs = self.recorded(record)
        columns = self.columns(record)
        record = record is not False and record is not None
        rows = []
        if not self.fmus:
            raise MasterError("this master is closed: make a new one")
        self._reset()
        try:
            for comp, f in self.fmus.items():
                self._call(comp, "fmi2SetupExperiment", f.setupExperiment, startTime=t0,
                           stopTime=t_stop)
            self.apply_parameters()
            for comp, f in self.fmus.items():
                self._call(comp, "fmi2EnterInitializationMode", f.enterInitializationMode)
            # initialization solves the exchange in dependency order under
            # either schedule (one Jacobi pass would start the FMUs from each
            # other's start values)
            schedule, self.schedule = self.schedule, "gauss-seidel"
            try:
                self.propagate()
            finally:
                self.schedule = schedule
            for comp, f in self.fmus.items():
                self._call(comp, "fmi2ExitInitializationMode", f.exitInitializationMode)
            if callable(sink) and not hasattr(sink, "row"):
                # a factory: the sink is made once every FMU has accepted its
                # parameters and initialized (an existing result stays as it
                # is until then)
                sink = sink(columns)
            emit = sink.row if sink is not None else rows.append
            next_report = 1.0
            keys = tuple((c, v.name) for c, v in outputs) if record else ()
            exchange = point = None
            if self.batched:
                runner = self._runner() if self.native else None
                if runner is not None:
                    point = self._native(self._plan(keys), keys, runner)
                if point is None:
                    exchange = self._link(self._plan(keys), keys)
            steps = [(comp, f.dll.fmi2DoStep, f.component) for comp, f in self.fmus.items()]
            h = self.h
            failed_row = emit if record else None
            for k in range(n + 1):
                t = t0 + k * h
                if point is not None:  # the whole point (exchange, record, steps) in one call
                    row = point(t, k < n, failed_row)
                    if record:
                        emit(row)
                else:
                    if exchange is not None:
                        row = exchange(t)
                        if record:
                            emit(row)
                    else:
                        values = self.propagate(outputs if record else ())
                        if record:
                            # the values exchanged, not a second read (a read after the
                            # inputs were set can differ from what was delivered)
                            emit([t] + [float(values[(c, v.name)]) for c, v in outputs])
                    for comp, do_step, cf in steps if k < n else ():
                        st = do_step(cf, t, h, 1)
                        if st > 1:
                            self._failed(comp, f"fmi2DoStep at t = {t:.6f} s", st)
                if k == n:
                    break
                if progress and t - t0 >= next_report:
                    progress(t, n, k)
                    next_report += 1.0
            for comp, f in self.fmus.items():
                self._call(comp, "fmi2Terminate", f.terminate)
                self._state[comp] = "terminated"
        except BaseException:
            for comp in self.fmus:  # an FMI call raised: its state is unknown
                if self._state[comp] != "terminated":
                    self._state[comp] = "failed"
            raise
        return columns, rows

    def _call(self, comp, name, fn, *args, **kw):
        """An fmpy call whose failure becomes a MasterError naming the FMU,
        the call and the FMU's last messages."""
        try:
            fn(*args, **kw)
        except FMICallException as e:
            self._failed(comp, name, None, e)

    def _reset(self):
        """Back to the instantiated state before a (further) run."""
        for comp, f in self.fmus.items():
            if self._state[comp] != "instantiated":
                self._call(comp, "fmi2Reset", f.reset)
                self._state[comp] = "instantiated"

    def close(self):
        """Free every instance and remove the extracted FMUs; idempotent.  Every instance is freed
        even when one call fails; the failures are then raised together as
        one MasterError (when no other exception is on its way: see
        __exit__)."""
        problems = []
        for comp, f in self.fmus.items():
            # fmi2FreeInstance is allowed in every state but a fatal one (FMI
            # 2.0, 4.2.4): a run that stopped in error is freed without a
            # fmi2Terminate that its state no longer allows
            try:
                f.freeInstance()
            except Exception as e:  # keep freeing the others
                problems.append(f"{comp}: fmi2FreeInstance failed: {e}")
        self.fmus = {}
        self._state = {}
        for d in self._dirs:
            shutil.rmtree(d, ignore_errors=True)
        self._dirs = []
        if problems:
            raise MasterError("closing the FMUs: " + "; ".join(problems))

    def __enter__(self):
        return self

    def __exit__(self, exc_type, exc, tb):
        try:
            self.close()
        except MasterError:
            if exc_type is None:
                raise  # otherwise the error on its way is the one to report
        return False


def simulate(ssp_path, ssd: str | None = None, stop_time=None, step_size=None,
             schedule="gauss-seidel", progress=None, logging=False, sink=None, overrides=None):
    """Run an SSD of an .ssp with this master; (columns, rows) (rows empty
    with ``sink``: see :meth:`Master.run`)."""
    with System(ssp_path, ssd) as system, \
            Master(system, step_size=step_size, schedule=schedule, logging=logging,
                   overrides=overrides) as m:
        return m.run(stop_time=stop_time, progress=progress, sink=sink)
