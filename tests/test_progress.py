"""Progress of long runs off a terminal: a line at every tenth and at least
every 30 s, none with --quiet (hm440.progress; the commands that use it)."""
import io
import re
import subprocess
import sys

from hm440.progress import Progress


class _Clock:
    def __init__(self):
        self.now = 0.0

    def __call__(self):
        return self.now


def _lines(stream):
    return [ln for ln in stream.getvalue().splitlines() if ln]


def test_a_line_at_every_tenth_and_none_between():
    out, clock = io.StringIO(), _Clock()
    p = Progress("run", 30.0, "s simulated", stream=out, clock=clock, tty=False)
    for k in range(1, 301):  # 0.1 s of the run per second of wall time
        clock.now = k * 0.1
        p.to(k * 0.1)
    p.close()
    lines = _lines(out)
    pcts = [int(re.match(r"run: (\d+) % \(", ln).group(1)) for ln in lines]
    assert pcts == [10, 20, 30, 40, 50, 60, 70, 80, 90], lines
    assert lines[2] == "run: 30 % (9 of 30 s simulated, 9 s elapsed)"


def test_a_line_at_least_every_30_s_of_a_slow_run():
    out, clock = io.StringIO(), _Clock()
    p = Progress("run", 1000.0, "s simulated", stream=out, clock=clock, tty=False)
    for k in range(1, 101):  # 1 % per 10 s: a tenth takes 100 s
        clock.now = 10.0 * k
        p.to(float(k))
    lines = _lines(out)
    # 1000 s of wall time: a line every 30 s (times 30, 60, 90 ...) and at each tenth
    assert 33 <= len(lines) <= 33 + 10, lines
    assert not any(ln.startswith("run: 100 %") for ln in lines)


def test_an_unknown_total_prints_on_time_only():
    out, clock = io.StringIO(), _Clock()
    p = Progress("run", None, "s simulated", stream=out, clock=clock, tty=False)
    for k in range(1, 121):
        clock.now = float(k)
        p.to(k * 0.5)
    assert _lines(out) == ["run: (15 s simulated, 30 s elapsed)",
                           "run: (30 s simulated, 60 s elapsed)",
                           "run: (45 s simulated, 90 s elapsed)",
                           "run: (60 s simulated, 120 s elapsed)"]


def test_quiet_prints_nothing():
    out, clock = io.StringIO(), _Clock()
    p = Progress("run", 10.0, "s", quiet=True, stream=out, clock=clock, tty=False)
    for k in range(1, 101):
        clock.now = 100.0 * k
        p.to(k * 0.1)
    p.close()
    assert out.getvalue() == ""


def test_simulate_off_a_terminal_says_how_far_it_is(built, tmp_path):
    """`hm440 simulate` with stderr to a pipe (a log, CI): progress lines on
    stderr; with --quiet none, and the result the same."""
    base = [sys.executable, "-m", "hm440.cli", "simulate", str(built["HM440.ssp"]),
            "--stop-time", "2", "--output-interval", "0.1"]
    r = subprocess.run(base + ["--output", str(tmp_path / "a.csv")], capture_output=True,
                       text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    lines = [ln for ln in r.stderr.splitlines() if ln.startswith("hm440 simulate: ")]
    assert lines and all(re.fullmatch(r"hm440 simulate: \d+ % \([\d.]+ of 2 s simulated, "
                                      r"\d+ s elapsed\)", ln) for ln in lines), r.stderr
    q = subprocess.run(base + ["--output", str(tmp_path / "b.csv"), "--quiet"],
                       capture_output=True, text=True, timeout=300)
    assert q.returncode == 0 and "%" not in q.stderr, q.stderr
    assert (tmp_path / "a.csv").read_text() == (tmp_path / "b.csv").read_text()
