"""``hm440 build``: the four FMUs into build/fmus/: the plant native
(:mod:`hm440.fmu.native`), the Controller with pythonfmu (``--python``: all
four with pythonfmu), and modelDescription.xml completed (units,
dependencies, InitialUnknowns) so that ``fmpy validate`` passes.

A Python FMU carries the standard-library-only part of hm440 (params,
physics, integrate, models, control, the cycles with their data,
fmu.interfaces, fmu.slave) as its
runtime, a package named
``hm440_rt_<version>_<content hash>_<fmu>``: unique per FMU and build, so it
never collides in sys.modules with another FMU, another build or an
installed hm440 (all pythonfmu FMUs of a process share one interpreter).
The wrapper imports all of it when the FMU loads.
"""
from __future__ import annotations

import hashlib
import os
import pathlib
import shutil
import subprocess
import sys
import tempfile
import uuid
import zipfile

from lxml import etree

from .. import __version__
from . import interfaces, unit_tables

SRC = pathlib.Path(__file__).resolve().parents[1]  # src/hm440
ROOT = SRC.parents[1]
FMU_SCRIPTS = {"Engine": "engine/Engine.py", "Transmission": "transmission/Transmission.py",
               "Driveline": "driveline/Driveline.py", "Controller": "controller/Controller.py"}
RUNTIME_FILES = ["__init__.py", "params.py", "params_engine.py", "params_control.py", "units.py",
                 "integrate.py", "models/*.py", "physics/*.py", "control/*.py", "cycles/__init__.py",
                 "cycles/*.csv", "cycles/SOURCE.md", "fmu/__init__.py",
                 "fmu/interfaces.py", "fmu/unit_tables.py", "fmu/slave.py", "fmu/bridge.py",
                 "fmu/fmu_state.py", "fmu/loading.py"]
#: the Python FMUs' binary: its sources (fmu/c/) and the headers it shares
#: with the native FMUs (fmu/native/: the FMI headers, the unsupported calls)
C_DIR = SRC / "fmu" / "c"
C_SOURCES = ["python.c", "bridge_call.c", "fmi2Functions.c", "fmu_states.c"]


class BuildError(RuntimeError):
    pass


def fmu_sources() -> pathlib.Path:
    """The folder of the FMU wrapper scripts (fmus/ in the source tree)."""
    d = ROOT / "fmus"
    if not d.is_dir():
        raise BuildError(f"FMU wrapper scripts not found at {d} (run from a source checkout)")
    return d


def runtime_files() -> list[pathlib.Path]:
    files = []
    for pat in RUNTIME_FILES:
        found = sorted(SRC.glob(pat))
        if not found:
            raise BuildError(f"runtime file {pat} missing under {SRC}")
        files += found
    return files


def runtime_name(fmu: str) -> str:
    """The private runtime package of one FMU: unique per FMU and per content,
    so that no FMU ever imports from another FMU's (possibly deleted) unzip
    folder through a shared sys.modules entry."""
    h = hashlib.sha256()
    for f in runtime_files():
        h.update(str(f.relative_to(SRC)).encode())
        h.update(f.read_bytes())
    return f"hm440_rt_{__version__.replace('.', '_')}_{h.hexdigest()[:10]}_{fmu.lower()}"


def _stage_runtime(dest: pathlib.Path, name: str) -> pathlib.Path:
    pkg = dest / name
    for f in runtime_files():
        target = pkg / f.relative_to(SRC)
        target.parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(f, target)
    return pkg


def build_fmu(name: str, out_dir: pathlib.Path, script: str | None = None,
              tag: str = "") -> pathlib.Path:
    """One FMU.  ``script``: the wrapper's source instead of fmus/<name>
    (e.g. the benchmark's do-nothing FMUs), with ``tag`` in its runtime's
    name so that it never shares modules with the real FMU."""
    rt = runtime_name(name) + (f"_{tag}" if tag else "")
    with tempfile.TemporaryDirectory(prefix=f"hm440-{name}-") as tmp:
        stage = pathlib.Path(tmp)
        pkg = _stage_runtime(stage, rt)
        src = script if script is not None else (fmu_sources() / FMU_SCRIPTS[name]).read_text()
        marker = '_RT = "hm440"'
        if marker not in src:
            raise BuildError(f"{FMU_SCRIPTS[name]}: runtime marker {marker!r} missing")
        script = stage / f"{name}.py"
        script.write_text(src.replace(marker, f'_RT = "{rt}"'))
        dest = stage / "dist"
        env = dict(os.environ, PYTHONPATH=str(stage))
        cmd = [sys.executable, "-m", "pythonfmu", "build", "-f", str(script), "-d", str(dest),
               "--no-external-tool", "--handle-state", "--serialize-state", str(pkg)]
        r = subprocess.run(cmd, cwd=stage, env=env, capture_output=True, text=True)
        if r.returncode != 0 or not (dest / f"{name}.fmu").exists():
            raise BuildError(f"pythonfmu build of {name} failed:\n{r.stdout}\n{r.stderr}")
        binary = compile_binary(name, rt, stage / "c-build")
        out_dir.mkdir(parents=True, exist_ok=True)
        target = out_dir / f"{name}.fmu"
        _postprocess(dest / f"{name}.fmu", target, name, binary)
    return target


def c_compiler():
    """The C compiler for the Linux binary: $CC, else gcc, else cc (None if none)."""
    cc = os.environ.get("CC")
    if cc:
        found = shutil.which(cc)
        if not found:
            raise BuildError(f"CC={cc} is not an executable")
        return found
    return shutil.which("gcc") or shutil.which("cc")


def build_python():
    """(libpython, home) of the Python running the build: the binary tries
    this library first, with this home (the base installation, never a
    virtual environment).  ("", "") when this Python has no shared library."""
    import sysconfig

    libdir = sysconfig.get_config_var("LIBDIR") or ""
    soname = sysconfig.get_config_var("INSTSONAME") or ""
    lib = pathlib.Path(libdir) / soname
    if soname.endswith((".so", ".so.1.0")) and lib.is_file():
        return str(lib), sys.base_prefix
    return "", ""


def compile_binary(name: str, rt: str, work: pathlib.Path):
    """binaries/linux64/<name>.so compiled from fmu/c/ (the Python FMUs' FMI
    2.0 binary, which finds a Python itself); None, with a warning, when
    no C compiler exists: the FMU then keeps pythonfmu's binary, which
    needs a preloaded libpython in a non-Python host."""
    if not sys.platform.startswith("linux"):
        return None
    cc = c_compiler()
    if cc is None:
        print(f"  warning: no C compiler (gcc, cc or $CC): {name}.fmu keeps pythonfmu's Linux "
              "binary, which a non-Python host loads only with LD_PRELOAD of a libpython "
              "(docs/fmus.md)", file=sys.stderr)
        return None
    lib, home = build_python()
    work.mkdir(parents=True, exist_ok=True)
    out = work / f"{name}.so"

    def q(x):
        return '"' + x.replace("\\", "\\\\").replace('"', '\\"') + '"'

    cmd = [cc, "-std=gnu11", "-O2", "-fPIC", "-shared", "-fvisibility=hidden", "-Wall",
           "-Wextra", "-Wl,-z,nodelete", f"-ffile-prefix-map={C_DIR}=.",
           f"-I{C_DIR.parent / 'native'}", f"-DHM440_MODEL={q(name)}", f"-DHM440_RUNTIME={q(rt)}",
           f"-DHM440_BUILD_LIBPYTHON={q(lib)}", f"-DHM440_BUILD_HOME={q(home)}",
           "-o", str(out)] + C_SOURCES + ["-ldl", "-lpthread", "-lm"]
    r = subprocess.run(cmd, capture_output=True, text=True, cwd=C_DIR)
    if r.returncode != 0 or not out.is_file() or r.stderr.strip():
        raise BuildError(f"compiling the FMI binary of {name} failed:\n{' '.join(cmd)}\n"
                         f"{r.stdout}\n{r.stderr}")
    return out.read_bytes()


def _unit_definitions(units) -> etree._Element:
    ud = etree.Element("UnitDefinitions")
    for u in sorted(units):
        e = etree.SubElement(ud, "Unit", name=u)
        etree.SubElement(e, "BaseUnit", **unit_tables.unit_attributes(u))
        for d, f, off in unit_tables.DISPLAY_UNITS.get(u, ()):
            etree.SubElement(e, "DisplayUnit", name=d, factor=repr(f),
                             **({"offset": repr(off)} if off else {}))
    return ud


def _number(x) -> str:
    return repr(float(x)) if isinstance(x, float) else str(x)


def complete_model_description(xml: bytes, name: str) -> bytes:
    """Units, output dependencies and InitialUnknowns from the interface table."""
    table = {v.name: v for v in interfaces.ALL[name]}
    root = etree.fromstring(xml)
    root.set("description", root.get("description") or f"HM440 {name}")
    mv = root.find("ModelVariables")
    index = {}
    units = set()
    for i, sv in enumerate(mv.findall("ScalarVariable"), start=1):
        n = sv.get("name")
        v = table.get(n)
        if v is None:
            raise BuildError(f"{name}: variable {n} is not in the interface table")
        index[n] = i
        sv.set("description", interfaces.describe(v))
        child = sv[0]
        st = child.get("start")
        if st in ("inf", "-inf"):  # xs:double spells infinity INF
            child.set("start", st.upper())
        if v.type == "Real":
            child.set("unit", v.unit)
            units.add(v.unit)
            if v.unit in unit_tables.DISPLAY_DEFAULT:
                child.set("displayUnit", unit_tables.DISPLAY_DEFAULT[v.unit])
        lo, hi = interfaces.bounds(v)
        if v.type in ("Real", "Integer"):
            if lo is not None:
                child.set("min", _number(lo))
            if hi is not None:
                child.set("max", _number(hi))
    missing = set(table) - set(index)
    if missing:
        raise BuildError(f"{name}: not registered: {sorted(missing)}")
    cs = root.find("CoSimulation")
    old = root.find("UnitDefinitions")
    if old is not None:
        root.remove(old)
    cs.addnext(_unit_definitions(units))
    ms = root.find("ModelStructure")
    for child in list(ms):
        ms.remove(child)
    outputs = [v for v in interfaces.ALL[name] if v.causality == "output"]
    params = [index[v.name] for v in interfaces.ALL[name] if v.causality == "parameter"]
    o = etree.SubElement(ms, "Outputs")
    for v in outputs:
        etree.SubElement(o, "Unknown", index=str(index[v.name]),
                         dependencies=" ".join(map(str, sorted(index[d] for d in v.depends))))
    iu = etree.SubElement(ms, "InitialUnknowns")
    for v in outputs:
        deps = sorted([index[d] for d in v.depends] + params)
        etree.SubElement(iu, "Unknown", index=str(index[v.name]),
                         dependencies=" ".join(map(str, deps)))
    return etree.tostring(root, xml_declaration=True, encoding="UTF-8", pretty_print=True)


def content_guid(entries: dict) -> str:
    """A GUID from the FMU's content (every file, the model description with
    its guid and timestamp removed): the same sources give the same GUID, a
    changed model a new one."""
    h = hashlib.sha256()
    for name in sorted(entries):
        h.update(name.encode() + b"\0" + entries[name] + b"\0")
    return "{" + str(uuid.UUID(bytes=h.digest()[:16], version=5)) + "}"


def _postprocess(src: pathlib.Path, dst: pathlib.Path, name: str, binary=None):
    """Complete the model description, give it a content GUID and write the
    zip reproducibly (sorted entries, fixed timestamps and modes): building
    the same sources twice gives the same bytes."""
    entries = {}
    with zipfile.ZipFile(src) as zin:
        for item in zin.infolist():
            if item.is_dir():
                continue
            entries[item.filename.replace("\\", "/")] = zin.read(item.filename)
    if binary is not None:
        key = f"binaries/linux64/{name}.so"
        if key not in entries:
            raise BuildError(f"{name}: pythonfmu wrote no {key}")
        entries[key] = binary
    md = etree.fromstring(complete_model_description(entries["modelDescription.xml"], name))
    md.attrib.pop("generationDateAndTime", None)
    md.set("guid", "")
    entries["modelDescription.xml"] = etree.tostring(md, xml_declaration=True, encoding="UTF-8",
                                                     pretty_print=True)
    md.set("guid", content_guid(entries))
    entries["modelDescription.xml"] = etree.tostring(md, xml_declaration=True, encoding="UTF-8",
                                                     pretty_print=True)
    write_fmu(entries, dst)


def write_fmu(entries: dict, dst: pathlib.Path) -> None:
    """An FMU zip from {name: bytes}, reproducibly (sorted entries, fixed
    timestamps and modes), replacing ``dst`` at once."""
    tmp = dst.with_suffix(".fmu.tmp")
    with zipfile.ZipFile(tmp, "w", zipfile.ZIP_DEFLATED) as zout:
        for fn in sorted(entries):
            info = zipfile.ZipInfo(fn, date_time=(1980, 1, 1, 0, 0, 0))
            info.compress_type = zipfile.ZIP_DEFLATED
            info.external_attr = (0o755 if fn.startswith("binaries/") else 0o644) << 16
            zout.writestr(info, entries[fn])
    tmp.replace(dst)


def build_all(out_dir="build/fmus", names=None, progress=print,
              python: bool = False) -> list[pathlib.Path]:
    """The FMUs into ``out_dir``: the plant (Engine, Transmission, Driveline)
    native C (:mod:`hm440.fmu.native`) and the Controller with pythonfmu;
    ``python``: all four with pythonfmu (the plant then needs a libpython)."""
    from . import native

    out = pathlib.Path(out_dir)
    built = []
    for n in names or FMU_SCRIPTS:
        if not python and n in native.MODELS:
            progress(f"  building {n}.fmu (native C)")
            built.append(native.build_native_fmu(n, out))
        else:
            progress(f"  building {n}.fmu (Python)")
            built.append(build_fmu(n, out))
    return built
