"""Golden outputs for the restructure of issue 14: every recorded output of
the open-loop and closed-loop reference runs (continuous, and sampled with
the shipped gains) and of our master on both SSPs, sampled every
``EVERY``-th row, stored in tests/golden_outputs.npz.  A restructure must
leave them equal to 1e-12 (relative to each column's scale);
tests/test_golden_outputs.py checks it.

Write (after a reviewed change of results only): python tests/golden.py --write
"""
from __future__ import annotations

import pathlib
import sys

import numpy as np

HERE = pathlib.Path(__file__).resolve().parent
FILE = HERE / "golden_outputs.npz"
EVERY = 25
#: the master runs are cut short (the reference runs are complete)
MASTER_STOP = {"SystemStructure": 8.0, "ClosedLoop12": None}


def reference_runs():
    from dataclasses import replace

    from hm440.scenarios import SAMPLED_GAINS
    from hm440.params import DEFAULT
    from hm440.reference import closed_loop, open_loop

    cols, rows, _ = open_loop()
    yield "open_loop", cols, rows
    cols, rows, _ = closed_loop()
    yield "closed_loop_continuous", cols, rows
    sampled = replace(DEFAULT, closed_loop=replace(DEFAULT.closed_loop, **SAMPLED_GAINS))
    cols, rows, _ = closed_loop(sampled, continuous=False)
    yield "closed_loop_sampled", cols, rows


def master_runs(out: pathlib.Path, pkg=None):
    """Our master's runs of every SSD of HM440.ssp: ``pkg`` (a built package),
    else the FMUs and the package built into ``out``."""
    from hm440.cosim import ssp
    from hm440.cosim.master import simulate
    from hm440.fmu.build import ROOT, build_all

    if pkg is None:
        build_all(out / "fmus", progress=lambda *a: None)
        pkg = ssp.package(out / "HM440.ssp", ROOT / "ssp", out / "fmus")
    for name, stop in MASTER_STOP.items():
        cols, rows = simulate(pkg, ssd=name, stop_time=stop)
        yield f"master_{name}", cols, rows


def table(cols, rows) -> tuple[np.ndarray, np.ndarray]:
    a = np.asarray(rows, dtype=float)[::EVERY]
    return np.asarray(cols), a


def write(out: pathlib.Path):
    data = {}
    for name, cols, rows in [*reference_runs(), *master_runs(out)]:
        c, a = table(cols, rows)
        data[f"{name}.columns"], data[f"{name}.values"] = c, a
    np.savez_compressed(FILE, **data)
    print(f"wrote {FILE} ({FILE.stat().st_size // 1024} KiB, {len(data) // 2} runs)")


def compare(name: str, cols, rows, golden) -> list[str]:
    """Differences from the golden file, one line per column that moved by
    more than 1e-12 of its scale (max |value| over the run, at least 1).
    Columns added since (an interface extended) are not compared; a golden
    column that is gone is a difference."""
    c, a = table(cols, rows)
    gc, ga = golden[f"{name}.columns"], golden[f"{name}.values"]
    gone = sorted(set(gc) - set(c))
    if gone:
        return [f"{name}: columns gone: {gone}"]
    if a.shape[0] != ga.shape[0]:
        return [f"{name}: {a.shape[0]} sampled rows, golden {ga.shape[0]}"]
    index = {col: j for j, col in enumerate(c)}
    c, a = gc, a[:, [index[col] for col in gc]]
    bad = []
    for j, col in enumerate(c):
        scale = max(1.0, float(np.nanmax(np.abs(ga[:, j]))))
        d = np.abs(a[:, j] - ga[:, j])
        same_nan = np.isnan(a[:, j]) & np.isnan(ga[:, j])
        d[same_nan] = 0.0
        worst = float(np.nanmax(d)) if d.size else 0.0
        if not worst <= 1e-12 * scale or np.isnan(d).any():
            i = int(np.nanargmax(d))
            bad.append(f"{name}: {col} moved by {worst:.3g} (scale {scale:.3g}) at "
                       f"t = {ga[i, 0]:.4f} s: {ga[i, j]!r} -> {a[i, j]!r}")
    return bad


if __name__ == "__main__":
    import tempfile

    if "--write" not in sys.argv:
        raise SystemExit(__doc__)
    with tempfile.TemporaryDirectory() as tmp:
        write(pathlib.Path(tmp))
