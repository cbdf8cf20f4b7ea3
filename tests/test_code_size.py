"""Rules that keep the sources readable: no Python file of the package (or
an FMU wrapper) over 400 lines, no function over 80 lines; the Python FMUs'
Python side needs no rule of the interpreter (no ``__slots__``, no
attribute-count limits) and no entry point the binary calls besides the
bridge's documented methods."""
import ast
import pathlib
import re

ROOT = pathlib.Path(__file__).resolve().parents[1]
MAX_FILE, MAX_FUNCTION = 400, 80


def _sources():
    return sorted((ROOT / "src" / "hm440").rglob("*.py")) + sorted((ROOT / "fmus").rglob("*.py"))


def test_no_python_file_over_400_lines():
    long = {str(p.relative_to(ROOT)): n for p in _sources()
            if (n := len(p.read_text().splitlines())) > MAX_FILE}
    assert not long, long


def test_no_function_over_80_lines():
    long = {}
    for p in _sources():
        for node in ast.walk(ast.parse(p.read_text())):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                n = node.end_lineno - node.lineno + 1
                if n > MAX_FUNCTION:
                    long[f"{p.relative_to(ROOT)}:{node.lineno} {node.name}"] = n
    assert not long, long


def test_no_interpreter_rules_in_the_fmus_python():
    fmu = ROOT / "src" / "hm440" / "fmu"
    for p in [fmu / "bridge.py", fmu / "slave.py"] + sorted((ROOT / "fmus").rglob("*.py")):
        text = p.read_text()
        assert "__slots__" not in text, p
        assert not re.search(r"store_(input|inputs|changed|stored|unchanged)\b", text), p


def test_the_binary_calls_only_the_bridges_documented_methods():
    """The C side of the Python FMUs names no Python attribute but the
    bridge's methods (never a private one, never the slave's)."""
    from hm440.fmu import bridge

    documented = {"instantiate"} | {m for m in dir(bridge.Instance) if not m.startswith("_")}
    called, read = set(), set()
    for p in (ROOT / "src" / "hm440" / "fmu" / "c").glob("*.c"):
        text = p.read_text()
        called |= set(re.findall(r'invoke(?:_only)?\(c, "(\w+)"', text))
        called |= set(re.findall(r'py\.CallMethod\(c->inst, "(\w+)"', text))
        read |= set(re.findall(r'py\.GetAttrString\(c->inst, "(\w+)"', text))
        called |= set(re.findall(r'call\(c, "(\w+)"', text))
        called |= set(re.findall(r'call_for_id\(c, "(\w+)"', text))
        called |= set(re.findall(r'py\.CallMethod\(bridge, "(\w+)"', text))
        assert "_u" not in re.findall(r'"(_\w+)"', text), p
    assert called and called <= documented, called - documented
    # the one attribute it reads, named in the bridge's contract
    assert read == {"settable"} and "``settable``" in bridge.__doc__, read
