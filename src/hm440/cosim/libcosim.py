"""Run an HM440 SSD with libcosim (libcosimpy), the Open Simulation Platform's
master, for comparison with ours.

libcosim reads flat SSDs, applies component-level parameter bindings, takes the
OSP step annotation and steps all FMUs in parallel with the values of the
previous communication point (a Jacobi schedule: every connection, including
the direct-feedthrough ones, is delayed by one step).
"""
from __future__ import annotations

import pathlib
import shutil
import tempfile
import zipfile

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


def _reader(obs, refs):
    """row(t): the time and the observer's last values of ``refs``, in their
    order, read with one call per component and type."""
    groups = {}
    for pos, (idx, ref, kind) in enumerate(refs):
        groups.setdefault((idx, kind), ([], []))
        groups[(idx, kind)][0].append(ref)
        groups[(idx, kind)][1].append(pos + 1)
    fns = {"real": obs.last_real_values, "integer": obs.last_integer_values,
           "boolean": obs.last_boolean_values}
    plan = [(fns[kind], idx, vrs, where) for (idx, kind), (vrs, where) in groups.items()]
    width = len(refs) + 1

    def row(t):
        out = [0.0] * width
        out[0] = t
        for fn, idx, vrs, where in plan:
            for pos, x in zip(where, fn(idx, vrs)):
                out[pos] = float(x)
        return out
    return row


def simulate(ssp_path, ssd: str = "SystemStructure", stop_time: float | None = None,
             step_size: float = 1e-3, variables=None, progress=None):
    """Run with libcosim; returns (columns, rows) like our master, for the
    ``variables`` ({component: [output names]}, default: all outputs)."""
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimObserver import CosimObserver

    from .master import System

    log_output_level(CosimLogLevel.WARNING)
    tmp = tempfile.mkdtemp(prefix="hm440-libcosim-")
    try:
        root = _unpack(ssp_path, ssd, tmp)
        ex = CosimExecution.from_ssp_file(ssp_path=str(root), step_size=int(round(step_size * 1e9)))
        obs = CosimObserver.create_last_value()
        ex.add_observer(obs)
        cols, refs = _outputs(ex, variables)
        with System(root) as de:  # the DefaultExperiment, read as our master reads it
            t0 = de.start_time or 0.0
            t_stop = stop_time if stop_time is not None else de.stop_time
        n = int(round((t_stop - t0) / step_size))
        rows = []
        row = _reader(obs, refs)
        for k in range(1, n + 1):  # the first ex.step() also initializes
            ex.step()
            rows.append(row(t0 + k * step_size))
            if progress and k % 1000 == 0:
                progress(t0 + k * step_size, n, k)
        return cols, rows
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
