"""Calibration files: calibrations/thesis.toml is the thesis's (generated,
current, equal to every FMU's start values); a user's TOML or SSV file
changes a run through `hm440 simulate --parameters` without rebuilding, as
the same values through --set do; `hm440 build --calibration` writes one into
the packages' parameter sets; a bad file is one line and nothing is written."""
from __future__ import annotations

import pathlib
import zipfile

import pytest

from hm440 import calibration as cal
from hm440.cli import main
from hm440.fmu import interfaces

ROOT = pathlib.Path(__file__).resolve().parents[1]
MY = """
[driveline]
mass = 2000.0
[controller.open_loop.profile_12]
rate = 3.0e6
[shift_map]
speeds_12 = [12.0, 15.0, 22.0, 30.0, 34.0]
"""


def test_the_thesis_calibration_is_current_and_the_fmus_defaults():
    path = ROOT / "calibrations" / "thesis.toml"
    assert path.read_text() == cal.template(), "run `hm440 ssp-sources`"
    values = cal.load(path)
    assert len(values) >= 40
    for comp, params in cal.by_component(values).items():
        start = {v.name: v.start for fmu, vs in interfaces.ALL.items() if fmu.lower() == comp
                 for v in vs}
        for name, val in params.items():
            assert val == start[name], (comp, name)
    # the names a calibrator looks for are there
    for name in ("driveline.mass", "shift_map.speeds_12[4]", "shift_map.lockup_fraction",
                 "open_loop.profile_12.rate", "open_loop.upshift_mph[1]"):
        assert name in values


def test_a_toml_file_is_read_as_the_names_of_set(tmp_path):
    f = tmp_path / "my.toml"
    f.write_text(MY)
    assert cal.load(f) == {"driveline.mass": 2000.0, "controller.open_loop.profile_12.rate": 3e6,
                           **{f"shift_map.speeds_12[{k}]": x
                              for k, x in enumerate([12.0, 15.0, 22.0, 30.0, 34.0], 1)}}
    by = cal.by_component(cal.load(f))
    # the vehicle mass of the plant and of the controller's model
    assert by["driveline"]["driveline.mass"] == by["controller"]["driveline.mass"] == 2000.0
    assert by["controller"]["open_loop.profile_12.rate"] == 3e6


@pytest.mark.parametrize("text,why", [
    ("[driveline]\nmass = -5.0\n", "driveline.mass = -5.0"),
    ("[driveline]\nmasss = 2000.0\n", "driveline.masss: no such parameter"),
    ("[driveline\nmass = 1\n", "my.toml"),
])
def test_a_bad_calibration_is_refused_before_anything_is_written(built, tmp_path, capsys, text,
                                                                  why):
    f = tmp_path / "my.toml"
    f.write_text(text)
    out = tmp_path / "r.csv"
    out.write_text("old\n")
    rc = main(["simulate", str(built["HM440.ssp"]), "--stop-time", "0.1", "--parameters",
               str(f), "--output", str(out), "--quiet"])
    err = capsys.readouterr().err
    assert rc == 2 and why in err and len(err.strip().splitlines()) == 1, err
    assert out.read_text() == "old\n"
    rc = main(["build", "--out", str(tmp_path / "b"), "--calibration", str(f)])
    err = capsys.readouterr().err
    assert rc == 2 and why in err and not (tmp_path / "b").exists(), err


def _csv(path):
    return path.read_text()


def test_a_calibration_changes_a_run_as_set_does_and_the_build_writes_it(built, tmp_path):
    f = tmp_path / "my.toml"
    f.write_text(MY)
    run = ["simulate", str(built["HM440.ssp"]), "--stop-time", "2", "--quiet", "--output"]
    assert main(run + [str(tmp_path / "thesis.csv")]) == 0
    assert main(run + [str(tmp_path / "file.csv"), "--parameters", str(f)]) == 0
    assert main(run + [str(tmp_path / "set.csv"), "--set", "driveline.mass=2000",
                       "--set", "controller.open_loop.profile_12.rate=3e6"]
                + [f"--set=shift_map.speeds_12[{k}]={x}"
                   for k, x in enumerate([12.0, 15.0, 22.0, 30.0, 34.0], 1)]) == 0
    assert _csv(tmp_path / "file.csv") == _csv(tmp_path / "set.csv")
    assert _csv(tmp_path / "file.csv") != _csv(tmp_path / "thesis.csv")
    # --set wins over the file
    assert main(run + [str(tmp_path / "both.csv"), "--parameters", str(f),
                       "--set", "driveline.mass=1644"]) == 0
    assert _csv(tmp_path / "both.csv") != _csv(tmp_path / "file.csv")
    # the same calibration built into the packages' parameter sets
    out = tmp_path / "b"
    assert main(["build", "--out", str(out), "--calibration", str(f)]) == 0
    with zipfile.ZipFile(out / "HM440.ssp") as z:
        ssv = z.read("resources/SystemStructure_driveline.ssv").decode()
        assert '<ssv:Parameter name="driveline.mass">' in ssv and 'value="2000.0"' in ssv
        ctl = z.read("resources/SystemStructure_controller.ssv").decode()
        assert 'name="shift_map.speeds_12[4]"' in ctl and 'value="30.0"' in ctl
    assert main(["simulate", str(out / "HM440.ssp"), "--stop-time", "2", "--quiet",
                 "--output", str(tmp_path / "built.csv")]) == 0
    assert _csv(tmp_path / "built.csv") == _csv(tmp_path / "file.csv")


def test_an_ssv_file_is_a_calibration_too(built, tmp_path):
    """An SSP parameter set (validated against the SSP 1.0 XSD) with the
    same names: the same run as the TOML."""
    from hm440.cosim.ssp import ssv_document

    table = [v for vs in interfaces.ALL.values() for v in vs if v.name == "driveline.mass"][:1]
    f = tmp_path / "my.ssv"
    f.write_bytes(ssv_document("calibration", {"driveline.mass": 2000.0}, table))
    assert cal.load(f) == {"driveline.mass": 2000.0}
    t = tmp_path / "my.toml"
    t.write_text("[driveline]\nmass = 2000.0\n")
    run = ["simulate", str(built["HM440.ssp"]), "--stop-time", "1", "--quiet", "--output"]
    assert main(run + [str(tmp_path / "a.csv"), "--parameters", str(f)]) == 0
    assert main(run + [str(tmp_path / "b.csv"), "--parameters", str(t)]) == 0
    assert _csv(tmp_path / "a.csv") == _csv(tmp_path / "b.csv")
    bad = tmp_path / "bad.ssv"
    bad.write_text("<ssv:ParameterSet xmlns:ssv='http://ssp-standard.org/SSP1/"
                   "SystemStructureParameterValues'/>")
    with pytest.raises(cal.CalibrationError, match="not an SSP 1.0 parameter set"):
        cal.load(bad)


def test_a_scenario_keeps_the_damped_vehicle_a_calibration_would_undo():
    """DriveCycle and ClosedLoopUpshifts run the damped vehicle: the damped
    profile's every parameter in the parameter set of every component whose
    FMU has it, under the thesis's calibration (which sets driveline.c = 0)
    and under a user's (c = 50), whose value the build says it did not apply
    there; the thesis's own SSDs keep the calibration's."""
    from lxml import etree

    from hm440.cosim import ssp
    from hm440.profiles import PROFILES

    def values(data):
        ns = {"ssv": "http://ssp-standard.org/SSP1/SystemStructureParameterValues"}
        return {p.get("name"): float(p[0].get("value"))
                for p in etree.fromstring(data).iterfind(".//ssv:Parameter", ns)
                if p[0].tag.endswith("Real")}

    damped = PROFILES["damped"]
    mine = {**cal.thesis(), "driveline.c": 50.0}
    for calib in (None, mine):
        files = ssp.source_files(calib)
        for ssd in ("DriveCycle", "ClosedLoopUpshifts"):
            for comp, fmu in ssp.COMPONENTS.items():
                names = {v.name for v in interfaces.ALL[fmu]} & set(damped)
                got = values(files[f"resources/{ssd}_{comp}.ssv"]) if names else {}
                assert {n: got.get(n) for n in names} == {n: damped[n] for n in names}, \
                    (calib is None, ssd, comp)
        c_thesis = values(files["resources/SystemStructure_transmission.ssv"])["driveline.c"]
        assert c_thesis == (0.0 if calib is None else 50.0)
    said = ssp.scenario_fixed(mine)
    assert len(said) == 2 and all("driveline.c = 35.0" in m and "50.0" in m for m in said)
