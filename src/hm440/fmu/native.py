"""The native (C) plant FMUs: Engine, Transmission and Driveline compiled from
``fmu/native/`` with no Python at run time.

What is data is generated here from the Python model, never copied by
hand: the variable table (names, value references, types, units, starts,
ranges: :mod:`hm440.fmu.interfaces`), which outputs are evaluated on their
own (the wrapper classes in ``fmus/``), the FMI 2.0 state machine
(:data:`hm440.fmu.bridge.ALLOWED`), the parameters' physical ranges
(:func:`hm440.params.param_range`) and the speed limit.  It is written as
``interface.h`` beside the C sources; the logic (integrator, physics, mode
logic) is written once in C beside its Python twin (``fmu/native/*.c``).

Each FMU carries its sources in ``sources/`` with the ``SourceFiles`` list
of an FMI 2.0 source FMU, a ``binaries/linux64`` library compiled with the
system C compiler and, when Debian's MinGW-w64 is there, a
``binaries/win64`` DLL cross-compiled with it.
"""
from __future__ import annotations

import hashlib
import importlib.util
import math
import pathlib
import shutil
import subprocess
import sys
import tempfile
import uuid

from lxml import etree

from .. import __version__
from ..params import SPEED_LIMIT, flat_items, param_range, DEFAULT
from . import interfaces
from .build import (FMU_SCRIPTS, BuildError, c_compiler, complete_model_description,
                    fmu_sources, write_fmu)
from .bridge import _FMI_NAMES, ALLOWED
from .slave import MAX_COMMUNICATION_STEP

NATIVE = pathlib.Path(__file__).resolve().parent / "native"
#: the native FMUs and their model sources (beside the shared ones)
MODELS = {"Engine": ["engine.c"], "Transmission": ["transmission.c"], "Driveline": ["driveline.c"]}
SHARED_SOURCES = ["fmi2Functions.c", "hybrid.c"]
HEADERS = ["common.h", "model.h", "hybrid.h", "fmi2_unsupported.h", "fmi/fmi2Functions.h", "fmi/fmi2FunctionTypes.h",
           "fmi/fmi2TypesPlatform.h"]
#: flags of every native compile: C99, optimized, warnings on, IEEE arithmetic
#: as written (no contraction into fused multiply-adds, no fast-math)
CFLAGS = ["-std=c99", "-O2", "-Wall", "-Wextra", "-Wno-unused-parameter", "-ffp-contract=off",
          "-fno-fast-math"]
MINGW = "x86_64-w64-mingw32-gcc"
#: the calls of the state machine, in the Python FMUs' table's order, and the
#: FMI function each stands for in messages (bridge's names, and those it has none for)
_CALLS = list(ALLOWED)
_CALL_NAMES = {**_FMI_NAMES,
               "get_state": "fmi2GetFMUstate", "set_state": "fmi2SetFMUstate",
               "serialize": "fmi2SerializeFMUstate", "deserialize": "fmi2DeSerializeFMUstate",
               "free_state": "fmi2FreeFMUstate", "reset": "fmi2Reset",
               "set_debug_logging": "fmi2SetDebugLogging"}
#: the FMI states in the order of fmi2Functions.c's FmiState
_STATES = ["instantiated", "initializationMode", "stepComplete", "terminated", "error"]
_GUID_PLACEHOLDER = "{00000000-0000-0000-0000-000000000000}"


def wrapper_class(name: str):
    """The FMU's wrapper class of ``fmus/`` (which outputs are live, whether
    the FMU has feedthrough): the same class the Python build uses."""
    path = fmu_sources() / FMU_SCRIPTS[name]
    spec = importlib.util.spec_from_file_location(f"hm440_native_wrapper_{name}", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return getattr(mod, name)


def c_ident(name: str) -> str:
    """A variable's name as a C identifier (``driveline.load_c0`` ->
    ``driveline_load_c0``, ``engine.throttle_flow[2]`` -> ``engine_throttle_flow_2``)."""
    out = "".join(ch if ch.isalnum() else "_" for ch in name)
    return out.rstrip("_")


def _c_double(x: float) -> str:
    if x == math.inf:
        return "INFINITY"
    if x == -math.inf:
        return "(-INFINITY)"
    return repr(float(x))


def _c_string(s: str) -> str:
    return '"' + s.replace("\\", "\\\\").replace('"', '\\"') + '"'


def _variable_rows(name, table, live, live_explicit):
    """(choice-list lines, VARS rows) of interface.h: each variable's name,
    type, causality, unit, start, range, live flags and string choices."""
    choice_lists, rows = [], []
    for vr, v in enumerate(table):
        t = {"Real": "VT_REAL", "Integer": "VT_INTEGER", "Boolean": "VT_BOOLEAN",
             "String": "VT_STRING"}[v.type]
        c = {"input": "VC_INPUT", "output": "VC_OUTPUT", "parameter": "VC_PARAMETER"}[v.causality]
        has_range, lo, hi = 0, 0.0, 0.0
        n_choices, choices = 0, "NULL"
        start = 0.0
        if v.causality != "output":
            kind, a, b = interfaces.checker(v)
            if v.type == "String":
                if kind != "choice":
                    raise BuildError(f"{name}: string {v.name} has no fixed choices (the "
                                     "native FMUs take choice strings only)")
                ident = f"CHOICES_{c_ident(v.name)}"
                choice_lists.append(f"static const char *const {ident}[] = {{"
                                    + ", ".join(_c_string(x) for x in a) + "};")
                n_choices, choices = len(a), ident
                for k, x in enumerate(a):
                    choice_lists.append(f"#define CHOICE_{c_ident(v.name)}_{c_ident(x)} {k}")
                start = float(list(a).index(v.start))
            else:
                start = float(v.start)
                if kind == "range":
                    has_range, lo, hi = 1, a, b
        rows.append(f"    {{{_c_string(v.name)}, {t}, {c}, {_c_string(v.unit or '')}, "
                    f"{_c_double(start)}, {has_range}, {_c_double(lo)}, {_c_double(hi)}, "
                    f"{1 if v.name in live else 0}, {1 if v.name in live_explicit else 0}, "
                    f"{n_choices}, {choices}}},")
    return choice_lists, rows


def interface_header(name: str, guid: str = _GUID_PLACEHOLDER) -> str:
    """``interface.h`` of one native FMU (see the module docstring)."""
    cls = wrapper_class(name)
    table = interfaces.ALL[name]
    live_explicit = set(cls.live_outputs)
    if cls.feedthrough:
        live = live_explicit
    else:
        live = {v.name for v in table if v.causality == "output" and v.depends}
    core = {n for n, _ in flat_items(DEFAULT)}
    L = [f"/* interface.h of the native {name} FMU: generated by hm440.fmu.native from the "
         "Python model",
         " * (hm440/fmu/interfaces.py, hm440/params.py, hm440/fmu/bridge.py); do not edit. */",
         "#ifndef HM440_INTERFACE_H", "#define HM440_INTERFACE_H", "",
         '#include "model.h"', "",
         f"#define MODEL_IDENTIFIER {_c_string(name)}",
         f"#define MODEL_GUID {_c_string(guid)}",
         f"#define MODEL_FEEDTHROUGH {1 if cls.feedthrough else 0}",
         f"#define N_VARS {len(table)}",
         f"#define SPEED_LIMIT {_c_double(SPEED_LIMIT)}",
         f"#define MAX_COMMUNICATION_STEP {_c_double(MAX_COMMUNICATION_STEP)}", "",
         "enum {"]
    for vr, v in enumerate(table):
        L.append(f"    VR_{c_ident(v.name)} = {vr},")
    L += ["};", "",
          "/* the calls of the FMI 2.0 co-simulation state machine (section 4.2.4) and the "
          "states each is allowed in */",
          "enum {" + ", ".join(f"CALL_{c.upper()}" for c in _CALLS) + "};",
          "static const char *const CALL_NAMES[] = {"
          + ", ".join(_c_string(_CALL_NAMES[c]) for c in _CALLS) + "};",
          "/* bit s: allowed in state s (instantiated, initializationMode, stepComplete, "
          "terminated, error) */",
          "static const unsigned ALLOWED[] = {"
          + ", ".join(str(sum(1 << _STATES.index(s) for s in ALLOWED[c])) + "u" for c in _CALLS)
          + "};",
          'static const char *const TYPE_NAMES[] = {"Real", "Integer", "Boolean", "String"};', ""]
    choice_lists, rows = _variable_rows(name, table, live, live_explicit)
    L += choice_lists + ["", "static const VarInfo VARS[N_VARS] = {"] + rows + ["};", ""]
    # the parameters' physical ranges (params.check, at initialization)
    checks = []
    for vr, v in enumerate(table):
        if v.causality != "parameter" or v.name not in core or v.type == "String":
            continue
        rng = param_range(v.name)
        if rng is None:
            continue
        lo, hi, open_lo = rng
        checks.append(f"    {{{vr}, {_c_double(lo)}, {_c_double(hi)}, {1 if open_lo else 0}}},")
    if name == "Transmission":
        L += gearbox_data(table)
    L += ["/* value reference, lo, hi, lo exclusive: the physical range of each core parameter "
          "(params.param_range) */",
          "typedef struct { unsigned vr; double lo, hi; int open_lo; } ParamCheck;",
          f"#define N_PARAM_CHECKS {len(checks)}",
          "static const ParamCheck PARAM_CHECKS[N_PARAM_CHECKS + 1] = {"] + checks + [
          "    {0, 0.0, 0.0, 0}", "};", "", "#endif", ""]
    return "\n".join(L)


def gearbox_data(table) -> list[str]:
    """The gearbox's structure as C data (hm440.physics.elements, planetary,
    gearbox): the friction elements, their slip rows, constraints and sprags,
    the gears' locked sets, and each element's value references."""
    from ..params import Band, PlateClutch
    from ..physics import elements as el
    from ..physics import gearbox as gb
    from ..physics import planetary as pl

    vr = {v.name: i for i, v in enumerate(table)}
    names = list(el.ELEMENTS)
    cons = list(dict.fromkeys(el.CONSTRAINT[n] for n in names))

    def arr(ctype, ident, values):
        return f"static const {ctype} {ident}[] = {{" + ", ".join(map(str, values)) + "};"

    kinds = []
    for n in names:
        g = getattr(DEFAULT.clutches, n)
        kinds.append("1" if isinstance(g, Band) else "0")
        if not isinstance(g, (Band, PlateClutch)):
            raise BuildError(f"element {n}: unknown geometry {g!r}")
    L = ["/* the gearbox (hm440.physics.elements, planetary, gearbox) */",
         f"#define N_ELEM {len(names)}", f"#define N_CONSTRAINTS {len(cons)}",
         "enum {" + ", ".join(f"W_{c[2:]} = {i}" for i, c in enumerate(pl.COORDS)) + "};",
         "enum {" + ", ".join(f"E_{n} = {i}" for i, n in enumerate(names)) + "};",
         arr("char *const", "ELEM_NAMES", [_c_string(n) for n in names]),
         "/* slip_X = d_X . w (eqs. 2.2.3.3-7) */",
         "static const double SLIP_ROWS[N_ELEM][6] = {"
         + ", ".join("{" + ", ".join(repr(float(x)) for x in gb.SLIP_ROWS[n]) + "}"
                     for n in names) + "};",
         "/* the constraint each element closes when locked (C1 and C3 share one) and "
         "each constraint's representative element */",
         arr("int", "ELEM_CONSTRAINT", [cons.index(el.CONSTRAINT[n]) for n in names]),
         arr("int", "CONSTRAINT_REP", [names.index(el.REPRESENTATIVE[c]) for c in cons]),
         arr("char *const", "CONSTRAINT_NAMES", [_c_string(c) for c in cons]),
         "/* the one-way sprag in series: +1, -1, 0 none */",
         arr("double", "SPRAG", [repr(float(el.SPRAG.get(n, 0.0))) for n in names]),
         "/* 0 plate clutch (eq. 2.2.3.1), 1 band (eq. 2.2.3.2) */",
         arr("int", "ELEM_BAND", kinds),
         "/* the elements in the order of their sorted names (the KKT system's rows) */",
         arr("int", "SORTED_ELEMS", [names.index(n) for n in sorted(names)]),
         "/* Table 2.2.1: (constraint mask of a gear's locked set, gear) */",
         f"#define N_GEARS {len(gb.GEARS)}",
         "static const int GEAR_SETS[N_GEARS][2] = {"
         + ", ".join("{%d, %d}" % (sum(1 << cons.index(el.CONSTRAINT[n]) for n in lock), g)
                     for g, lock in gb.GEARS.items()) + "};",
         arr("int", "GEARBOX_ELEM", [1 if n in el.GEARBOX else 0 for n in names])]
    for prefix, fmt in [("VR_P", "p_{}"), ("VR_T", "T_{}"), ("VR_SLIP", "slip_{}"),
                        ("VR_LOCKED", "locked_{}"), ("VR_E", "E_{}"),
                        ("VR_PA", "p_{}_applied")]:
        L.append(arr("unsigned", prefix + "_ELEM", [vr[fmt.format(n)] for n in names]))
    for field in ("N", "R", "A", "theta"):
        L.append(arr("int", f"VR_GEOM_{field}",
                     [vr.get(f"clutches.{n}.{field}", -1) for n in names]))
    return L + [""]


def source_files(name: str) -> list[str]:
    """The C files compiled into the FMU's library (its SourceFiles)."""
    return SHARED_SOURCES + MODELS[name]


def stage_sources(name: str, dest: pathlib.Path) -> str:
    """The FMU's sources into ``dest`` (interface.h generated); returns its GUID:
    a hash of every source, so the same sources give the same GUID on any
    platform they are compiled on."""
    files = {}
    for f in source_files(name) + HEADERS:
        files[f] = (NATIVE / f).read_bytes()
    files["interface.h"] = interface_header(name).encode()
    h = hashlib.sha256()
    for f in sorted(files):
        h.update(f.encode() + b"\0" + files[f] + b"\0")
    guid = "{" + str(uuid.UUID(bytes=h.digest()[:16], version=5)) + "}"
    files["interface.h"] = interface_header(name, guid).encode()
    for f, data in files.items():
        p = dest / f
        p.parent.mkdir(parents=True, exist_ok=True)
        p.write_bytes(data)
    return guid


def compile_library(sources: pathlib.Path, files: list[str], out: pathlib.Path,
                    cc: str, windows: bool = False) -> None:
    """One shared library from the staged sources."""
    # (run in the sources folder with relative names: nothing of the build's
    # temporary folder ends up in the library, so a build is reproducible)
    cmd = [cc] + CFLAGS + ["-shared", "-I.", "-o", str(out.resolve())]
    if windows:
        # (no time stamp, no image base from the output path, no symbol table naming
        # the temporary objects: a build is reproducible)
        cmd += ["-static-libgcc", "-Wl,--no-insert-timestamp", "-Wl,--disable-auto-image-base",
                "-s"]
    else:
        cmd += ["-fPIC", "-fvisibility=hidden"]
    cmd += list(files) + ["-lm"]
    r = subprocess.run(cmd, capture_output=True, text=True, cwd=sources)
    if r.returncode != 0 or not out.is_file():
        raise BuildError(f"compiling {out.name} failed:\n{' '.join(cmd)}\n{r.stdout}\n{r.stderr}")
    if r.stderr.strip():
        # warnings are on and the sources compile without any: a new one is a defect
        raise BuildError(f"compiling {out.name} gave warnings:\n{r.stderr}")


def mingw_compiler():
    """Debian's MinGW-w64 cross compiler (package gcc-mingw-w64-x86-64), or None."""
    return shutil.which(MINGW)


def model_description(name: str, guid: str) -> bytes:
    """modelDescription.xml of a native FMU: the Python FMU's interface (same
    variables, value references, units, ranges, starts, dependencies) and the
    source files."""
    cls = wrapper_class(name)
    desc = cls.__doc__.strip().splitlines()[0] if cls.__doc__ else f"HM440 {name}"
    root = etree.Element("fmiModelDescription", fmiVersion="2.0", modelName=name, guid=guid,
                         generationTool=f"hm440 {__version__} (native C)",
                         variableNamingConvention="structured", description=desc,
                         author="HM440 FMU set", license="see the project README",
                         version=__version__)
    cs = etree.SubElement(root, "CoSimulation", needsExecutionTool="false",
                          canHandleVariableCommunicationStepSize="true",
                          canInterpolateInputs="false",
                          canBeInstantiatedOnlyOncePerProcess="false",
                          canGetAndSetFMUstate="true", canSerializeFMUstate="true",
                          modelIdentifier=name, canNotUseMemoryManagementFunctions="true")
    sf = etree.SubElement(cs, "SourceFiles")
    for f in source_files(name):
        etree.SubElement(sf, "File", name=f)
    cats = etree.SubElement(root, "LogCategories")
    for st in ("Warning", "Discard", "Error", "Fatal"):
        etree.SubElement(cats, "Category", name=f"logStatus{st}",
                         description=f"Log messages with fmi2{st} status.")
    etree.SubElement(cats, "Category", name="logAll", description="Log all messages.")
    etree.SubElement(root, "DefaultExperiment", startTime="0.0", stopTime="25.0",
                     stepSize="0.001")
    mv = etree.SubElement(root, "ModelVariables")
    for vr, v in enumerate(interfaces.ALL[name]):
        attrs = dict(name=v.name, valueReference=str(vr), causality=v.causality)
        if v.causality == "parameter":
            attrs.update(variability="fixed", initial="exact")
        elif v.causality == "input":
            attrs["variability"] = "continuous" if v.type == "Real" else "discrete"
        else:
            attrs.update(variability="continuous" if v.type == "Real" else "discrete",
                         initial="calculated")
        sv = etree.SubElement(mv, "ScalarVariable", **attrs)
        child = etree.SubElement(sv, v.type)
        if v.causality != "output":
            s = v.start
            if v.type == "Boolean":
                s = "true" if s else "false"
            elif v.type == "Real":
                s = repr(float(s))
            child.set("start", str(s))
    etree.SubElement(root, "ModelStructure")
    xml = etree.tostring(root, xml_declaration=True, encoding="UTF-8", pretty_print=True)
    return complete_model_description(xml, name)


def build_native_fmu(name: str, out_dir: pathlib.Path, windows: bool | None = None) -> pathlib.Path:
    """One native FMU into out_dir: sources/, binaries/linux64 and (with
    MinGW-w64, or ``windows=True``, which then requires it) binaries/win64."""
    if name not in MODELS:
        raise BuildError(f"no native model for {name} (native: {', '.join(MODELS)})")
    cc = c_compiler()
    if cc is None:
        raise BuildError("the native FMUs need a C compiler (gcc, cc or $CC); "
                         "or build the Python FMUs: hm440 build --python")
    mingw = mingw_compiler()
    if windows and mingw is None:
        raise BuildError(f"{MINGW} not found (Debian package gcc-mingw-w64-x86-64)")
    if windows is None:
        windows = mingw is not None
        if not windows:
            print(f"  warning: {MINGW} not found: {name}.fmu gets no binaries/win64 (install "
                  "Debian's gcc-mingw-w64-x86-64; its sources/ compile on Windows too)",
                  file=sys.stderr)
    with tempfile.TemporaryDirectory(prefix=f"hm440-native-{name}-") as tmp:
        stage = pathlib.Path(tmp)
        src = stage / "sources"
        guid = stage_sources(name, src)
        entries = {}
        for p in sorted(src.rglob("*")):
            if p.is_file():
                entries["sources/" + p.relative_to(src).as_posix()] = p.read_bytes()
        lib = stage / f"{name}.so"
        compile_library(src, source_files(name), lib, cc)
        entries[f"binaries/linux64/{name}.so"] = lib.read_bytes()
        if windows:
            dll = stage / f"{name}.dll"
            compile_library(src, source_files(name), dll, mingw, windows=True)
            entries[f"binaries/win64/{name}.dll"] = dll.read_bytes()
        entries["modelDescription.xml"] = model_description(name, guid)
        out_dir.mkdir(parents=True, exist_ok=True)
        target = out_dir / f"{name}.fmu"
        write_fmu(entries, target)
    return target
