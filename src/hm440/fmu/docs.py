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


def tables() -> str:
    out = []
    for name, table in interfaces.ALL.items():
        out.append(f"### {name}.fmu\n")
        out.append("| name | causality | type | unit | start | depends on | description |")
        out.append("|---|---|---|---|---|---|---|")
        core = [v for v in table if v.causality == "parameter" and "." in v.name]
        for v in table:
            if v in core:
                continue
            deps = ", ".join(v.depends) if v.causality == "output" else ""
            if len(v.depends) > 6:
                deps = f"{len(v.depends)} inputs (all measurements)"
            out.append(f"| `{v.name}` | {v.causality} | {v.type} | {v.unit} | {_start(v)} | "
                       f"{deps} | {v.description} |")
        if core:
            out.append("")
            out.append(f"Core parameters ({len(core)}, fixed, from `hm440.params`): "
                       + ", ".join(f"`{v.name}` = {_start(v)} {v.unit}".rstrip() for v in core)
                       + ".")
        out.append("")
    return "\n".join(out)


def render(text: str) -> str:
    """``text`` with the block between the markers replaced."""
    a, b = text.index(BEGIN), text.index(END)
    return text[:a + len(BEGIN)] + "\n\n" + tables() + "\n" + text[b:]
