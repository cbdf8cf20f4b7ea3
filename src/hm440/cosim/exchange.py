"""The exchange of one communication point: which values are read and set,
in which order, and the calls that do it.

:func:`plan` orders the point as batches, one fmi2Get<Type> or fmi2Set<Type>
of several values of one FMU each.  Jacobi: every get, then every set.
Gauss-Seidel: in rounds along the declared direct feedthrough: the outputs
whose inputs are all set, then the inputs whose sources are read, until all
are exchanged.

:class:`Point` runs a plan at every point through the master's C stepper
(one call per point: the exchange, the record and every fmi2DoStep), calling
the FMUs' FMI functions through their pointers, so it works for any FMU.
"""
from __future__ import annotations

import ctypes
from dataclasses import dataclass

import numpy as np

from . import stepper

def as_list(row) -> list:
    """A row (a :class:`Point`'s array, or a list) as a new list of floats."""
    return row.tolist() if isinstance(row, np.ndarray) else list(row)


def report_point(t0: float, h: float, n: int, k: int, second: float):
    """The point of a run's next progress report: the first k' >= k, k' < n
    (the last point is not reported), whose time t0 + k' h is ``second``
    seconds or more past t0; None when no point is."""
    while k < n and (t0 + k * h) - t0 < second:
        k += 1
    return k if k < n else None


#: the C type of each FMI type's values (fmi2Boolean is an int)
_CTYPE = {"Real": ctypes.c_double, "Integer": ctypes.c_int, "Boolean": ctypes.c_int}


@dataclass
class Batch:
    """One fmi2Get<Type> or fmi2Set<Type> of several values of one FMU."""
    comp: str
    kind: str  # "get" or "set"
    typ: str  # "Real", "Integer", "Boolean" or "String"
    keys: list  # [(comp, name)] read (get) or written (set)
    sources: list | None = None  # set: [(comp, name)] of the outputs whose values it writes


def _group(kind, items, type_of) -> list[Batch]:
    """[(key, source)] -> one Batch per FMU and type, in first-seen order."""
    by = {}
    for key, src in items:
        by.setdefault((key[0], type_of(key)), []).append((key, src))
    return [Batch(comp, kind, typ, [k for k, _ in its],
                  [s for _, s in its] if kind == "set" else None)
            for (comp, typ), its in by.items()]


def plan(schedule, links, deps, type_of, record=()) -> list[Batch]:
    """The batches of one point.

    ``links``: [((out comp, name), (in comp, name))]; ``deps``: {(comp,
    output): {(comp, input)}} the connected inputs each output depends on
    directly; ``type_of(key)``: a variable's FMI type; ``record``: outputs
    also read (each once its FMU's inputs are set: as late as an unbatched
    record, and no evaluation spent on outputs a later set makes stale)."""
    sets = [(dst, src) for src, dst in links]
    gets = list(dict.fromkeys(src for src, _ in links))
    if schedule == "jacobi":
        gets += [k for k in record if k not in set(gets)]
        return _group("get", [(k, None) for k in gets], type_of) + _group("set", sets, type_of)
    deps = dict(deps)
    connected = set(gets)
    gets += [k for k in record if k not in connected]
    # inputs no output depends on directly: set once, at the end of the point
    needed = set().union(*deps.values()) if deps else set()
    late = [(k, src) for k, src in sets if k not in needed]
    sets = [(k, src) for k, src in sets if k in needed]
    inputs_of = {}
    for k, _ in sets:
        inputs_of.setdefault(k[0], set()).add(k)
    # a recorded output that depends on no input is read with its FMU's first
    # outputs (the same value at any time of the point); others after all of
    # their FMU's inputs are set
    first = {g[0] for g in connected if not deps.get(g)}
    for g in gets:
        if g not in connected:
            own = deps.get(g)
            deps[g] = set() if own is not None and not own and g[0] in first \
                else inputs_of.get(g[0], set())
    done_get, done_set, out = set(), set(), []
    while len(done_get) < len(gets) or len(done_set) < len(sets):
        ready_g = [g for g in gets if g not in done_get and deps.get(g, set()) <= done_set]
        avail = done_get | set(ready_g)
        ready_s = [(k, src) for k, src in sets if k not in done_set and src in avail]
        if not ready_g and not ready_s:  # the master refuses loops; never here
            raise RuntimeError("no exchange order (algebraic loop)")
        # a late input whose source is read joins a set its FMU gets of the
        # same type in this round (no call more)
        joined = {(k[0], type_of(k)) for k, _ in ready_s}
        ready_late = [(k, src) for k, src in late
                      if src in avail and (k[0], type_of(k)) in joined]
        late = [item for item in late if item not in ready_late]
        out += _group("get", [(g, None) for g in ready_g], type_of)
        out += _group("set", ready_s + ready_late, type_of)
        done_get |= set(ready_g)
        done_set |= {k for k, _ in ready_s}
    return _merged(out + _group("set", late, type_of))


def _merged(batches) -> list[Batch]:
    """Each set joined to a later set of the same FMU and type when no get of
    that FMU comes between (no output it has can have read the inputs yet):
    one call instead of two, the same values set before the same reads."""
    out = list(batches)
    i = 0
    while i < len(out):
        b = out[i]
        if b.kind == "set":
            for j in range(i + 1, len(out)):
                c = out[j]
                if c.comp == b.comp and c.kind == "get":
                    break
                if c.comp == b.comp and c.kind == "set" and c.typ == b.typ:
                    out[j] = Batch(c.comp, "set", c.typ, b.keys + c.keys, b.sources + c.sources)
                    del out[i]
                    i -= 1
                    break
        i += 1
    return out


class Point:
    """A plan bound to the FMUs and run by the stepper (``stepper.c``):
    ``point(t, step)`` makes the point's exchange calls in order (and with
    ``step`` every FMU's fmi2DoStep from t over h) in one call and returns
    the row ``[t, recorded values...]``: a float64 array over the point's
    own memory, valid until its next call (copy what you keep).  The values of each type
    live in one array: a get writes into its slice, a set's buffer is
    gathered from it, the row is taken from it (the values exchanged, not a
    second read)."""

    def __init__(self, run, batches, fmus, vr_of, record, h, fail):
        """``run``: the stepper's function; ``fmus``: {comp: fmpy FMU2Slave};
        ``vr_of(key)``: a variable's value reference; ``record``: [(comp,
        name)] of the row; ``fail(comp, call, status)`` raises for a call
        whose status is above warning."""
        self.run, self.h, self.fail = run, h, fail
        size = {}
        for b in batches:
            if b.kind == "get":
                size[b.typ] = size.get(b.typ, 0) + len(b.keys)
        self.store = {typ: (_CTYPE[typ] * n)() for typ, n in size.items()}
        self.keep, ops, self.labels, where, fill = [], [], [], {}, dict.fromkeys(size, 0)
        for b in batches:
            fmu, ctype = fmus[b.comp], _CTYPE[b.typ]
            vr = self._array(ctypes.c_uint, [vr_of(k) for k in b.keys])
            fn = _address(fmu.dll[f"fmi2{b.kind.capitalize()}{b.typ}"])
            store = ctypes.addressof(self.store[b.typ]) if b.typ in self.store else None
            if b.kind == "get":
                for i, key in enumerate(b.keys):
                    where[key] = (b.typ, fill[b.typ] + i)
                dst = store + fill[b.typ] * ctypes.sizeof(ctype)
                fill[b.typ] += len(b.keys)
            else:
                buf = self._array(ctype, [0] * len(b.keys))
                idx = self._array(ctypes.c_longlong, [where[s][1] for s in b.sources])
                gather = stepper.OP_GATHER_REAL if b.typ == "Real" else stepper.OP_GATHER_INT
                ops.append(stepper.Op(gather, 0, None, None, None, len(b.keys),
                                      ctypes.addressof(buf), store, ctypes.addressof(idx), None))
                self.labels.append(None)
                dst = ctypes.addressof(buf)
            ops.append(stepper.Op(stepper.OP_GET if b.kind == "get" else stepper.OP_SET, 0, fn,
                                  _component(fmu), ctypes.addressof(vr), len(b.keys), dst, None,
                                  None, None))
            self.labels.append((b.comp, f"fmi2{b.kind.capitalize()}{b.typ}"))
        self.row = (ctypes.c_double * (len(record) + 1))()
        #: the row as an array over the same memory (no copy per point)
        self.view = np.frombuffer(self.row, dtype=np.float64)
        if record:  # (a point without a record writes no row)
            ops.append(stepper.Op(stepper.OP_TIME, 0, None, None, None, 1, None, None, None,
                                  None))
            self.labels.append(None)
        for typ in self.store:
            cols = [(pos, where[k][1]) for pos, k in enumerate(record, start=1)
                    if where[k][0] == typ]
            if cols:
                pos = self._array(ctypes.c_longlong, [c[0] for c in cols])
                idx = self._array(ctypes.c_longlong, [c[1] for c in cols])
                ops.append(stepper.Op(stepper.OP_ROW_REAL if typ == "Real" else stepper.OP_ROW_INT,
                                      0, None, None, None, len(cols), None,
                                      ctypes.addressof(self.store[typ]), ctypes.addressof(idx),
                                      ctypes.addressof(pos)))
                self.labels.append(None)
        self.n_exchange = len(ops)
        for comp, fmu in fmus.items():
            ops.append(stepper.Op(stepper.OP_STEP, 0, _address(fmu.dll.fmi2DoStep),
                                  _component(fmu), None, 0, None, None, None, None))
            self.labels.append((comp, "fmi2DoStep"))
        self.ops = (stepper.Op * len(ops))(*ops)
        self.status = ctypes.c_int()

    def _array(self, ctype, values):
        a = (ctype * max(len(values), 1))(*values)
        self.keep.append(a)  # (the operations point into it)
        return a

    def __call__(self, t: float, step: bool = False, emit_failed=None) -> list:
        n = len(self.ops) if step else self.n_exchange
        i = self.run.hm440_point(self.ops, n, t, self.h, self.row, ctypes.byref(self.status))
        if i < 0:
            return self.view
        if i >= self.n_exchange and emit_failed is not None:
            emit_failed(self.view)  # a step failed: the point's row is complete
        self.failed(i, t, self.status.value)

    def failed(self, i, t, status):
        """Raise (by ``fail``) for the failed operation ``i`` at time ``t``."""
        comp, call = self.labels[i]
        if i >= self.n_exchange:
            call = f"{call} at t = {t:.6f} s"
        self.fail(comp, call, status)


class Run:
    """The points of a run, many in one call of the stepper
    (``hm440_points``): ``point`` for a point whose row is kept, ``bare``
    (the exchange without the record) for one whose row is not, each kept
    row written straight into the sink's block of rows.  The points k = 0
    .. n at t0 + k h; all but the last step."""

    #: points run in one call at most (between two calls the master's
    #: Python runs: the progress report, the sink's flush)
    CALL = 4096

    def __init__(self, point, bare, t0, n):
        self.point, self.bare, self.t0, self.n = point, bare, t0, n
        self.p = stepper.Points(ctypes.addressof(point.ops), point.n_exchange, len(point.ops),
                                ctypes.addressof(bare.ops), bare.n_exchange, len(bare.ops),
                                t0, point.h, n, None, 0, 0, 0, 0)
        self.done = stepper.Done()

    def __call__(self, sink=None, progress=None):
        """Run every point.  ``sink``: None (nothing recorded) or one with
        ``free()`` -> (block, offered, every): a float64 array (columns,
        rows free) with contiguous columns, the count of points offered so
        far and its keep rule (a point is kept when its count % every is 0),
        and ``took(points, rows)``: that many points offered, the first
        ``rows`` rows of the block written.  ``progress(t, n, k)`` after
        the first point at or past each whole simulated second."""
        h, n, second = self.point.h, self.n, 1.0
        k, report = 0, report_point(self.t0, h, n, 0, second) if progress else None
        while k <= n:
            end = min(n + 1, k + self.CALL)
            if report is not None:  # (a call ends with the point reported)
                end = min(end, report + 1)
            k += self._call(k, end, sink)
            if report is not None and k > report:
                progress(self.t0 + report * h, n, report)
                second += 1.0
                report = report_point(self.t0, h, n, k, second)

    def _call(self, k, end, sink):
        p, d = self.p, self.done
        if sink is None:
            p.rows, p.room, p.every = None, 0, 0
        else:
            block, p.offered, p.every = sink.free()
            if block.dtype != np.float64 or block.strides[1] != 8:
                raise ValueError("a sink's block: float64 with contiguous columns")
            p.rows, p.col_stride, p.room = block.ctypes.data, block.strides[0] // 8, block.shape[1]
        self.point.run.hm440_points(ctypes.byref(p), k, end, ctypes.byref(d))
        failed = d.failed_op >= 0
        if sink is not None:
            sink.took(d.offered, d.rows)
        if not failed and d.points == 0:  # (a sink whose block has no room)
            raise ValueError("a sink's block lent with no free row")
        if failed:
            (self.bare if d.failed_bare else self.point).failed(
                d.failed_op, self.t0 + (k + d.points) * self.point.h, d.status)
        return d.points


def _address(fn) -> int:
    return ctypes.cast(fn, ctypes.c_void_p).value


def _component(fmu) -> int:
    c = fmu.component
    return c.value if hasattr(c, "value") else c
