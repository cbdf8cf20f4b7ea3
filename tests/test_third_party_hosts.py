"""The FMUs in two third-party C hosts, each built from the sources in
third_party/hosts/: fmusim (the Modelica Reference-FMUs' host, which stops
at the first status above fmi2OK) runs every FMU alone on its start values
for 10 s with an empty environment, exit 0; the FMU Compliance Checker
reports 0 warnings and 0 errors on every FMU."""
import os
import pathlib
import subprocess

import pytest

HOSTS = pathlib.Path(__file__).resolve().parents[1] / "third_party" / "hosts"
REQUIRED = bool(os.environ.get("HM440_REQUIRE_THIRD_PARTY"))
FMUS = ["Engine", "Transmission", "Driveline", "Controller"]
#: the hosts build from source (a minute or two): run once in CI (.ci/run), not
#: in the README's test command
pytestmark = pytest.mark.ci_only


def _build(script, tmp_path_factory):
    out = tmp_path_factory.mktemp(script.split("_")[1].split(".")[0])
    r = subprocess.run(["bash", str(HOSTS / script), str(out)], capture_output=True,
                       text=True, timeout=900)
    binary = pathlib.Path(r.stdout.strip().splitlines()[-1]) if r.stdout.strip() else None
    if r.returncode != 0 or binary is None or not binary.exists():
        logs = "; ".join(f"{p.name}: {p.read_text()[-400:]}" for p in out.glob("*.log"))
        why = f"{script} failed ({r.stderr.strip()[-300:]} {logs})"
        if REQUIRED:
            pytest.fail(f"{why}; required here (HM440_REQUIRE_THIRD_PARTY)")
        pytest.skip(why)
    return binary


@pytest.fixture(scope="module")
def fmusim(tmp_path_factory):
    return _build("build_fmusim.sh", tmp_path_factory)


@pytest.fixture(scope="module")
def fmuchecker(tmp_path_factory):
    return _build("build_fmuchecker.sh", tmp_path_factory)


@pytest.mark.parametrize("name", FMUS)
def test_fmusim_runs_each_fmu_alone_for_10_s(any_build, fmusim, tmp_path, name):
    out = tmp_path / f"{name}.csv"
    r = subprocess.run(["env", "-i", str(fmusim), "--interface-type", "cs", "--stop-time", "10",
                        "--output-interval", "0.001", "--output-file", str(out),
                        str(any_build["fmus"] / f"{name}.fmu")],
                       capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, (r.stdout[-2000:], r.stderr[-2000:])
    rows = out.read_text().splitlines()
    assert len(rows) == 10_001 + 1  # header and every 1 ms to 10 s
    assert abs(float(rows[-1].split(",")[0]) - 10.0) < 1e-9

@pytest.mark.parametrize("name", FMUS)
def test_the_compliance_checker_finds_nothing(any_build, fmuchecker, tmp_path, name):
    r = subprocess.run([str(fmuchecker), "-k", "cs", "-s", "10", "-h", "0.001", "-l", "3",
                        "-o", str(tmp_path / "out.csv"), str(any_build["fmus"] / f"{name}.fmu")],
                       capture_output=True, text=True, timeout=600, cwd=tmp_path)
    text = r.stdout + r.stderr
    assert r.returncode == 0, text[-3000:]
    assert "\t0 Warning(s)" in text and "\t0 Error(s)" in text, text[-3000:]
