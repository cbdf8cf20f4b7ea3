"""Issue 18: parametric studies on dask.distributed (hm440 sweep): a 4-case
sweep on a LocalCluster of worker processes, resume, a failing case that
does not stop the study, the spec's checks, seeded sampling."""
import math
import re

import pytest

from hm440 import sweep

METRICS = ["max_abs_eps1_rel", "t_end", "T_S_peak_to_peak_after_Nm"]


def _spec(tmp_path, pkg, params, sampling='method = "grid"', name="s.toml", stop=8.1):
    text = (f'ssp = "{pkg}"\nkind = "closed_loop"\nstop_time = {stop}\ntimeout = 120\n'
            f"metrics = {METRICS!r}\n[sampling]\n{sampling}\n[parameters]\n{params}\n")
    path = tmp_path / name
    path.write_text(text.replace("'", '"'))
    return path


@pytest.fixture(scope="module")
def study(built, tmp_path_factory):
    """The plant's inertias x0.95/x1.05 (I_T with I_CR and I_SI) by eta1
    3e6/6e6: four closed-loop cases on two worker processes."""
    tmp = tmp_path_factory.mktemp("sweep")
    spec = _spec(tmp, built["ClosedLoop12.ssp"],
                 '"transmission.inertias.I_T" = {scale = [0.95, 1.05], also = '
                 '["transmission.inertias.I_CR", "transmission.inertias.I_SI"]}\n'
                 '"controller.closed_loop.eta1" = {values = [3e6, 6e6]}')
    out = tmp / "out"
    summary = sweep.run_sweep(spec, out, workers=2, progress=False, csv=True)
    return spec, out, summary


def test_a_four_case_sweep_on_a_local_cluster(study):
    spec, out, summary = study
    assert summary == {**summary, "cases": 4, "ran": 4, "skipped": 0, "failed": 0}
    rows = sweep.read_results(out)
    assert len(rows) == 4 and {r["status"] for r in rows} == {"ok"}
    for r in rows:
        # the also-parameters move with their axis: the same factor of their nominal
        f = r["transmission.inertias.I_T"] / 0.05623
        assert f == pytest.approx(0.95) or f == pytest.approx(1.05)
        assert r["transmission.inertias.I_CR"] == pytest.approx(0.005806 * f)
        assert r["transmission.inertias.I_SI"] == pytest.approx(0.00102 * f)
        # every case completes the shift: at t_f = 7.549 s, or where C2 is seen
        # locked up to 5 ms before it (heavier inertias: 7.546 s); a loop given
        # up ends it more than 100 ms earlier
        assert 7.549 - 5e-3 <= r["t_end"] <= 7.549 + 1e-9, r
        assert 0.0 < r["max_abs_eps1_rel"] < 0.01 and r["wall_s"] > 0.0
    # an inertia error and a gain each change the answer (really different runs)
    assert len({round(r["max_abs_eps1_rel"], 9) for r in rows}) == 4
    for f in ("results.parquet", "results.csv", "summary.md", "spec.toml", "study.json"):
        assert (out / f).exists(), f
    assert (out / "spec.toml").read_text() == spec.read_text()
    assert len(list((out / "plots").glob("*.png"))) == len(METRICS) * 2 + len(METRICS)
    # the summary: units, every case, the figures; the same as one page
    text = (out / "summary.md").read_text()
    assert "| max_abs_eps1_rel | fraction |" in text and "| t_end | s |" in text
    assert "| T_S_peak_to_peak_after_Nm | N.m |" in text
    table = text.split("## Every case")[1].split("##")[0]
    head = table.strip().splitlines()[0]
    assert "transmission.inertias.I_T (kg.m2)" in head and "t_end (s)" in head
    assert sum(line.startswith("| `") for line in table.splitlines()) == 4
    for r in rows:
        assert f"| `{r['case']}` |" in table
    figs = sorted(p.name for p in (out / "plots").glob("*.png"))
    assert sorted(re.findall(r"\(plots/([^)]+)\)", text)) == figs
    page = (out / "summary.html").read_text()
    assert page.count('src="data:image/png;base64,') == len(figs) and "<table>" in page


def test_resume_skips_finished_cases(study):
    spec, out, _ = study
    again = sweep.run_sweep(spec, out, workers=1, progress=False, plots=False)
    assert again["ran"] == 0 and again["skipped"] == 4
    victim = sorted((out / "cases").glob("*.parquet"))[0]
    victim.unlink()  # as if the study had been stopped before that case
    again = sweep.run_sweep(spec, out, workers=1, progress=False, plots=False)
    assert again["ran"] == 1 and again["skipped"] == 3 and victim.exists()


def test_another_spec_into_the_same_folder_is_refused(study, tmp_path, built):
    _, out, _ = study
    other = _spec(tmp_path, built["ClosedLoop12.ssp"],
                  '"controller.closed_loop.eta1" = {values = [1e6]}')
    with pytest.raises(sweep.SpecError, match="another study"):
        sweep.run_sweep(other, out, workers=1, progress=False)


def test_a_failing_case_is_recorded_and_the_study_goes_on(built, tmp_path):
    """A case the FMUs refuse (a negative static friction coefficient: the
    Transmission FMU's parameter check fails its initialization) is recorded
    with the FMU's error; the other case completes and the study goes on."""
    spec = _spec(tmp_path, built["ClosedLoop12.ssp"],
                 '"transmission.friction.mu_static" = {values = [0.1545, -1.0]}', stop=8.1)
    r = sweep.run_sweep(spec, tmp_path / "out", workers=2, progress=False, plots=False)
    assert r["failed"] == 1 and r["ran"] == 2
    rows = {row["transmission.friction.mu_static"]: row
            for row in sweep.read_results(tmp_path / "out")}
    assert rows[0.1545]["status"] == "ok" and rows[0.1545]["error"] == ""
    bad = rows[-1.0]
    assert bad["status"] == "error" and "transmission" in bad["error"], bad["error"]
    assert "friction.mu_static" in bad["error"]
    assert math.isnan(bad["max_abs_eps1_rel"])
    assert "Failed cases" in (tmp_path / "out" / "summary.md").read_text()


def test_seeded_sampling_repeats_and_stays_in_bounds(built, tmp_path):
    spec = sweep.load_spec(_spec(
        tmp_path, built["ClosedLoop12.ssp"],
        '"controller.closed_loop.eta1" = {uniform = [1e6, 2e6]}\n'
        '"transmission.inertias.I_T" = {scale_uniform = [0.95, 1.05]}',
        sampling='method = "lhs"\nn = 8\nseed = 3'))
    a, b = sweep.cases(spec), sweep.cases(spec)
    assert a == b and len(a) == 8
    assert all(1e6 <= c["controller.closed_loop.eta1"] <= 2e6 for c in a)
    assert all(0.95 * 0.05623 <= c["transmission.inertias.I_T"] <= 1.05 * 0.05623 for c in a)
    # a Latin hypercube: one case in each eighth of each range
    assert sorted(int((c["controller.closed_loop.eta1"] - 1e6) / 1.25e5) for c in a) == list(range(8))
    assert len({sweep.case_id(c) for c in a}) == 8


@pytest.mark.parametrize("params,sampling,match", [
    ('"controller.closed_loop.eta1" = {values = [1.0]}', 'method = "sobol"', "sampling.method"),
    ('"controller.closed_loop.eta1" = {uniform = [1.0, 2.0]}', 'method = "grid"', "does not fit"),
    ('"controller.closed_loop.eta1" = {values = [1.0], scale = [1.0]}', 'method = "grid"',
     "exactly one"),
    ('"controller.closed_loop.eta1" = {values = [1.0, 2.0]}\n'
     '"controller.closed_loop.phi1" = {values = [1.0]}', 'method = "list"', "as many values"),
    ('"controller.closed_loop.eta1" = {uniform = [1.0, 2.0]}', 'method = "lhs"', "sampling.n"),
    ('"eta1" = {values = [1.0]}', 'method = "grid"', "component.name"),
])
def test_spec_errors_are_named(built, tmp_path, params, sampling, match):
    with pytest.raises(sweep.SpecError, match=match):
        sweep.load_spec(_spec(tmp_path, built["ClosedLoop12.ssp"], params, sampling))


def test_unknown_parameters_are_named(built, tmp_path):
    for params, match in (('"controller.closed_loop.eta9" = {values = [1.0]}', "no parameter"),
                          ('"gearbox.x" = {values = [1.0]}', "no component")):
        spec = sweep.load_spec(_spec(tmp_path, built["ClosedLoop12.ssp"], params))
        with pytest.raises(sweep.SpecError, match=match):
            sweep.cases(spec)
    with pytest.raises(sweep.SpecError, match="at least 1"):
        sweep.run_sweep(_spec(tmp_path, built["ClosedLoop12.ssp"],
                              '"controller.closed_loop.eta1" = {values = [1.0]}'),
                        tmp_path / "o", workers=0)


def test_the_shipped_studies_are_valid():
    """studies/*.toml load and name real parameters (their nominal values
    resolve against the package they run)."""
    import pathlib

    root = pathlib.Path(__file__).resolve().parents[1] / "studies"
    files = sorted(root.glob("*.toml"))
    assert {f.name for f in files} >= {"robust_gains.toml", "actuators.toml"}
    for f in files:
        spec = sweep.load_spec(f)
        assert spec["ssp"].startswith(sweep.BUILTIN) and spec["metrics"]


def test_small_versions_for_reproduce(tmp_path):
    """hm440 reproduce --studies runs the shipped studies cut to 8 cases (the
    sampled ones; a grid as it is), from the same seed."""
    import pathlib

    root = pathlib.Path(__file__).resolve().parents[1] / "studies"
    small = sweep.load_spec(sweep.small_version(root / "robust_gains.toml", tmp_path / "rg.toml"))
    full = sweep.load_spec(root / "robust_gains.toml")
    assert small["sampling"]["n"] == 8 < full["sampling"]["n"]
    assert small["sampling"]["seed"] == full["sampling"]["seed"]
    assert small["parameters"] == full["parameters"] and small["metrics"] == full["metrics"]
    grid = sweep.load_spec(sweep.small_version(root / "actuators.toml", tmp_path / "a.toml"))
    assert grid["parameters"] == sweep.load_spec(root / "actuators.toml")["parameters"]


def test_a_case_over_its_time_out_is_recorded(built, tmp_path):
    """timeout is wall time per case, checked once per simulated second: a
    case that exceeds it stops there with a time-out error."""
    row = sweep.run_case(str(built["ClosedLoop12.ssp"]), None, 8.1,
                         {"controller.closed_loop.eta1": 6e6}, 1e-6, tuple(METRICS))
    assert row["status"] == "error" and "time-out" in row["error"], row["error"]
    assert math.isnan(row["t_end"])
