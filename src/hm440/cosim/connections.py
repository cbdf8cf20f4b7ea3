"""The wiring of a system: its connections checked against the FMUs'
model descriptions (known components and connectors, output to input,
matching types and units, one source per input) and the evaluation order
along the declared direct feedthrough (an algebraic loop is an error)."""
from __future__ import annotations

from .system import MasterError


class Wiring:
    """``links`` [((out comp, variable), (in comp, variable))], ``source_of``
    {(in comp, name): (out comp, variable)}, ``connected_outputs`` and
    ``order`` (the propagation order of ("out"|"in", comp, name) nodes)."""

    def __init__(self, system, md: dict, vars_: dict):
        """``md``: {comp: fmpy model description}; ``vars_``: {comp: {name:
        variable}}."""
        self.system, self.md, self.vars = system, md, vars_
        self._check_connections()
        self.order = self._order()

    def _var(self, comp, name, kind):
        if comp not in self.vars:
            raise MasterError(f"connection names unknown component {comp!r}")
        v = self.vars[comp].get(name)
        if v is None:
            raise MasterError(f"{comp}.{name}: no such variable in {comp}'s FMU")
        con = self.system.components[comp]["connectors"].get(name)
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
        for a, b, c, d in self.system.connections:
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

    def feedthrough(self):
        """{(comp, output): {(comp, input)}}: the connected inputs each output
        depends on directly (declared dependencies; all inputs if undeclared)."""
        return {(comp, name): {(comp, d.name) for d in ins if (comp, d.name) in self.source_of}
                for comp, name, ins in self._input_deps()}
