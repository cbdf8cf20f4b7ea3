"""The parameter values a master sets before initialization: the SSD's
component-level bindings, then its system-level ones ("comp.name"), which win
(SSP: a higher level wins; a later binding at one level wins), then the
master's own overrides, which win over both."""
from __future__ import annotations

from .system import MasterError


def values(system, vars_, overrides) -> dict:
    """{(component, variable name): value} to set.  ``vars_``: {component:
    {name: fmpy variable}}; ``overrides``: {name: value}, the name
    "component.variable" or a variable name (see :func:`override_targets`),
    a text value parsed as the variable's type.  A binding that names no
    settable variable is ignored (SSP); an override that does is an error."""
    bound = {}
    for comp, c in system.components.items():
        for b in c["bindings"]:
            for name, val in b.items():
                bound[(comp, name)] = val
    for b in system.system_bindings:
        for name, val in b.items():
            comp, _, var = name.partition(".")
            if comp in system.components:
                bound[(comp, var)] = val
    for key, val in overrides.items():
        for comp, v in override_targets(vars_, key):
            bound[(comp, v.name)] = (v.type, typed(v, val, key), None)
    out = {}
    for (comp, name), (kind, val, unit) in bound.items():
        v = vars_[comp].get(name)
        if v is None or v.variability == "constant" or v.initial not in (None, "exact", "approx"):
            continue  # unmatched names are ignored (SSP)
        if v.causality not in ("parameter", "input"):
            continue
        if v.type == "Real" and unit and v.unit and unit != v.unit:
            raise MasterError(f"parameter {comp}.{name}: unit {unit} but the FMU has {v.unit}")
        out[(comp, name)] = val
    return out


def override_targets(vars_, key) -> list:
    """[(component, variable)] an override names: "component.variable", else
    every FMU's parameter or input of that name (a parameter that several FMUs
    carry, the vehicle mass of the plant and of the controller's model, is set
    in each)."""
    comp, _, var = key.partition(".")
    v = vars_.get(comp, {}).get(var)
    if v is not None and v.causality in ("parameter", "input"):
        return [(comp, v)]
    found = [(c, vs[key]) for c, vs in vars_.items()
             if key in vs and vs[key].causality in ("parameter", "input")]
    if not found:
        raise MasterError(f"{key}: no such parameter or input (give component.variable, e.g. "
                          "driveline.driveline.mass, or a variable name, e.g. driveline.mass)")
    return found


def typed(v, val, key):
    """An override's value as the variable's type: a text parsed (Booleans as
    true/false/1/0), a number or Boolean (from a parameter file) checked."""
    if not isinstance(val, str):
        ok = {"Real": isinstance(val, (int, float)), "Integer": isinstance(val, int),
              "Boolean": isinstance(val, bool)}.get(v.type, False) and \
            (v.type == "Boolean" or not isinstance(val, bool))
        if not ok:
            raise MasterError(f"{key} = {val!r}: not a {v.type}")
        return float(val) if v.type == "Real" else val
    if v.type == "String":
        return val
    text = val.strip()
    try:
        if v.type == "Real":
            return float(text)
        if v.type == "Integer":
            return int(text)
        return {"true": True, "1": True, "false": False, "0": False}[text.lower()]
    except (ValueError, KeyError):
        raise MasterError(f"{key} = {val!r}: not a {v.type}") from None
