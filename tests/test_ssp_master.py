"""SSP package, the fmpy co-simulation master and libcosim on the same SSP."""
import pathlib
import shutil
import zipfile

import pytest
from lxml import etree

from hm440.cosim import ssp
from hm440.cosim.master import Master, MasterError, System
from hm440.fmu import interfaces
from hm440.fmu.build import ROOT

SSD_NS = ssp.NS["ssd"]


@pytest.fixture(scope="module")
def package(built):
    return built["HM440.ssp"]


@pytest.fixture(scope="module")
def unpacked(package, tmp_path_factory):
    d = tmp_path_factory.mktemp("unpacked")
    with zipfile.ZipFile(package) as z:
        z.extractall(d)
    return d


def test_ssp_sources_are_current():
    """ssp/ holds the generated .ssd and .ssv (run `hm440 ssp-sources`)."""
    for rel, data in ssp.source_files().items():
        assert (ROOT / "ssp" / rel).read_bytes() == data, rel


def test_package_layout_and_xsd_validity(package):
    z = zipfile.ZipFile(package)
    names = z.namelist()
    assert "SystemStructure.ssd" in names and "ClosedLoop12.ssd" in names
    for fmu in ("Engine", "Transmission", "Driveline", "Controller"):
        assert f"resources/{fmu}.fmu" in names
    for n in names:
        assert "\\" not in n
        assert z.getinfo(n).compress_type in (zipfile.ZIP_STORED, zipfile.ZIP_DEFLATED)
        if n.endswith(".ssd"):
            assert ssp.validate(z.read(n), "ssd") == [], n
        if n.endswith(".ssv"):
            assert ssp.validate(z.read(n), "ssv") == [], n


def test_every_connector_typed_and_united(unpacked):
    for ssd in ("SystemStructure.ssd", "ClosedLoop12.ssd"):
        root = etree.parse(str(unpacked / ssd)).getroot()
        units = {u.get("name") for u in root.iter(f"{{{ssp.NS['ssc']}}}Unit")}
        for comp in root.iter(f"{{{SSD_NS}}}Component"):
            table = {v.name: v for v in interfaces.ALL[ssp.COMPONENTS[comp.get("name")]]}
            for con in comp.iter(f"{{{SSD_NS}}}Connector"):
                assert len(con) == 1, con.get("name")
                typ = etree.QName(con[0]).localname
                v = table[con.get("name")]
                assert typ == v.type
                if typ == "Real":
                    assert con[0].get("unit") == v.unit and v.unit in units
        ann = etree.tostring(root).decode()
        assert 'baseStepSize="0.001"' in ann and 'stepSize="0.001"' in ann


def test_fmpy_reads_the_ssd(package):
    from fmpy.ssp.ssd import read_ssd

    ssd = read_ssd(str(package), validate=True)
    assert {c.name for c in ssd.system.elements} == set(ssp.COMPONENTS)
    assert len(ssd.system.connections) == len(ssp.connections())


# -- master errors -------------------------------------------------------------
def _variant(unpacked, tmp_path, edit, ssd="SystemStructure.ssd"):
    d = tmp_path / "variant"
    shutil.copytree(unpacked, d)
    tree = etree.parse(str(d / ssd))
    edit(tree.getroot(), d)
    tree.write(str(d / ssd), xml_declaration=True, encoding="UTF-8")
    return d


def _connection(root, end, connector):
    for c in root.iter(f"{{{SSD_NS}}}Connection"):
        if c.get("endElement") == end and c.get("endConnector") == connector:
            return c
    raise KeyError(connector)


def _open(d):
    with System(d) as s, Master(s):
        pass


def test_missing_fmu(unpacked, tmp_path):
    d = _variant(unpacked, tmp_path, lambda r, d: (d / "resources" / "Engine.fmu").unlink())
    with pytest.raises(MasterError, match="Engine.fmu not found"):
        _open(d)


def test_unknown_connector(unpacked, tmp_path):
    d = _variant(unpacked, tmp_path, lambda r, d: _connection(r, "engine", "throttle").set(
        "startConnector", "throttle_typo"))
    with pytest.raises(MasterError, match="throttle_typo"):
        _open(d)


def test_type_mismatch(unpacked, tmp_path):
    def edit(r, d):
        c = _connection(r, "engine", "torque_request_active")
        c.set("startConnector", "throttle")
    d = _variant(unpacked, tmp_path, edit)
    with pytest.raises(MasterError, match="type mismatch"):
        _open(d)


def test_unit_mismatch(unpacked, tmp_path):
    def edit(r, d):
        c = _connection(r, "transmission", "engine_torque")
        c.set("startElement", "transmission")
        c.set("startConnector", "engine_speed")
    d = _variant(unpacked, tmp_path, edit)
    with pytest.raises(MasterError, match="unit mismatch"):
        _open(d)


def test_algebraic_loop(unpacked, tmp_path):
    """engine.engine_torque -> controller.T_C1 -> controller.torque_request ->
    engine.torque_request -> engine.engine_torque: all direct feedthrough."""
    def edit(r, d):
        c = _connection(r, "controller", "T_C1")
        c.set("startElement", "engine")
        c.set("startConnector", "engine_torque")
    d = _variant(unpacked, tmp_path, edit)
    with pytest.raises(MasterError, match="algebraic loop"):
        _open(d)


def test_simulate_cli(package, tmp_path):
    from hm440.cli import main
    from hm440.results import read_csv

    out = tmp_path / "cs.csv"
    assert main(["simulate", str(package), "--stop-time", "0.5", "--output", str(out)]) == 0
    cols, rows = read_csv(out)
    assert cols[0] == "time" and "transmission.shaft_torque" in cols and len(rows) == 501
    assert main(["simulate", str(package), "--ssd", "Nope", "--output", str(out)]) == 2


def test_parameter_binding_precedence(unpacked, tmp_path):
    """A system-level binding ("engine.initial_throttle") wins over the
    component-level .ssv; names that match nothing are ignored."""
    def edit(r, d):
        system = r.find(f"{{{SSD_NS}}}System")
        pbs = etree.Element(f"{{{SSD_NS}}}ParameterBindings")
        pb = etree.SubElement(pbs, f"{{{SSD_NS}}}ParameterBinding")
        pv = etree.SubElement(pb, f"{{{SSD_NS}}}ParameterValues")
        ps = etree.SubElement(pv, f"{{{ssp.NS['ssv']}}}ParameterSet", version="1.0", name="over")
        params = etree.SubElement(ps, f"{{{ssp.NS['ssv']}}}Parameters")
        for name, value in (("engine.initial_throttle", "30.0"), ("engine.no_such", "1.0")):
            p = etree.SubElement(params, f"{{{ssp.NS['ssv']}}}Parameter", name=name)
            etree.SubElement(p, f"{{{ssp.NS['ssv']}}}Real", value=value, unit="deg")
        # SSD order: Connectors?, ParameterBindings?, Elements? ... inside a System
        system.insert(0, pbs)
    d = _variant(unpacked, tmp_path, edit, ssd="ClosedLoop12.ssd")
    with System(d, "ClosedLoop12") as s, Master(s) as m:
        m.apply_parameters()
        for f in m.fmus.values():  # FMI 2.0: no fmi2Get before initialization mode
            f.setupExperiment(startTime=6.9)
            f.enterInitializationMode()
        v = m.vars["engine"]["initial_throttle"]
        assert m.get("engine", v) == 30.0  # the component-level .ssv says 70
        v = m.vars["transmission"]["initial_shaft_torque"]
        assert m.get("transmission", v) == 1569.8  # component level still applied


@pytest.mark.parametrize("pkg,schedule,stop", [
    ("HM440.ssp", "gauss-seidel", 6.6), ("HM440.ssp", "jacobi", 6.6),
    ("ClosedLoop12.ssp", "gauss-seidel", 7.6), ("ClosedLoop12.ssp", "jacobi", 7.6)])
def test_batched_exchange_equals_one_call_per_value(built, pkg, schedule, stop):
    """One FMI call per FMU, type and direction (the point run by the C
    stepper, the record from the values fetched) gives the results of one
    call per value to the last bit: over the open loop's 1-2 shift (about
    6.3 s) and the closed loop's shift."""
    rows = {}
    for batched in (False, True):
        with System(built[pkg]) as system, \
                Master(system, schedule=schedule, batched=batched) as m:
            n_calls = None if not batched else sum(
                1 for label in m.point([(c, v.name) for c, v in m.outputs()]).labels
                if label is not None and label[1] != "fmi2DoStep")
            rows[batched] = m.run(stop_time=stop)[1]
    assert len(rows[True]) > 100 and rows[True] == rows[False]
    # at most one get and one set per FMU and type (Jacobi), a few more along
    # the feedthrough order (Gauss-Seidel), instead of one per value
    assert n_calls <= (16 if schedule == "jacobi" else 30), n_calls


def test_record_a_selection_of_outputs(built):
    """``run(record=[names])`` records those outputs, in the order given,
    with the values the full record has for them (the exchange is the same:
    only what is read for the record changes); a name that is not an
    output, or one named twice, is refused before anything runs; False
    records nothing."""
    names = ["driveline.vehicle_speed", "engine.engine_torque", "transmission.locked_C2",
             "controller.shift_phase"]
    with System(built["HM440.ssp"]) as system, Master(system) as m:
        cols, full = m.run(stop_time=0.3)
        sel_cols, sel = m.run(stop_time=0.3, record=names)
        assert sel_cols == ["time"] + names
        idx = [0] + [cols.index(n) for n in names]
        assert len(sel) == len(full) == 301
        assert sel == [[row[i] for i in idx] for row in full]
        assert m.run(stop_time=0.3, record=False) == (["time"], [])
        for bad, msg in [(["engine.throttle"], "no such output 'engine.throttle'"),
                         (["engine.engine_torque"] * 2, "named more than once"),
                         ("engine.engine_torque", "not one string")]:
            with pytest.raises(MasterError, match=msg):
                m.run(stop_time=0.3, record=bad)


def test_the_master_owns_its_instances(built):
    """A Master is a context manager that leaves nothing behind: after the
    block its extracted FMUs are gone and its instances freed; a second run
    (after fmi2Reset) repeats the first to the last bit; a closed master
    refuses to run."""
    with System(built["ClosedLoop12.ssp"]) as s:
        with Master(s) as m:
            dirs = list(m._dirs)
            assert dirs and all(pathlib.Path(d).is_dir() for d in dirs)
            first = m.run(stop_time=7.0)[1]
            second = m.run(stop_time=7.0)[1]
        assert first == second and len(first) == 101
        assert not any(pathlib.Path(d).exists() for d in dirs) and m.fmus == {}
        with pytest.raises(MasterError, match="closed"):
            m.run(stop_time=7.0)
        m.close()  # idempotent
        root = s.root
    assert not root.exists()


@pytest.mark.parametrize("batched", [True, False])
@pytest.mark.parametrize("value,call", [(1e6, "fmi2DoStep"), (float("nan"), "fmi2SetReal")])
def test_a_failed_run_leaves_nothing_behind(built, value, call, batched):
    """An FMU error during a run -- an initial shaft torque of 1e6 N.m (the top
    of its declared range) makes
    the Transmission's first step leave the physical range; a NaN is refused
    at fmi2SetReal -- raises MasterError naming the FMU and the call (not
    fmpy's exception); the same master runs again after fmi2Reset; leaving
    the block frees every instance and removes every extracted folder."""
    key = "transmission.initial_shaft_torque"
    with System(built["ClosedLoop12.ssp"]) as s:
        with Master(s, overrides={key: value}, batched=batched) as m:
            dirs = list(m._dirs)
            with pytest.raises(MasterError, match=f"transmission: {call}"):
                m.run(stop_time=7.0)
            assert m._state["transmission"] == "failed"
            m.overrides.clear()
            assert len(m.run(stop_time=7.0)[1]) == 101  # after fmi2Reset
        assert not any(pathlib.Path(d).exists() for d in dirs)


def _ssd_connections(pkg, ssd):
    """The connections as the SSD file states them, read with lxml here (not
    through the master's parser)."""
    with zipfile.ZipFile(pkg) as z:
        root = etree.fromstring(z.read(f"{ssd}.ssd"))
    ns = {"ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription"}
    return {(c.get("startElement"), c.get("startConnector"), c.get("endElement"),
             c.get("endConnector")) for c in root.iterfind(".//ssd:Connection", ns)}


@pytest.mark.parametrize("pkg,ssd", [("HM440.ssp", "SystemStructure"),
                                     ("HM440.ssp", "ClosedLoop12"),
                                     ("ClosedLoopUpshifts.ssp", "SystemStructure")])
@pytest.mark.parametrize("schedule", ["gauss-seidel", "jacobi"])
def test_every_ssd_connection_is_made(built, pkg, ssd, schedule):
    """Every connection of the SSD file is one the master makes, and after a
    run each connected input, read back from its FMU, holds exactly the value
    its source output delivered at the last communication point (the
    recorded row): a dropped or miswired connection fails it, read or not."""
    wanted = _ssd_connections(built[pkg], ssd)
    assert len(wanted) > 20
    with System(built[pkg], ssd) as s, Master(s, schedule=schedule) as m:
        made = {(a, va.name, c, vc.name) for (a, va), (c, vc) in m.links}
        assert made == wanted
        t0 = s.start_time or 0.0
        cols, rows = m.run(stop_time=t0 + 0.05)
        last = dict(zip(cols, rows[-1]))
        for (a, va), (c, vc) in m.links:
            got = m.get(c, vc)
            assert got == pytest.approx(last[f"{a}.{va.name}"], rel=0, abs=0), (a, va.name, c)


def test_the_step_size_and_schedule_given_are_the_ones_used(built):
    """A 2 ms step given to the master is the communication step of the run
    (rows 2 ms apart, results not the 1 ms run's), and the two schedules give
    different runs (Jacobi hands the Engine's torque on a step later)."""
    runs = {}
    for h, schedule in ((1e-3, "gauss-seidel"), (2e-3, "gauss-seidel"), (1e-3, "jacobi")):
        with System(built["HM440.ssp"]) as s, Master(s, step_size=h, schedule=schedule) as m:
            assert m.h == h and m.schedule == schedule
            runs[(h, schedule)] = dict(zip(("cols", "rows"), m.run(stop_time=4.0)))
    two = runs[(2e-3, "gauss-seidel")]["rows"]
    assert len(two) == 2001 and all(abs(b[0] - a[0] - 2e-3) < 1e-12 for a, b in zip(two, two[1:]))
    one = runs[(1e-3, "gauss-seidel")]
    col = one["cols"].index("driveline.vehicle_speed")
    assert one["rows"][4000][0] == two[2000][0] == 4.0
    assert one["rows"][4000][col] != two[2000][col]
    jac = runs[(1e-3, "jacobi")]["rows"]
    te = one["cols"].index("transmission.T_E")
    assert max(abs(a[te] - b[te]) for a, b in zip(one["rows"], jac)) > 0.1


def test_without_a_c_compiler_the_master_says_so_and_exchanges_one_value_per_call(
        built, monkeypatch, capsys):
    """No C compiler for the master's stepper: one line on stderr, once, and
    the per-value exchange, with the stepper's rows to the last bit."""
    from hm440.cosim import stepper
    from hm440.fmu import build

    with System(built["ClosedLoop12.ssp"]) as system, Master(system) as m:
        assert m.point() is not None
        with_stepper = m.run(stop_time=7.05)[1]
    monkeypatch.setattr(stepper, "_LOADED", {})
    monkeypatch.setattr(build, "c_compiler", lambda: None)
    capsys.readouterr()
    with System(built["ClosedLoop12.ssp"]) as system, Master(system) as m:
        assert m.point() is None
        without = m.run(stop_time=7.05)[1]
        m.run(stop_time=7.05)
    err = capsys.readouterr().err
    assert err.count("no C compiler") == 1 and "one value per FMI call" in err
    assert len(without) == 151 and without == with_stepper  # (6.9 s to 7.05 s)
