"""The generated part of docs/fmus.md: one interface table per FMU, from
:mod:`.interfaces` (``hm440 docs`` rewrites it; a test checks it is current)."""
from __future__ import annotations

from . import interfaces

BEGIN = "<!-- BEGIN GENERATED INTERFACE TABLES (hm440 docs) -->"
END = "<!-- END GENERATED INTERFACE TABLES -->"


def _start(v):
    if v.start is None:
        return ""
    if isinstance(v.start, float):
        return f"{v.start:.6g}"
    return str(v.start)


def _range(v) -> str:
    if v.causality == "output":
        lo, hi = interfaces.bounds(v)
    else:
        kind, lo, hi = interfaces.checker(v)
        if kind == "choice":
            return " / ".join(f"`{c}`" for c in lo)
        if kind != "range":
            return ""
    if lo is None and hi is None:
        return ""
    lo = "" if lo is None or lo == -float("inf") else f"{lo:g}"
    hi = "" if hi is None or hi == float("inf") else f"{hi:g}"
    return f"{lo} .. {hi}"


def tables() -> str:
    out = []
    core_all = {}
    for name, table in interfaces.ALL.items():
        out.append(f"### {name}.fmu\n")
        out.append("| name | causality | type | unit | start | range | depends on | description |")
        out.append("|---|---|---|---|---|---|---|---|")
        core = [v for v in table if v.causality == "parameter" and "." in v.name]
        for v in table:
            if v in core:
                continue
            deps = ", ".join(v.depends) if v.causality == "output" else ""
            if len(v.depends) > 6:
                deps = f"{len(v.depends)} inputs (all measurements)"
            out.append(f"| `{v.name}` | {v.causality} | {v.type} | {v.unit} | {_start(v)} | "
                       f"{_range(v)} | {deps} | {v.description} |")
        if core:
            groups = sorted({v.name.split(".")[0] for v in core})
            out.append("")
            out.append(f"Core parameters: {len(core)} (groups {', '.join(f'`{g}`' for g in groups)}"
                       "; fixed; see the table of core parameters below).")
        for v in core:
            core_all.setdefault(v.name, (v, []))[1].append(name)
        out.append("")
    out.append("### Core parameters\n")
    out.append("Every FMU that carries one takes the same value (`hm440.params`); the range is "
               "enforced (a bound in parentheses is exclusive: checked by "
               "`fmi2ExitInitializationMode`).\n")
    out.append("| name | FMUs | type | unit | start | range | description |")
    out.append("|---|---|---|---|---|---|---|")
    from ..params import describe, param_range

    for n, (v, fmus) in core_all.items():
        rng = param_range(n)
        r = _range(v)
        if rng is not None and rng[2] and r:  # an open lower bound
            r = f"({rng[0]:g}) .. {r.split(' .. ')[1]}"
        desc = describe(n, with_range=False).split(": ", 1)[1]
        out.append(f"| `{n}` | {', '.join(fmus)} | {v.type} | {v.unit} | {_start(v)} | {r} | "
                   f"{desc} |")
    out.append("")
    return "\n".join(out)


def render(text: str) -> str:
    """``text`` with the block between the markers replaced."""
    a, b = text.index(BEGIN), text.index(END)
    return text[:a + len(BEGIN)] + "\n\n" + tables() + "\n" + text[b:]
