"""Results written as a run goes: rows on disk up to a failure, a status
sidecar, a non-zero exit with the reason; --output-interval; the step-size
warning of hm440 simulate."""
import json
import zipfile

import pytest

from hm440.cli import main
from hm440.cosim.master import Master, MasterError, System
from hm440.results import CsvSink, read_csv, status_path


def _variant(built, tmp_path, comp, params):
    """The shipped SSP with extra parameters {name: (value, unit)} in one
    component's .ssv."""
    d = tmp_path / "variant"
    with zipfile.ZipFile(built["HM440.ssp"]) as z:
        z.extractall(d)
    p = d / "resources" / f"SystemStructure_{comp}.ssv"
    extra = "".join(f'<ssv:Parameter name="{n}"><ssv:Real value="{v}" unit="{u}"/>'
                    "</ssv:Parameter>" for n, (v, u) in params.items())
    p.write_text(p.read_text().replace("</ssv:Parameters>", extra + "</ssv:Parameters>"))
    return d


def test_a_failed_step_keeps_the_rows_and_says_why(built, tmp_path, capsys):
    """A turbine inertia at the bottom of its declared range (1e-6 kg.m2, 56 000
    times the HM440's: a valid parameter, an absurd value): after the 1-2
    command (6.413 s) the stick-slip events of the nearly massless turbine
    pile up; the Transmission's step fails mid-run."""
    d = _variant(built, tmp_path, "transmission", {"inertias.I_T": ("1e-6", "kg.m2")})
    out = tmp_path / "run.csv"
    rc = main(["simulate", str(d), "--stop-time", "7", "--output", str(out)])
    err = capsys.readouterr().err
    assert rc == 1
    cols, rows = read_csv(out)
    status = json.loads(status_path(out).read_text())
    assert status["complete"] is False and status["rows"] == len(rows) > 1000
    assert status["state"] == "failed"
    assert status["last_time"] == pytest.approx(rows[-1][0])
    assert "transmission" in status["error"] and "fmi2DoStep" in status["error"]
    assert "keeps its state" in err and str(out) in err
    assert 6.413 < rows[-1][0] < 7.0  # stopped mid-run, every row before it kept


def test_output_interval_and_status(built, tmp_path):
    out = tmp_path / "run.csv"
    assert main(["simulate", str(built["HM440.ssp"]), "--stop-time", "0.5",
                 "--output-interval", "0.01", "--output", str(out)]) == 0
    cols, rows = read_csv(out)
    assert len(rows) == 51 and rows[1][0] == pytest.approx(0.01)
    assert json.loads(status_path(out).read_text())["complete"] is True
    assert main(["simulate", str(built["HM440.ssp"]), "--stop-time", "0.5",
                 "--output-interval", "0.0015", "--output", str(out)]) == 2
    ref = tmp_path / "ref.csv"
    assert main(["reference", "open-loop", "--stop-time", "0.5", "--output-interval", "0.1",
                 "--output", str(ref)]) == 0
    cols, rows = read_csv(ref)
    assert [r[0] for r in rows] == pytest.approx([0.0, 0.1, 0.2, 0.3, 0.4, 0.5])


def test_coarse_step_warns(built, tmp_path, capsys):
    out = tmp_path / "run.csv"
    assert main(["simulate", str(built["HM440.ssp"]), "--stop-time", "0.05", "--step-size",
                 "0.005", "--output", str(out)]) == 0
    assert "coarser than the 2 ms" in capsys.readouterr().err
    assert main(["simulate", str(built["HM440.ssp"]), "--stop-time", "0.05", "--step-size",
                 "0.002", "--output", str(out)]) == 0
    assert "coarser" not in capsys.readouterr().err


def test_sink_records_an_exception(tmp_path):
    p = tmp_path / "x.csv"
    with pytest.raises(RuntimeError):
        with CsvSink(p, ["time", "a"]) as s:
            s.row([0.0, 1.0])
            raise RuntimeError("boom")
    st = json.loads(status_path(p).read_text())
    assert {k: st[k] for k in ("state", "complete", "rows", "last_time", "columns", "error")} \
        == {"state": "failed", "complete": False, "rows": 1, "last_time": 0.0, "columns": 2,
            "error": "RuntimeError: boom"}
    assert read_csv(p) == (["time", "a"], [[0.0, 1.0]])


def test_rows_at_an_output_interval_are_the_rows_of_every_step(built, tmp_path):
    """Points whose row is not kept are exchanged without reading the
    recorded outputs; the rows kept are those of a run that records every
    step, to the last bit (the closed 1-2 shift, whose decisions are read
    as outputs, from its start through t1)."""
    every, sparse = tmp_path / "every.csv", tmp_path / "sparse.csv"
    for out, dt in ((every, "0.001"), (sparse, "0.007")):
        assert main(["simulate", str(built["ClosedLoop12.ssp"]), "--stop-time", "7.4",
                     "--output-interval", dt, "--output", str(out)]) == 0
    cols, rows = read_csv(every)
    cols2, rows2 = read_csv(sparse)
    assert cols2 == cols and len(rows2) == 72
    assert rows2 == rows[::7]
    assert any(r[cols.index("controller.eps1")] != 0.0 for r in rows2)  # the loop ran


class _RowSink:
    """A sink that takes rows one at a time (no block of its own): the
    master then runs one point a call of its stepper."""

    def __init__(self, every=1):
        self.every, self.offered, self.rows = every, 0, []

    def row(self, values):
        if self.offered % self.every == 0:
            self.rows.append(list(values))
        self.offered += 1


def _run(built, pkg, sink, schedule="gauss-seidel", stop=None, reports=None, tmp_path=None):
    with System(built[pkg]) as system, Master(system, schedule=schedule) as m:
        if isinstance(sink, int):  # a CsvSink keeping every sink-th row, read back
            path = tmp_path / "block.csv"
            with CsvSink(path, m.columns(), sink) as s:
                m.run(stop_time=stop, sink=s, progress=lambda *a: reports.append(a))
            return read_csv(path)[1]
        m.run(stop_time=stop, sink=sink, progress=lambda *a: reports.append(a))
        return sink.rows


@pytest.mark.parametrize("schedule", ["gauss-seidel", "jacobi"])
def test_points_run_many_a_call_give_the_rows_of_one_point_a_call(built, tmp_path, schedule):
    """With a sink that lends its block (CsvSink), the master's stepper runs
    many points a call and writes each kept row straight into the block;
    with a sink of rows, one point a call.  The same rows to the last bit and
    the same progress reports, at every step and at an interval (7 ms: kept
    rows fall across the blocks' edges), over the closed 1-2 shift."""
    for every in (1, 7):
        reports = {"block": [], "row": []}
        block = _run(built, "ClosedLoop12.ssp", every, schedule, None, reports["block"], tmp_path)
        rows = _run(built, "ClosedLoop12.ssp", _RowSink(every), schedule, None, reports["row"])
        assert len(rows) == len(block) == 1600 // every + 1
        assert block == rows
        assert reports["block"] == reports["row"] and len(reports["row"]) == 1


def test_a_run_without_a_record_ends_where_a_recorded_one_does(built):
    """Without a record the points run many a call with no row at all: the
    FMUs end in the state of a recorded run (their outputs at the stop time
    equal its last row)."""
    with System(built["HM440.ssp"]) as system, Master(system) as m:
        cols, rows = m.run(stop_time=6.6)
        m.run(stop_time=6.6, record=False)
        after = [m.get(c, v) for c, v in m.outputs()]
    assert after == rows[-1][1:] and rows[-1][0] == pytest.approx(6.6)


def test_a_failed_step_keeps_the_rows_of_one_point_a_call(built, tmp_path):
    """The failed run of the first test, in blocks and one point a call: the
    same rows up to and with the failed step's point."""
    d = _variant(built, tmp_path, "transmission", {"inertias.I_T": ("1e-6", "kg.m2")})
    got = {}
    for kind in ("block", "row"):
        with System(d) as system, Master(system) as m:
            sink = CsvSink(tmp_path / "f.csv", m.columns(), 1) if kind == "block" else _RowSink()
            with pytest.raises(MasterError, match="transmission: fmi2DoStep at t = 6.6"):
                m.run(stop_time=7.0, sink=sink)
            if kind == "block":
                sink.close(error="failed")
                got[kind] = read_csv(tmp_path / "f.csv")[1]
            else:
                got[kind] = sink.rows
    assert got["block"] == got["row"] and 6.413 < got["row"][-1][0] < 7.0
