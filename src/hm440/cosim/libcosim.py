"""Run an HM440 SSD with libcosim (libcosimpy), the Open Simulation Platform's
master, for comparison with ours.

libcosim reads flat SSDs, applies component-level parameter bindings, takes the
OSP step annotation and steps all FMUs in parallel with the values of the
previous communication point (a Jacobi schedule: every connection, including
the direct-feedthrough ones, is delayed by one step).
"""
from __future__ import annotations

import ctypes
import pathlib
import shutil
import tempfile
import zipfile

import numpy as np

from .ssp import COMPONENTS


def _unpack(ssp_path, ssd: str, tmp: str) -> pathlib.Path:
    """The package in ``tmp``, with ``ssd`` as the SystemStructure.ssd that
    libcosim reads of a folder."""
    src = pathlib.Path(ssp_path)
    if src.is_dir():
        shutil.copytree(src, tmp, dirs_exist_ok=True)
    else:
        with zipfile.ZipFile(src) as z:
            z.extractall(tmp)
    root = pathlib.Path(tmp)
    if ssd != "SystemStructure":
        (root / "SystemStructure.ssd").write_bytes((root / f"{ssd}.ssd").read_bytes())
    return root


def _name(x) -> str:
    return x.decode() if isinstance(x, bytes) else x


def _outputs(ex, variables) -> tuple[list, list]:
    """(columns, [(slave index, value reference, kind)]) of every output of
    the components (or of ``variables``), in our master's column order."""
    from libcosimpy.CosimEnums import CosimVariableCausality, CosimVariableType

    kinds = {CosimVariableType.REAL.value: "real", CosimVariableType.INTEGER.value: "integer",
             CosimVariableType.BOOLEAN.value: "boolean"}
    slaves = {_name(s.name): s.index for s in ex.slave_infos()}
    cols, refs = ["time"], []
    for comp in COMPONENTS:
        idx = slaves[comp]
        for v in ex.slave_variables(idx):
            name = _name(v.name)
            if v.causality != CosimVariableCausality.OUTPUT.value:
                continue
            if variables is not None and name not in variables.get(comp, ()):
                continue
            kind = kinds.get(v.type)
            if kind is None:
                continue
            cols.append(f"{comp}.{name}")
            refs.append((idx, v.reference, kind))
    return cols, refs


#: steps stepped at once between two reads of the time-series observer
CHUNK = 1000


class _Recorder:
    """Every output at every step, recorded inside libcosim and read in bulk.

    Reals and integers go to a time-series observer that holds the last
    ``2 * CHUNK`` steps of only the variables asked for, read once per chunk
    and variable; libcosim's time series cannot hold booleans, so they go to
    its file observer, configured for them alone (it prints booleans as 0/1,
    exact, but reals with six digits, so it is not used for those).  The
    last-value observer is not used: it reads every variable of every FMU,
    parameters included, at every step, which costs more than the native
    plant's step.
    """

    def __init__(self, ex, refs, tmp: pathlib.Path, n: int):
        from libcosimpy.CosimEnums import CosimVariableType
        from libcosimpy.CosimObserver import CosimObserver

        types = {"real": CosimVariableType.REAL, "integer": CosimVariableType.INTEGER}
        self.n, self.width = n, len(refs) + 1
        self.series = CosimObserver.create_time_series(2 * CHUNK)
        _check(ex.add_observer(self.series), "adding the time-series observer")
        self.numeric = [(pos + 1, idx, ref, kind) for pos, (idx, ref, kind) in enumerate(refs)
                        if kind in types]
        for _, idx, ref, kind in self.numeric:
            _check(self.series.start_time_series(idx, ref, types[kind]),
                   f"observing variable {ref} of simulator {idx}")
        self.flags = _FlagFile(ex, refs, tmp)
        self.out = np.empty((n, self.width))
        self.done = 0

    def read(self, upto: int) -> None:
        """Take the samples of steps done+1..upto from the time series."""
        k0, count = self.done + 1, upto - self.done
        for col, idx, ref, kind in self.numeric:
            get = (self.series.time_series_real_samples if kind == "real"
                   else self.series.time_series_integer_samples)
            _, steps, values = get(idx, ref, k0, count)
            if len(steps) != count or steps[0] != k0 or steps[-1] != upto:
                raise RuntimeError(f"libcosim: the time series of variable {ref} of simulator "
                                   f"{idx} lacks steps {k0}..{upto}")
            self.out[self.done:upto, col] = values
        self.done = upto

    def rows(self, times) -> list:
        """[[t, outputs...], ...] in the columns' order, as floats; call after
        the execution is destroyed (the file observer closes its files then)."""
        self.out[:, 0] = times
        self.flags.fill(self.out)
        return self.out.tolist()


class _FlagFile:
    """libcosim's file observer for the boolean outputs only, made with
    libcosimc's ``cosim_file_observer_create_from_cfg`` (libcosimpy wraps only
    the log-everything constructor)."""

    def __init__(self, ex, refs, tmp: pathlib.Path):
        from libcosimpy._internal import libcosimc

        names = {s.index: _name(s.name) for s in ex.slave_infos()}
        self.columns = {}  # simulator name: [(column, variable name)]
        for pos, (idx, ref, kind) in enumerate(refs):
            if kind == "boolean":
                self.columns.setdefault(idx, []).append((pos + 1, ref))
        self.dir = tmp / "libcosim-booleans"
        self.names = names
        if not self.columns:
            return
        vnames = {idx: {v.reference: _name(v.name) for v in ex.slave_variables(idx)}
                  for idx in self.columns}
        sims = "".join(
            f'  <simulator name="{names[idx]}" decimationFactor="1">\n'
            + "".join(f'    <variable name="{vnames[idx][ref]}"/>\n' for _, ref in cols)
            + "  </simulator>\n" for idx, cols in self.columns.items())
        cfg = tmp / "LogConfig.xml"
        cfg.write_text(f'<simulators>\n{sims}</simulators>\n')
        lib = libcosimc()
        create = lib["cosim_file_observer_create_from_cfg"]
        create.argtypes, create.restype = [ctypes.c_char_p, ctypes.c_char_p], ctypes.c_void_p
        self._ptr = create(str(self.dir).encode(), str(cfg).encode())
        if not self._ptr:
            raise RuntimeError(f"libcosim: file observer: {_last_error()}")
        self._destroy = lib["cosim_observer_destroy"]
        self._destroy.argtypes, self._destroy.restype = [ctypes.c_void_p], ctypes.c_int
        _check(ex.add_observer(self), "adding the file observer")

    def ptr(self):  # what CosimExecution.add_observer asks of an observer
        from libcosimpy.CosimObserver import CosimObserver
        return ctypes.cast(self._ptr, ctypes.POINTER(CosimObserver))

    def fill(self, out) -> None:
        """Write the recorded booleans into their columns of ``out``."""
        if not self.columns:
            return
        self._destroy(self._ptr)
        n = out.shape[0]
        for idx, cols in self.columns.items():
            # libcosim 0.11 names its files <simulator>_<timestamp>.csv
            found = sorted(self.dir.glob(f"{self.names[idx]}_*.csv"))
            if len(found) != 1:
                raise RuntimeError(f"libcosim: the file observer wrote {len(found)} files for "
                                   f"{self.names[idx]} in {self.dir}")
            data = np.loadtxt(found[0], delimiter=",", skiprows=1, ndmin=2)
            data = data[data[:, 1] >= 1]  # StepCount; step 0 is the initial point
            if len(data) != n or data[-1, 1] != n:
                raise RuntimeError(f"libcosim: the file observer of {self.names[idx]} has "
                                   f"{len(data)} steps, not {n}")
            for j, (col, _) in enumerate(cols):
                out[:, col] = data[:, 2 + j]


def _last_error() -> str:
    from libcosimpy._internal import get_last_error_message
    return get_last_error_message()


def _check(ok: bool, what: str) -> None:
    if not ok:
        raise RuntimeError(f"libcosim: {what} failed: {_last_error()}")


def simulate(ssp_path, ssd: str = "SystemStructure", stop_time: float | None = None,
             step_size: float = 1e-3, variables=None, progress=None):
    """Run with libcosim; returns (columns, rows) like our master, for the
    ``variables`` ({component: [output names]}, default: all outputs)."""
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from .master import System

    log_output_level(CosimLogLevel.WARNING)
    tmp = tempfile.mkdtemp(prefix="hm440-libcosim-")
    try:
        root = _unpack(ssp_path, ssd, tmp)
        ex = CosimExecution.from_ssp_file(ssp_path=str(root), step_size=int(round(step_size * 1e9)))
        cols, refs = _outputs(ex, variables)
        with System(root) as de:  # the DefaultExperiment, read as our master reads it
            t0 = de.start_time or 0.0
            t_stop = stop_time if stop_time is not None else de.stop_time
        n = int(round((t_stop - t0) / step_size))
        rec = _Recorder(ex, refs, pathlib.Path(tmp), n)
        k = 0
        while k < n:  # the first step also initializes
            m = min(CHUNK, n - k)
            _check(ex.step(m), f"steps {k + 1}..{k + m} (from t = {t0 + k * step_size:g} s)")
            k += m
            rec.read(k)
            if progress:
                progress(t0 + k * step_size, n, k)
        del ex  # destroys the execution: the file observer closes its files
        rows = rec.rows(t0 + step_size * np.arange(1, n + 1))
        return cols, rows
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
