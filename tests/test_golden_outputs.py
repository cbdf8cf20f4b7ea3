"""Issue 14: a restructure with no change of results.  Every output of the
open-loop and closed-loop reference runs and of our master on both SSPs
equals tests/golden_outputs.npz to 1e-12 of its column's scale (see
tests/golden.py; rewritten only with a reviewed change of results)."""
import numpy as np
import pytest

import golden


@pytest.fixture(scope="module")
def stored():
    with np.load(golden.FILE) as z:
        return {k: z[k] for k in z.files}


@pytest.mark.parametrize("which", ["reference", "master"])
def test_outputs_equal_the_golden_file(stored, which, tmp_path, built):
    runs = (golden.reference_runs() if which == "reference"
            else golden.master_runs(tmp_path, built["HM440.ssp"]))
    bad = []
    for name, cols, rows in runs:
        bad += golden.compare(name, cols, rows, stored)
    assert not bad, "\n".join(bad[:20])


def test_the_comparison_sees_a_change(stored):
    """The check can fail: a 1e-10 relative change of one value is reported."""
    name = "closed_loop_sampled"
    cols = list(stored[f"{name}.columns"])
    rows = np.repeat(stored[f"{name}.values"], 1, axis=0)
    full = np.zeros((rows.shape[0] * golden.EVERY - (golden.EVERY - 1), rows.shape[1]))
    full[::golden.EVERY] = rows
    assert golden.compare(name, cols, full, stored) == []
    full[golden.EVERY * 3, 5] *= 1 + 1e-10
    (msg,) = golden.compare(name, cols, full, stored)
    assert cols[5] in msg
