"""The master's C stepper (``stepper.c``): compiled with the system's C
compiler on first use into a per-user cache (``$XDG_CACHE_HOME/hm440`` or
``~/.cache/hm440``, else the temporary folder), one library per source
content, loaded with ctypes.  Without a C compiler there is none, and the
master exchanges one value per FMI call instead (the same results, slower),
saying so once."""
from __future__ import annotations

import ctypes
import hashlib
import os
import pathlib
import subprocess
import sys
import tempfile

SOURCE = pathlib.Path(__file__).with_name("stepper.c")
#: the operations of stepper.c
(OP_GET, OP_SET, OP_GATHER_REAL, OP_GATHER_INT, OP_ROW_REAL, OP_ROW_INT, OP_TIME,
 OP_STEP) = range(8)


class Op(ctypes.Structure):
    _fields_ = [("op", ctypes.c_int), ("pad", ctypes.c_int), ("fn", ctypes.c_void_p),
                ("comp", ctypes.c_void_p), ("vr", ctypes.c_void_p), ("n", ctypes.c_size_t),
                ("dst", ctypes.c_void_p), ("src", ctypes.c_void_p), ("idx", ctypes.c_void_p),
                ("pos", ctypes.c_void_p)]


class Points(ctypes.Structure):
    """stepper.c's Points: the points of a run, and where their rows go."""
    _fields_ = [("ops", ctypes.c_void_p), ("n_exchange", ctypes.c_size_t),
                ("n_ops", ctypes.c_size_t), ("bare", ctypes.c_void_p),
                ("bare_exchange", ctypes.c_size_t), ("bare_ops", ctypes.c_size_t),
                ("t0", ctypes.c_double), ("h", ctypes.c_double), ("n", ctypes.c_longlong),
                ("rows", ctypes.c_void_p), ("col_stride", ctypes.c_longlong),
                ("room", ctypes.c_longlong), ("offered", ctypes.c_longlong),
                ("every", ctypes.c_longlong)]


class Done(ctypes.Structure):
    """stepper.c's Done: what a call of hm440_points did."""
    _fields_ = [("points", ctypes.c_longlong), ("offered", ctypes.c_longlong),
                ("rows", ctypes.c_longlong),
                ("failed_op", ctypes.c_longlong), ("status", ctypes.c_int),
                ("failed_bare", ctypes.c_int)]


_LOADED = {}


def _cache_dir() -> pathlib.Path:
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    d = pathlib.Path(base) / "hm440"
    try:
        d.mkdir(parents=True, exist_ok=True)
        if os.access(d, os.W_OK):
            return d
    except OSError:
        pass
    return pathlib.Path(tempfile.gettempdir())


def _compile(cc: str, out: pathlib.Path) -> None:
    tmp = out.with_name(f"{out.name}.{os.getpid()}.tmp")
    cmd = [cc, "-std=c99", "-O2", "-Wall", "-Wextra", "-fPIC", "-shared",
           "-fvisibility=hidden", "-o", str(tmp), str(SOURCE)]
    r = subprocess.run(cmd, capture_output=True, text=True)
    if r.returncode != 0 or r.stderr.strip() or not tmp.is_file():
        tmp.unlink(missing_ok=True)
        raise RuntimeError(f"compiling the master's stepper failed:\n{' '.join(cmd)}\n"
                           f"{r.stdout}\n{r.stderr}")
    os.replace(tmp, out)  # (atomic: concurrent processes each get a whole library)


def library():
    """The stepper's library (ctypes, with ``hm440_point`` and
    ``hm440_points``), or None without a C compiler (said once on stderr)."""
    if "lib" in _LOADED:
        return _LOADED["lib"]
    from ..fmu.build import c_compiler

    lib = None
    cc = c_compiler() if sys.platform.startswith("linux") else None
    if cc is None or not SOURCE.is_file():
        why = f"{SOURCE} is missing" if cc else "no C compiler ($CC, gcc or cc)"
        print(f"hm440: {why}: the co-simulation master exchanges one value per FMI call (the "
              "same results, slower)", file=sys.stderr)
    else:
        digest = hashlib.sha256(SOURCE.read_bytes() + cc.encode()).hexdigest()[:16]
        out = _cache_dir() / f"hm440_stepper_{digest}.so"
        if not out.is_file():
            _compile(cc, out)
        lib = ctypes.CDLL(str(out))
        lib.hm440_point.restype = ctypes.c_longlong
        lib.hm440_point.argtypes = [ctypes.c_void_p, ctypes.c_size_t, ctypes.c_double,
                                    ctypes.c_double, ctypes.c_void_p,
                                    ctypes.POINTER(ctypes.c_int)]
        lib.hm440_points.restype = None
        lib.hm440_points.argtypes = [ctypes.POINTER(Points), ctypes.c_longlong,
                                     ctypes.c_longlong, ctypes.POINTER(Done)]
    _LOADED["lib"] = lib
    return lib
