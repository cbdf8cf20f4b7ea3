"""The exchange of one communication point: which values are read and set,
in which order, and the calls that do it.

:func:`plan` orders the point as batches, one fmi2Get<Type> or fmi2Set<Type>
of several values of one FMU each.  Jacobi: every get, then every set.
Gauss-Seidel: in rounds along the declared direct feedthrough: the outputs
whose inputs are all set, then the inputs whose sources are read, until all
are exchanged.

:class:`Exchange` runs a plan at every point: the values of each type in one
array, a get writing into its slice, a set gathering its values from it, the
record taken from it (the values exchanged, not a second read).  It calls
the FMUs' fmi2Get/Set functions through ctypes, so it works for any FMU.
"""
from __future__ import annotations

import ctypes
from dataclasses import dataclass

import numpy as np

#: the arrays each FMI type's values live in (fmi2Boolean is an int)
_DTYPE = {"Real": np.float64, "Integer": np.int32, "Boolean": np.int32}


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
    return out + _group("set", late, type_of)


class _Call:
    """One batch bound to its FMU: the value references and the slice of the
    values it reads or writes, the FMU's function as a raw ctypes pointer."""

    def __init__(self, batch: Batch, fmu, vrs, values, at, src):
        self.batch = batch
        self.name = f"fmi2{batch.kind.capitalize()}{batch.typ}"
        self.fmu = fmu
        self.vr = (ctypes.c_uint * len(vrs))(*vrs)
        self.n = ctypes.c_size_t(len(vrs))
        if batch.typ == "String":
            self.values, self.at, self.src = values, at, src
            return
        self.fn = fmu.dll[self.name]  # a pointer of our own: no argument conversion
        self.fn.restype = ctypes.c_int
        self.cf = ctypes.c_void_p(fmu.component)
        if batch.kind == "get":
            self.buf = values[at:at + len(vrs)]  # a view: the get writes into the values
        else:
            self.buf = np.zeros(len(vrs), dtype=values.dtype)
            self.values, self.src = values, np.array(src, dtype=np.intp)
        self.ptr = ctypes.c_void_p(self.buf.ctypes.data)

    def __call__(self) -> int:
        if self.batch.typ == "String":  # fmpy's own conversion of strings
            if self.batch.kind == "get":
                self.values[self.at:self.at + len(self.vr)] = self.fmu.getString(list(self.vr))
            else:
                self.fmu.setString(list(self.vr), [self.values[i] for i in self.src])
            return 0
        if self.batch.kind == "set":
            np.take(self.values, self.src, out=self.buf)
        return self.fn(self.cf, self.vr, self.n, self.ptr)


class Exchange:
    """A plan bound to the FMUs: ``exchange(t)`` makes the point's calls in
    order and returns the row ``[t, recorded values...]`` (floats)."""

    def __init__(self, batches, fmus, vr_of, record, fail):
        """``fmus``: {comp: fmpy FMU2Slave}; ``vr_of(key)``: a variable's
        value reference; ``record``: [(comp, name)] of the row; ``fail(comp,
        call, status)``: raises for a call whose status is above warning."""
        size = {}
        for b in batches:
            if b.kind == "get":
                size[b.typ] = size.get(b.typ, 0) + len(b.keys)
        self.values = {typ: [None] * n if typ == "String" else np.zeros(n, dtype=_DTYPE[typ])
                       for typ, n in size.items()}
        where, fill, self.calls = {}, dict.fromkeys(size, 0), []
        for b in batches:
            vals = self.values.get(b.typ)
            if b.kind == "get":
                for i, key in enumerate(b.keys):
                    where[key] = (b.typ, fill[b.typ] + i)
                call = _Call(b, fmus[b.comp], [vr_of(k) for k in b.keys], vals, fill[b.typ], None)
                fill[b.typ] += len(b.keys)
            else:
                call = _Call(b, fmus[b.comp], [vr_of(k) for k in b.keys], vals, 0,
                             [where[s][1] for s in b.sources])
            self.calls.append(call)
        self.fail = fail
        #: the row's columns by type: (positions in the row, indices in the values)
        self.columns = {}
        for pos, key in enumerate(record, start=1):
            typ, i = where[key]
            self.columns.setdefault(typ, ([], []))
            self.columns[typ][0].append(pos)
            self.columns[typ][1].append(i)
        self.columns = {typ: (np.array(pos, dtype=np.intp), np.array(idx, dtype=np.intp))
                        for typ, (pos, idx) in self.columns.items()}
        self.width = len(record) + 1

    def __call__(self, t: float) -> list:
        for call in self.calls:
            st = call()
            if st > 1:
                self.fail(call.batch.comp, call.name, st)
        row = np.empty(self.width)
        row[0] = t
        for typ, (pos, idx) in self.columns.items():
            vals = self.values[typ]
            row[pos] = vals[idx] if typ != "String" else [float(vals[i]) for i in idx]
        return row.tolist()
