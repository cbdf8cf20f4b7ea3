"""A minimal FMI 2.0 co-simulation host on ctypes and the standard library.

Used to run the FMUs where nothing but Python is installed (no fmpy, no
numpy, no hm440): ``python fmi_host.py FMU.fmu STOP_TIME [name=value ...]``
prints a JSON object {output name: final value, "__modules__": [...]}.
"""
import ctypes
import json
import pathlib
import sys
import tempfile
import xml.etree.ElementTree as ET
import zipfile

LOGGER = ctypes.CFUNCTYPE(None, ctypes.c_void_p, ctypes.c_char_p, ctypes.c_int, ctypes.c_char_p,
                          ctypes.c_char_p)
ALLOC = ctypes.CFUNCTYPE(ctypes.c_void_p, ctypes.c_size_t, ctypes.c_size_t)
FREE = ctypes.CFUNCTYPE(None, ctypes.c_void_p)
STEPFIN = ctypes.CFUNCTYPE(None, ctypes.c_void_p, ctypes.c_int)


class Callbacks(ctypes.Structure):
    _fields_ = [("logger", LOGGER), ("allocateMemory", ALLOC), ("freeMemory", FREE),
                ("stepFinished", STEPFIN), ("componentEnvironment", ctypes.c_void_p)]


def main(argv):
    fmu, stop = argv[0], float(argv[1])
    starts = dict(a.split("=", 1) for a in argv[2:])
    d = pathlib.Path(tempfile.mkdtemp())
    with zipfile.ZipFile(fmu) as z:
        z.extractall(d)
    root = ET.parse(d / "modelDescription.xml").getroot()
    ident = root.find("CoSimulation").get("modelIdentifier")
    vars_ = {}
    for sv in root.find("ModelVariables"):
        vars_[sv.get("name")] = (int(sv.get("valueReference")), sv[0].tag, sv.get("causality"))
    libc = ctypes.CDLL(None)
    libc.calloc.restype = ctypes.c_void_p
    libc.calloc.argtypes = [ctypes.c_size_t, ctypes.c_size_t]
    libc.free.argtypes = [ctypes.c_void_p]
    logs = []
    cb = Callbacks(LOGGER(lambda env, inst, status, cat, msg: logs.append((status, msg.decode()))),
                   ALLOC(lambda n, s: libc.calloc(n, s)), FREE(lambda p: libc.free(p)),
                   STEPFIN(0), None)
    lib = ctypes.CDLL(str(d / "binaries" / "linux64" / f"{ident}.so"))
    lib.fmi2Instantiate.restype = ctypes.c_void_p
    lib.fmi2Instantiate.argtypes = [ctypes.c_char_p, ctypes.c_int, ctypes.c_char_p, ctypes.c_char_p,
                                    ctypes.POINTER(Callbacks), ctypes.c_int, ctypes.c_int]
    for f in ("fmi2SetupExperiment", "fmi2EnterInitializationMode", "fmi2ExitInitializationMode",
              "fmi2SetReal", "fmi2GetReal", "fmi2GetInteger", "fmi2GetBoolean", "fmi2DoStep",
              "fmi2Terminate"):
        getattr(lib, f).restype = ctypes.c_int
    lib.fmi2FreeInstance.restype = None
    c = lib.fmi2Instantiate(b"host", 1, root.get("guid").encode(),
                            (d / "resources").as_uri().encode(), ctypes.byref(cb), 0, 1)
    if not c:
        raise SystemExit(f"fmi2Instantiate failed: {logs}")
    c = ctypes.c_void_p(c)
    D = ctypes.c_double
    assert lib.fmi2SetupExperiment(c, 0, D(0), D(0.0), 1, D(stop)) == 0
    assert lib.fmi2EnterInitializationMode(c) == 0
    for name, value in starts.items():
        vr = (ctypes.c_uint * 1)(vars_[name][0])
        assert lib.fmi2SetReal(c, vr, 1, (D * 1)(float(value))) == 0, logs
    assert lib.fmi2ExitInitializationMode(c) == 0, logs
    h, n = 1e-3, int(round(stop / 1e-3))
    for k in range(n):
        s = lib.fmi2DoStep(c, D(k * h), D(h), 1)
        if s > 1:  # OK or Warning (the warnings are in logs)
            raise SystemExit(f"fmi2DoStep returned {s} at t = {k * h}: {logs}")
    out = {}
    for name, (vr, typ, caus) in vars_.items():
        if caus != "output":
            continue
        ref = (ctypes.c_uint * 1)(vr)
        if typ == "Real":
            v = (D * 1)()
            lib.fmi2GetReal(c, ref, 1, v)
        elif typ == "Integer":
            v = (ctypes.c_int * 1)()
            lib.fmi2GetInteger(c, ref, 1, v)
        else:
            v = (ctypes.c_int * 1)()
            lib.fmi2GetBoolean(c, ref, 1, v)
        out[name] = v[0]
    lib.fmi2Terminate(c)
    lib.fmi2FreeInstance(c)
    out["__modules__"] = sorted(m.split(".")[0] for m in sys.modules)
    print(json.dumps(out))


if __name__ == "__main__":
    main(sys.argv[1:])
