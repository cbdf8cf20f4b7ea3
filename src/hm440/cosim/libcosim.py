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


def simulate(ssp_path, ssd: str = "SystemStructure", stop_time: float | None = None,
             step_size: float = 1e-3, variables=None, progress=None):
    """Run with libcosim; returns (columns, rows) like our master, for the
    ``variables`` ({component: [output names]}, default: all outputs)."""
    from libcosimpy.CosimEnums import CosimVariableCausality, CosimVariableType
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimObserver import CosimObserver

    log_output_level(CosimLogLevel.WARNING)

    tmp = tempfile.mkdtemp(prefix="hm440-libcosim-")
    try:
        src = pathlib.Path(ssp_path)
        if src.is_dir():
            shutil.copytree(src, tmp, dirs_exist_ok=True)
        else:
            with zipfile.ZipFile(src) as z:
                z.extractall(tmp)
        root = pathlib.Path(tmp)
        if ssd != "SystemStructure":  # libcosim reads SystemStructure.ssd of a folder
            (root / "SystemStructure.ssd").write_bytes((root / f"{ssd}.ssd").read_bytes())
        ns = int(round(step_size * 1e9))
        ex = CosimExecution.from_ssp_file(ssp_path=str(root), step_size=ns)
        obs = CosimObserver.create_last_value()
        ex.add_observer(obs)
        slaves = {s.name.decode() if isinstance(s.name, bytes) else s.name: s.index
                  for s in ex.slave_infos()}
        cols, refs = ["time"], []
        for comp in COMPONENTS:
            idx = slaves[comp]
            for v in ex.slave_variables(idx):
                name = v.name.decode() if isinstance(v.name, bytes) else v.name
                if v.causality != CosimVariableCausality.OUTPUT.value:
                    continue
                if variables is not None and name not in variables.get(comp, ()):
                    continue
                kind = {CosimVariableType.REAL.value: "real",
                        CosimVariableType.INTEGER.value: "integer",
                        CosimVariableType.BOOLEAN.value: "boolean"}.get(v.type)
                if kind is None:
                    continue
                cols.append(f"{comp}.{name}")
                refs.append((idx, v.reference, kind))
        from .master import System

        de = System(root)  # the DefaultExperiment, read as our master reads it
        t0 = de.start_time or 0.0
        t_stop = stop_time if stop_time is not None else de.stop_time
        n = int(round((t_stop - t0) / step_size))
        rows = []

        def sample(t):
            row = [t]
            for idx, ref, kind in refs:
                if kind == "real":
                    row.append(obs.last_real_values(idx, [ref])[0])
                elif kind == "integer":
                    row.append(float(obs.last_integer_values(idx, [ref])[0]))
                else:
                    row.append(float(obs.last_boolean_values(idx, [ref])[0]))
            rows.append(row)

        ex.step()  # initialization and the first step
        sample(t0 + step_size)
        for k in range(2, n + 1):
            ex.step()
            sample(t0 + k * step_size)
            if progress and k % 1000 == 0:
                progress(t0 + k * step_size, n, k)
        return cols, rows
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
