"""Result files that tell the truth: an existing result is left alone until
every check before a run has passed; the sidecar says ``running`` from the
first row on and a killed run is told apart from a finished one; SIGTERM
and SIGINT end a run cleanly (exit 143/130, sidecar ``interrupted``); a
refused write leaves whole rows and says why; read_csv refuses a cut file;
every CLI error is one line; temporary folders do not outlive their run;
a sweep reruns lost cases on resume and failed ones only when asked."""
import json
import os
import pathlib
import re
import resource
import signal
import subprocess
import sys
import time
import zipfile

import pytest

from hm440 import sweep, tempdirs
from hm440.results import ResultFileError, read_csv, read_result, read_status, status_path

HM440 = [sys.executable, "-m", "hm440.cli"]


def _cli(*args, **kw):
    return subprocess.run(HM440 + [str(a) for a in args], capture_output=True, text=True,
                          timeout=300, **kw)


def _variant(built, tmp_path, comp, name, value, ssp="HM440.ssp", ssd="SystemStructure"):
    """The shipped package unpacked with one parameter of one component's
    .ssv set to ``value`` (added when the .ssv does not bind it)."""
    d = tmp_path / f"v-{comp}-{name}-{value}"
    with zipfile.ZipFile(built[ssp]) as z:
        z.extractall(d)
    p = d / "resources" / f"{ssd}_{comp}.ssv"
    text = p.read_text()
    pat = re.compile(r'(<ssv:Parameter name="%s">\s*<ssv:\w+ value=")[^"]*' % re.escape(name))
    if pat.search(text):
        text = pat.sub(r"\g<1>" + value, text)
    else:
        text = text.replace("</ssv:Parameters>", f'<ssv:Parameter name="{name}"><ssv:Real '
                            f'value="{value}"/></ssv:Parameter></ssv:Parameters>')
    p.write_text(text)
    return d


@pytest.fixture
def old_result(tmp_path):
    """A finished 0.2 s reference result: (csv path, its bytes, its sidecar's bytes)."""
    out = tmp_path / "r.csv"
    r = _cli("reference", "open-loop", "--stop-time", "0.2", "--output", out)
    assert r.returncode == 0, r.stderr
    return out, out.read_bytes(), status_path(out).read_bytes()


def _one_line_error(r, code=2):
    assert r.returncode == code, (r.returncode, r.stderr)
    assert "Traceback" not in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1, r.stderr
    return r.stderr


@pytest.mark.parametrize("comp,name,value,says", [
    ("engine", "initial_engine_speed", "NaN", "must be finite"),
    ("engine", "initial_throttle", "200", "initial_throttle"),
    ("controller", "initial_gear", "7", "initial_gear"),
    ("transmission", "driveline.k", "-5", "driveline.k"),
])
def test_a_run_refused_before_its_first_row_leaves_the_old_result(
        built, tmp_path, old_result, comp, name, value, says):
    out, csv0, status0 = old_result
    d = _variant(built, tmp_path, comp, name, value)
    err = _one_line_error(_cli("simulate", d, "--stop-time", "0.1", "--output", out))
    assert says in err
    assert out.read_bytes() == csv0 and status_path(out).read_bytes() == status0


@pytest.mark.parametrize("args,says", [
    (["simulate", "{ssp}", "--stop-time", "-1"], "after the start time"),
    (["simulate", "{ssp}", "--stop-time", "inf"], "must be finite"),
    (["simulate", "{ssp}", "--stop-time", "nan"], "must be finite"),
    (["simulate", "{ssp}", "--step-size", "0"], "--step-size"),
    (["simulate", "{ssp}", "--output-interval", "0.0015"], "multiple of the step"),
    (["simulate", "{corrupt}"], "not a readable SSP package"),
    (["simulate", "{truncated}"], "not a readable SSP package"),
    (["simulate", "{ssp}", "--ssd", "Nope"], "Nope.ssd not in"),
    (["simulate", "{ssp}", "--set", "driveline.nope=1"], "driveline.nope: no such parameter"),
    (["simulate", "{ssp}", "--set", "driveline.mass=heavy"], "not a Real"),
    (["simulate", "{ssp}", "--set", "driveline.mass=-5"], "driveline.mass"),
    (["simulate", "{ssp}", "--set", "driveline.mass"], "give NAME=VALUE"),
    (["reference", "open-loop", "--stop-time", "-1"], "after the start time 0"),
    (["reference", "open-loop", "--stop-time", "nan"], "must be finite"),
    (["reference", "closed-loop", "--stop-time", "6"], "after the start time"),
])
def test_cli_errors_are_one_line_and_touch_nothing(built, tmp_path, old_result, args, says):
    out, csv0, status0 = old_result
    corrupt = tmp_path / "corrupt.ssp"
    corrupt.write_bytes(os.urandom(3000))
    truncated = tmp_path / "truncated.ssp"
    truncated.write_bytes(built["HM440.ssp"].read_bytes()[:30000])
    args = [a.format(ssp=built["HM440.ssp"], corrupt=corrupt, truncated=truncated) for a in args]
    err = _one_line_error(_cli(*args, "--output", out))
    assert says in err
    assert out.read_bytes() == csv0 and status_path(out).read_bytes() == status0


def _start(args, tmp_path):
    return subprocess.Popen(HM440 + [str(a) for a in args], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)


def _wait_for_rows(out, proc, n=300_000, timeout=120.0):
    """Wait until the run has written more than ``n`` bytes of rows."""
    t_end = time.monotonic() + timeout
    while time.monotonic() < t_end:
        assert proc.poll() is None, proc.communicate()
        if out.exists() and out.stat().st_size > n:
            return
        time.sleep(0.1)
    raise AssertionError("the run wrote no rows in time")


def test_a_killed_run_leaves_no_complete_sidecar(tmp_path, old_result):
    """A long run over an old complete result, killed by SIGKILL: the
    sidecar said ``running`` (with its process) from the first row on, and
    is read as ``killed`` afterwards; the CSV holds whole rows."""
    out, _, _ = old_result
    p = _start(["reference", "open-loop", "--stop-time", "200", "--output", out], tmp_path)
    _wait_for_rows(out, p)
    st = json.loads(status_path(out).read_text())
    assert st["state"] == "running" and st["complete"] is False and st["pid"] == p.pid
    p.kill()
    p.wait()
    st = read_status(out)
    assert st["state"] == "killed" and st["complete"] is False and str(p.pid) in st["error"]
    try:
        cols, rows = read_csv(out)
        assert len(rows) > 300
    except ResultFileError as e:  # killed inside a write: the cut line is named
        assert "line" in str(e)


@pytest.mark.parametrize("sig,code", [(signal.SIGTERM, 143), (signal.SIGINT, 130)])
@pytest.mark.parametrize("cmd", ["reference", "simulate"])
def test_sigterm_and_sigint_end_a_run_cleanly(built, tmp_path, sig, code, cmd):
    out = tmp_path / "run.csv"
    args = (["reference", "open-loop"] if cmd == "reference"
            else ["simulate", built["HM440.ssp"]]) + ["--stop-time", "200", "--output", out]
    before = {p.name for p in pathlib.Path(tempfile_dir()).glob("hm440-*")}
    p = _start(args, tmp_path)
    _wait_for_rows(out, p)
    p.send_signal(sig)
    _, err = p.communicate(timeout=60)
    assert p.returncode == code, err
    assert "Python error" not in err and "KeyboardInterrupt" not in err and "Traceback" not in err
    assert f"interrupted by {signal.Signals(sig).name}" in err
    st = json.loads(status_path(out).read_text())
    assert st["state"] == "interrupted" and st["complete"] is False
    cols, rows = read_csv(out)  # whole rows only
    assert st["rows"] == len(rows) and st["last_time"] == rows[-1][0]
    left = {p_.name for p_ in pathlib.Path(tempfile_dir()).glob(f"hm440-*-{p.pid}-*")}
    assert not left - before, left


def tempfile_dir():
    import tempfile

    return tempfile.gettempdir()


def _limit_file_size(n):
    def f():
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)  # EFBIG instead of a kill
        resource.setrlimit(resource.RLIMIT_FSIZE, (n, n))
    return f


@pytest.mark.parametrize("cmd", ["reference", "simulate"])
def test_a_refused_write_ends_the_run_on_a_whole_row(built, tmp_path, cmd):
    """The file size limit (EFBIG, as a full disk's ENOSPC) reached in the
    middle of a run: exit 1, one message, the CSV ends on its last whole
    row and the sidecar says write-error with the row count."""
    out = tmp_path / "run.csv"
    args = (["reference", "open-loop"] if cmd == "reference"
            else ["simulate", built["HM440.ssp"]]) + ["--stop-time", "30", "--output", out]
    r = subprocess.run(HM440 + [str(a) for a in args], capture_output=True, text=True,
                       timeout=300, preexec_fn=_limit_file_size(700_000))
    assert r.returncode == 1, r.stderr
    assert "Traceback" not in r.stderr and "File too large" in r.stderr
    st = json.loads(status_path(out).read_text())
    assert st["state"] == "write-error" and "File too large" in st["error"]
    cols, rows = read_csv(out)
    assert st["rows"] == len(rows) > 100 and st["last_time"] == rows[-1][0]
    assert out.read_bytes().endswith(b"\n")


def test_a_full_disk_ends_the_run_on_a_whole_row(built, tmp_path):
    """The measurement as reported: a 1 MiB tmpfs (needs mount rights)."""
    mnt = tmp_path / "tiny"
    mnt.mkdir()
    r = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=1m", "tmpfs", str(mnt)],
                       capture_output=True, text=True)
    if r.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here ({r.stderr.strip()}); "
                    "test_a_refused_write_ends_the_run_on_a_whole_row covers the same path")
    try:
        for cmd in (["reference", "open-loop"], ["simulate", built["HM440.ssp"]]):
            out = mnt / "run.csv"
            r = _cli(*cmd, "--stop-time", "30", "--output", out)
            assert r.returncode == 1 and "No space left on device" in r.stderr, r.stderr
            assert "Traceback" not in r.stderr
            st = json.loads(status_path(out).read_text())
            assert st["state"] == "write-error"
            cols, rows = read_csv(out)
            assert st["rows"] == len(rows) > 100
            out.unlink()
            status_path(out).unlink()
    finally:
        subprocess.run(["umount", str(mnt)], check=False)


def test_read_csv_refuses_cut_and_short_rows(tmp_path):
    p = tmp_path / "x.csv"
    p.write_text("time,a,b\n0.0,1.0,2.0\n0.001,1.5,2.25")  # cut inside the last number
    with pytest.raises(ResultFileError, match=r"line 3: the last line is cut"):
        read_csv(p)
    p.write_text("time,a,b\n0.0,1.0,2.0\n0.001,1.5\n")
    with pytest.raises(ResultFileError, match=r"line 3: 2 fields where the header has 3"):
        read_csv(p)
    p.write_text("time,a,b\n0.0,1.0,x\n")
    with pytest.raises(ResultFileError, match=r"line 2"):
        read_csv(p)
    p.write_text("time,a,b\n0.0,1.0,2.0\n")
    assert read_csv(p) == (["time", "a", "b"], [[0.0, 1.0, 2.0]])


def test_report_of_a_cut_result_is_one_line(tmp_path):
    p = tmp_path / "x.csv"
    p.write_text("time,a\n0.0,1.0\n0.001,1.")
    r = _cli("report", p, "--output", tmp_path / "m.json")
    assert "line 3" in _one_line_error(r)


def test_folders_of_a_killed_run_are_removed_by_the_next(tmp_path):
    """A folder named for a process that no longer exists goes; one of a
    live process (this one) stays."""
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    root = tmp_path / "tmp"
    root.mkdir()
    orphan = root / f"hm440-ssp-{dead.pid}-abc"
    (orphan / "resources").mkdir(parents=True)
    mine = root / f"hm440-fmu-{os.getpid()}-abc"
    mine.mkdir()
    other = root / "hm440-notours"
    other.mkdir()
    assert tempdirs.remove_orphans(root) == [orphan]
    assert not orphan.exists() and mine.exists() and other.exists()


def _set_status(path, status, error):
    import pyarrow as pa
    import pyarrow.parquet as pq

    row = pq.read_table(path).to_pylist()[0]
    row.update(status=status, error=error)
    pq.write_table(pa.Table.from_pylist([row]), path)


def test_a_sweep_reruns_lost_cases_and_failed_ones_only_when_asked(built, tmp_path):
    spec = tmp_path / "s.toml"
    spec.write_text(f'ssp = "{built["ClosedLoop12.ssp"]}"\nkind = "closed_loop"\n'
                    'stop_time = 7.3\ntimeout = 120\nmetrics = ["t1"]\n[sampling]\n'
                    'method = "grid"\n[parameters]\n'
                    '"controller.closed_loop.eta1" = {values = [3e6, 6e6]}\n')
    out = tmp_path / "out"
    assert sweep.run_sweep(spec, out, workers=1, progress=False, plots=False)["ran"] == 2
    a, b = sorted((out / "cases").glob("*.parquet"))
    _set_status(a, "lost", "KilledWorker: the worker died")
    _set_status(b, "error", "MasterError: the model failed")
    r = sweep.run_sweep(spec, out, workers=1, progress=False, plots=False)
    assert (r["ran"], r["skipped"]) == (1, 1)  # the lost one only
    rows = {row["case"]: row for row in sweep.read_results(out)}
    assert rows[a.stem]["status"] == "ok"
    assert rows[b.stem]["status"] == "error" and "the model failed" in rows[b.stem]["error"]
    r = sweep.run_sweep(spec, out, workers=1, progress=False, plots=False, retry_failed=True)
    assert (r["ran"], r["skipped"]) == (1, 1)
    assert {row["status"] for row in sweep.read_results(out)} == {"ok"}


def test_rows_are_formatted_in_bulk_and_read_back_to_the_last_bit(tmp_path):
    """The sink formats its rows in blocks (not value by value in Python);
    every double reads back as the same double, the awkward ones too, across
    a block boundary."""
    import random

    from hm440.results import ArrowSink, CsvSink, read_result

    rnd = random.Random(3)
    special = [0.1, 1 / 3, -0.0, 0.0, 5e-324, 2.2250738585072014e-308, 1.7976931348623157e308,
               -1e-7, 123456789012345680.0, 1e16, 0.30000000000000004, 2.0 ** 53 + 2]
    rows = []
    for i in range(2 * ArrowSink.BLOCK_ROWS + 17):  # (CSV's blocks are smaller)
        r = [i * 1e-3] + [rnd.choice(special) if rnd.random() < 0.3 else
                          rnd.uniform(-1, 1) * 10.0 ** rnd.randint(-300, 300) for _ in range(9)]
        rows.append(r)
    for name, sink_class in (("r.csv", CsvSink), ("r.arrow", ArrowSink)):
        with sink_class(tmp_path / name, [f"c{j}" for j in range(10)]) as sink:
            for r in rows:
                sink.row(r)
        cols, back = read_result(tmp_path / name)
        assert cols == [f"c{j}" for j in range(10)] and len(back) == len(rows)
        for a, b in zip(rows, back):
            assert [x.hex() for x in a] == [x.hex() for x in b], name


def test_an_arrow_result_is_the_csv_one_and_a_cut_one_is_refused(built, tmp_path):
    """``--output F.arrow``: the same columns, rows and sidecar as the CSV of
    the same run, bit for bit; a file cut inside a block of rows is refused
    naming the file; one cut at a block's end reads as the rows before it."""
    from hm440.cli import main

    out = {}
    for name in ("run.csv", "run.arrow"):
        assert main(["simulate", str(built["HM440.ssp"]), "--stop-time", "0.6",
                     "--output-interval", "0.001", "--output", str(tmp_path / name)]) == 0
        out[name] = read_result(tmp_path / name)
        assert read_status(tmp_path / name)["rows"] == len(out[name][1]) == 601
    assert out["run.arrow"] == out["run.csv"]
    # hm440 report takes either: the same metrics
    for name in ("run.csv", "run.arrow"):
        assert main(["report", str(tmp_path / name),
                     "--output", str(tmp_path / f"{name}.json")]) == 0
    assert (tmp_path / "run.arrow.json").read_text() == (tmp_path / "run.csv.json").read_text()
    data = (tmp_path / "run.arrow").read_bytes()
    (tmp_path / "cut.arrow").write_bytes(data[:len(data) // 2])
    with pytest.raises(ResultFileError, match="cut.arrow"):
        read_result(tmp_path / "cut.arrow")


def test_the_sidecar_gives_every_columns_unit(tmp_path):
    """The sidecar's "units": the SI unit of each Real column with one, from
    the FMUs' interface; counts and flags are not listed."""
    from hm440.cli import main
    from hm440.fmu import interfaces

    csv = tmp_path / "r.csv"
    assert main(["reference", "open-loop", "--stop-time", "0.05", "--output", str(csv),
                 "--quiet"]) == 0
    status = json.loads(csv.with_name(csv.name + ".status.json").read_text())
    units = status["units"]
    header = csv.read_text().splitlines()[0].split(",")
    assert set(units) <= set(header)
    assert units["time"] == "s" and units["transmission.shaft_torque"] == "N.m"
    assert units["transmission.turbine_speed"] == "rad/s" and units["controller.p_C2"] == "Pa"
    assert "transmission.gear" not in units and "transmission.locked_C2" not in units
    by_name = {f"{c.lower()}.{v.name}": v for c, vs in interfaces.ALL.items() for v in vs}
    for col in header[1:]:
        v = by_name[col]
        assert (col in units) == (v.type == "Real" and v.unit not in ("", "1")), col
