"""Calibration files: FMU parameter values a calibrator edits, as TOML (or an
SSP parameter set, .ssv).

A TOML file names FMU parameters the way ``hm440 simulate --set`` does:
nested tables and keys joined with dots, a list for an array parameter
(``upshift_mph = [32.3, 52.8, 70.5]`` is ``upshift_mph[1]`` to ``[3]``)::

    [driveline]            # a name every FMU that has it takes: the plant's
    mass = 2000.0          # vehicle and the controller's model of it
    [controller.open_loop.profile_12]   # component "controller", then its variable
    rate = 4.5e6

``calibrations/thesis.toml`` is the thesis's calibration (the vehicle, the
shift map and lock-up schedule, the upshift points and the on-coming
pressure profiles), generated from :mod:`hm440.params` by ``hm440
ssp-sources``; ``hm440 build --calibration FILE`` writes a calibration into
the SSP packages' parameter sets, ``hm440 simulate --parameters FILE`` applies
one to a run without building anything.
"""
from __future__ import annotations

import math
import pathlib
import re
import tomllib

from lxml import etree

from .fmu import interfaces

#: the calibration's parameters: the FMU parameter name groups (prefixes) a
#: calibrator tunes; the driver (throttle, tip-out, brake) is the scenario's
CALIBRATED = ("driveline.", "shift_map.", "open_loop.upshift_mph", "open_loop.p_line",
              "open_loop.profile_")
#: the groups' headings in the TOML file
SECTIONS = {"driveline": "the vehicle: shaft, mass, tire, road load (thesis Appendix I)",
            "shift_map": "the shift map over throttle and vehicle speed, and the lock-up schedule",
            "open_loop": "the open-loop upshift points and the on-coming pressure profiles"}


class CalibrationError(ValueError):
    """A calibration file that cannot be read (the message names it)."""


def _flatten(table: dict, prefix: str = "") -> dict:
    out = {}
    for key, val in table.items():
        name = f"{prefix}{key}"
        if isinstance(val, dict):
            out.update(_flatten(val, name + "."))
        elif isinstance(val, list):
            for k, x in enumerate(val, start=1):
                out[f"{name}[{k}]"] = x
        else:
            out[name] = val
    return out


def _ssv_values(path: pathlib.Path) -> dict:
    from .cosim.ssp import NS, validate

    data = path.read_bytes()
    problems = validate(data, "ssv")
    if problems:
        raise CalibrationError(f"{path}: not an SSP 1.0 parameter set: {problems[0]}")
    out = {}
    for p in etree.fromstring(data).iter(f"{{{NS['ssv']}}}Parameter"):
        (v,) = [c for c in p if isinstance(c.tag, str)]
        kind, text = etree.QName(v).localname, v.get("value")
        out[p.get("name")] = {"Real": float, "Integer": int, "String": str,
                              "Boolean": lambda s: s in ("true", "1")}[kind](text)
    return out


def load(path) -> dict:
    """{parameter name: value} of a .toml or .ssv calibration file, in the
    file's order; CalibrationError naming the file otherwise."""
    path = pathlib.Path(path)
    try:
        if path.suffix == ".ssv":
            return _ssv_values(path)
        with open(path, "rb") as f:
            return _flatten(tomllib.load(f))
    except OSError as e:
        raise CalibrationError(f"{path}: {e.strerror or e}") from None
    except (tomllib.TOMLDecodeError, etree.XMLSyntaxError, ValueError) as e:
        if isinstance(e, CalibrationError):
            raise
        raise CalibrationError(f"{path}: {e}") from None


def targets(name: str) -> list:
    """[(component, Var)] the name sets, over the FMUs' interface tables, as
    the master resolves its overrides (:func:`hm440.cosim.parameters.override_targets`):
    a "component.variable", else every FMU's parameter of that name."""
    from .cosim.parameters import override_targets
    from .cosim.ssp import COMPONENTS
    from .cosim.system import MasterError

    tables = {c: {v.name: v for v in interfaces.ALL[fmu] if v.causality == "parameter"}
              for c, fmu in COMPONENTS.items()}
    try:
        return override_targets(tables, name)
    except MasterError:
        raise CalibrationError(f"{name}: no such parameter (give component.variable, e.g. "
                               "driveline.driveline.mass, or a parameter name, e.g. "
                               "driveline.mass)") from None


def by_component(values: dict) -> dict:
    """{component: {parameter: value}} of a calibration, each value checked
    against its parameter's type and range (CalibrationError naming it)."""
    out = {}
    for name, val in values.items():
        for comp, v in targets(name):
            ok, checked = interfaces.validator(v)(val)  # (the value, or why it is refused)
            if not ok:
                raise CalibrationError(f"{name} = {val!r}: {checked}")
            out.setdefault(comp, {})[v.name] = checked
    return out


def _groups() -> dict:
    """{table: {key: [Var]}} of the calibration's parameters (CALIBRATED),
    each once (the Driveline's, then the Controller's it does not have), in
    the file's order: by section, then table; an array's entries under one
    key."""
    seen, groups = set(), {}
    for fmu in ("Driveline", "Controller"):
        for v in interfaces.ALL[fmu]:
            if v.causality != "parameter" or not v.name.startswith(CALIBRATED) \
                    or v.name in seen:
                continue
            seen.add(v.name)
            m = re.fullmatch(r"(.*)\[(\d+)\]", v.name)
            table, _, key = (m.group(1) if m else v.name).rpartition(".")
            groups.setdefault(table, {}).setdefault(key, []).append(v)
    order = sorted(groups, key=lambda t: (list(SECTIONS).index(t.split(".")[0]), t))
    return {t: groups[t] for t in order}


def thesis() -> dict:
    """The thesis's calibration, {name: value} in the file's order (what
    :func:`template` writes: each calibrated parameter at its start value)."""
    return {v.name: v.start for keys in _groups().values() for vs in keys.values() for v in vs}


def _toml_value(x) -> str:
    if isinstance(x, bool):
        return "true" if x else "false"
    if isinstance(x, float):
        return repr(x) if math.isfinite(x) else ("inf" if x > 0 else "-inf")
    if isinstance(x, str):
        return '"' + x.replace("\\", "\\\\").replace('"', '\\"') + '"'
    return str(x)


def _short(v) -> str:
    """A parameter's description in a few words: its meaning without the
    group's context, entry numbers or range."""
    text = interfaces.describe(v).split(": ", 1)[-1]
    text = re.split(r" \(|; |\.\s", text, maxsplit=1)[0]
    return re.sub(r", entry \d+", "", text)


def template() -> str:
    """The thesis's calibration as a TOML file: every calibrated parameter of
    the Controller and the plant at its start value (hm440.params), with its
    description."""
    lines = ["# The thesis's calibration: the vehicle, the shift map and lock-up schedule,",
             "# the open-loop upshift points and the on-coming pressure profiles.",
             "# Generated from hm440.params by `hm440 ssp-sources`; edit a copy and use it with",
             "#   hm440 simulate SSP --parameters FILE ...   (a run, nothing rebuilt)",
             "#   hm440 build --calibration FILE             (the SSP packages' parameter sets)",
             "# A name is set in every FMU that has it (driveline.mass: the plant's vehicle",
             "# and the controller's model of it); units are the FMUs' (SI)."]
    for table, keys in _groups().items():
        lines.append("")
        if table in SECTIONS:
            lines.append(f"# {SECTIONS[table]}")
        lines.append(f"[{table}]")
        for key, vs in keys.items():
            desc = _short(vs[0])
            unit = vs[0].unit if vs[0].unit not in ("", "1") else ""
            unit = f" [{unit}]" if unit and unit not in desc else ""
            value = (_toml_value(vs[0].start) if len(vs) == 1 and "[" not in vs[0].name
                     else "[" + ", ".join(_toml_value(v.start) for v in vs) + "]")
            lines.append(f"{key} = {value}  # {desc}{unit}".rstrip(" #"))
    return "\n".join(lines) + "\n"
