"""The README's commands do what it says: the one-FMU example, run as
written (in a fresh folder, the venv's programs), writes engine.csv and
engine.png; the two first commands are the ones .ci/run runs."""
from __future__ import annotations

import os
import pathlib
import re
import shlex
import subprocess
import sys

ROOT = pathlib.Path(__file__).resolve().parents[1]
README = (ROOT / "README.md").read_text()


def _blocks():
    return re.findall(r"```sh\n(.*?)```", README, re.S)


def test_the_first_commands_are_the_ones_ci_runs():
    first = _blocks()[0].strip().splitlines()
    assert len(first) == 2
    ci = (ROOT / ".ci" / "run").read_text()
    # the test command, as CI runs it (CI runs in the checkout: same venv, same command)
    assert first[1] == "python3 -m venv .venv && .venv/bin/pip install -e '.[test]' && " \
                       ".venv/bin/python -m pytest"
    assert "python3 -m venv .venv && .venv/bin/pip install -q -e '.[test]' && " \
           ".venv/bin/python -m pytest\n" in ci
    assert first[0] == "python3 -m venv .venv && .venv/bin/pip install -e '.[test]' && " \
                       ".venv/bin/hm440 reproduce --out out"
    # and the main job as written, after the tests
    assert "python3 -m venv .venv && .venv/bin/pip install -q -e '.[test]' && " \
           ".venv/bin/hm440 reproduce --out out\n" in ci


def test_the_one_fmu_example_writes_its_file_and_plot(tmp_path):
    """The README's "Run one FMU alone" block, each line as written, in an
    empty folder (.venv/bin/ is this interpreter's folder)."""
    block = next(b for b in _blocks() if "fmpy simulate" in b)
    venv_bin = pathlib.Path(sys.executable).parent
    env = {**os.environ, "MPLBACKEND": "Agg"}
    for line in block.strip().splitlines():
        args = [a.replace(".venv/bin/", f"{venv_bin}/", 1) if a.startswith(".venv/bin/") else a
                for a in shlex.split(line)]
        r = subprocess.run(args, cwd=tmp_path, capture_output=True, text=True, timeout=600,
                           env=env)
        assert r.returncode == 0, (line, r.stdout[-2000:], r.stderr[-2000:])
    csv = (tmp_path / "engine.csv").read_text().splitlines()
    assert csv[0].startswith('"time"') or csv[0].startswith("time"), csv[0]
    assert len(csv) == 1 + 1001  # 0 to 1 s at 1 ms
    png = (tmp_path / "engine.png").read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) > 10_000
