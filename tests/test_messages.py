"""Every warning and informational message the code can emit is listed in
docs/messages.md: the FMUs' (Python and native), the master's and the
commands' (stderr warnings).  Each message is found in the sources (the
Python by its syntax tree, the C by its logging calls) and turned into a
template (each filled-in value a gap); the template's text between gaps
must appear, in order, in one row of the docs' tables."""
from __future__ import annotations

import ast
import pathlib
import re

ROOT = pathlib.Path(__file__).resolve().parents[1]
DOC = ROOT / "docs" / "messages.md"
GAP = "…"


def _template(node) -> str:
    if isinstance(node, ast.Constant) and isinstance(node.value, str):
        return node.value
    if isinstance(node, ast.JoinedStr):
        return "".join(v.value if isinstance(v, ast.Constant) else GAP for v in node.values)
    if isinstance(node, ast.BinOp) and isinstance(node.op, ast.Add):
        return _template(node.left) + _template(node.right)
    return GAP


def _python_messages(path: pathlib.Path):
    """(kind, template, where) of the messages a Python file emits: the
    Controller's warnings (``_warn(t, msg)``) and notes (``.note.append``),
    FMU log calls with status OK or warning, warnings printed to stderr and
    the master's once-per-process notices (``hm440: ...``)."""
    for n in ast.walk(ast.parse(path.read_text())):
        if not isinstance(n, ast.Call) or not n.args:
            continue
        f = n.func
        name = f.attr if isinstance(f, ast.Attribute) else getattr(f, "id", "")
        msg = None
        if name == "_warn" and len(n.args) == 2:
            msg = n.args[1]
        elif name == "append" and isinstance(f.value, ast.Attribute) and f.value.attr == "note":
            msg = n.args[0]
        elif name == "log" and len(n.args) == 2 and isinstance(n.args[1], ast.Attribute) \
                and n.args[1].attr in ("ok", "warning"):
            msg = n.args[0]
        elif name == "print" and any(k.arg == "file" and ast.unparse(k.value) == "sys.stderr"
                                     for k in n.keywords):
            t = _template(n.args[0])
            if "warning" in t or t.startswith("hm440: "):
                msg = n.args[0]
        if msg is not None:
            yield _template(msg), f"{path.relative_to(ROOT)}:{n.lineno}"


_C_LOG = re.compile(r'logf_\(\s*c,\s*fmi2(?:OK|Warning),\s*((?:"(?:[^"\\]|\\.)*"\s*)+)')


def _c_messages(path: pathlib.Path):
    text = path.read_text()
    for m in _C_LOG.finditer(text):
        lit = "".join(re.findall(r'"((?:[^"\\]|\\.)*)"', m.group(1)))
        yield re.sub(r"%[-+ #0-9.]*[a-zA-Z]+", GAP, lit), \
            f"{path.relative_to(ROOT)}:{text[:m.start()].count(chr(10)) + 1}"


def emitted():
    out = []
    for p in sorted((ROOT / "src" / "hm440").rglob("*.py")) + sorted((ROOT / "fmus").rglob("*.py")):
        out += _python_messages(p)
    for p in sorted((ROOT / "src" / "hm440" / "fmu").rglob("*.c")):
        out += _c_messages(p)
    # a message that only passes another on (all gaps) is checked where it is made
    return [(t, w) for t, w in out if t.replace(GAP, "").strip(" :;,.()")]


def _rows():
    return [ln.replace("\\|", "|") for ln in DOC.read_text().splitlines() if ln.startswith("|")]


def _listed(template, rows) -> bool:
    # the Controller's messages start with the time (the docs say so once)
    template = template.removeprefix(f"t = {GAP} s: ")
    parts = [p for p in template.split(GAP) if p.strip()]
    for row in rows:
        at = 0
        for part in parts:
            at = row.find(part.strip(), at)
            if at < 0:
                break
            at += len(part.strip())
        else:
            return True
    return False


def test_every_message_the_code_can_emit_is_in_the_docs():
    found = emitted()
    # the scan finds what it must (it cannot pass by finding nothing)
    assert len(found) >= 14, found
    assert any("inputs not set for" in t and ".c:" in w
               for t, w in found)  # the native FMUs' twin of the Python message
    rows = _rows()
    missing = [f"{w}: {t}" for t, w in found if not _listed(t, rows)]
    assert not missing, "not in docs/messages.md:\n" + "\n".join(missing)


def test_the_check_fails_on_a_message_not_listed():
    rows = _rows()
    assert _listed("inputs not set for … s: taken as current (no prediction over their age)",
                   rows)
    assert not _listed("inputs not set for … s: taken as stale", rows)
    assert not _listed("a brand-new warning nobody documented: …", rows)


_LABEL = re.compile(r"DESIGN\.md|\bM(?:10|[1-9])\b|\b(?i:issues?)[ -]\d+|\b(?i:session) \d+")


def test_no_internal_labels_in_what_a_user_reads():
    """No decision numbers (M1-M10), issue or session numbers, or the
    design contract's file name in any string of the package (messages,
    report text, docstrings) or in the README and docs/."""
    found = []
    for p in sorted((ROOT / "src" / "hm440").rglob("*.py")) + sorted((ROOT / "fmus").rglob("*.py")):
        for n in ast.walk(ast.parse(p.read_text())):
            if isinstance(n, ast.Constant) and isinstance(n.value, str) and _LABEL.search(n.value):
                found.append(f"{p.relative_to(ROOT)}:{n.lineno}: {_LABEL.search(n.value).group(0)}")
    for p in [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]:
        for k, line in enumerate(p.read_text().splitlines(), 1):
            if _LABEL.search(line):
                found.append(f"{p.relative_to(ROOT)}:{k}: {_LABEL.search(line).group(0)}")
    assert not found, "\n".join(found)
