"""SSP 1.0 files of the HM440 system: the SSDs (open loop of chapter 3, the
closed-loop 1-2 start of section 4.2), the parameter sets (.ssv) and the
.ssp package; reading and XSD validation with lxml.

Layout of ``HM440.ssp``: ``SystemStructure.ssd`` (open loop) and
``ClosedLoop12.ssd``, ``ClosedLoopUpshifts.ssd`` and ``DriveCycle.ssd`` at the root; ``resources/`` holds the four FMUs and one
.ssv per component and scenario, bound at component level (libcosim applies
only those), all with the one set name ``initialValues`` (Ecos applies sets by
name).  ``ClosedLoop12.ssp``, ``ClosedLoopUpshifts.ssp`` and ``DriveCycle.ssp`` have those as
their SystemStructure.ssd, for tools that open only that name (Ecos).
"""
from __future__ import annotations

import pathlib
import zipfile

from lxml import etree

from ..fmu import interfaces, unit_tables
from ..scenarios import parameter_sets

NS = {
    "ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription",
    "ssc": "http://ssp-standard.org/SSP1/SystemStructureCommon",
    "ssv": "http://ssp-standard.org/SSP1/SystemStructureParameterValues",
    "ssm": "http://ssp-standard.org/SSP1/SystemStructureParameterMapping",
    "osp": "http://opensimulationplatform.com/SSP/OSPAnnotations",
    "oms": "https://raw.githubusercontent.com/OpenModelica/OMSimulator/master/schema/oms.xsd",
}
COMPONENTS = {"engine": "Engine", "transmission": "Transmission", "driveline": "Driveline",
              "controller": "Controller"}
STEP = 0.001
#: the one name of every parameter set (.ssv) of every SSD: a master that
#: applies sets by name (Ecos: ``init(parameter_set="initialValues")``, its
#: own examples' name) applies all of them with one option
PARAMETER_SET = "initialValues"
#: the packages ``hm440 build`` writes: {file: (SSD as SystemStructure.ssd,
#: other SSDs at the root)}; HM440.ssp keeps both, ClosedLoop12.ssp is for
#: tools that open only SystemStructure.ssd
PACKAGES = {"HM440.ssp": ("SystemStructure", ("ClosedLoop12", "ClosedLoopUpshifts",
                                               "DriveCycle")),
            "ClosedLoop12.ssp": ("ClosedLoop12", ()),
            "ClosedLoopUpshifts.ssp": ("ClosedLoopUpshifts", ()),
            "DriveCycle.ssp": ("DriveCycle", ())}
def _q(prefix, tag):
    return f"{{{NS[prefix]}}}{tag}"


def connections() -> list[tuple[str, str, str, str]]:
    """(start component, start connector, end component, end connector):
    every controller output to its consumer, every plant signal to its user."""
    E = [f"p_{n}" for n in interfaces.ELEMENTS]
    c = [("controller", "throttle", "engine", "throttle"),
         ("controller", "torque_request", "engine", "torque_request"),
         ("controller", "torque_request_active", "engine", "torque_request_active"),
         ("controller", "brake_torque", "driveline", "brake_torque"),
         ("transmission", "engine_speed", "engine", "engine_speed"),
         ("transmission", "engine_acceleration", "engine", "engine_acceleration"),
         ("engine", "engine_torque", "transmission", "engine_torque"),
         ("engine", "engine_torque_rate", "transmission", "engine_torque_rate"),
         ("transmission", "shaft_torque", "driveline", "shaft_torque"),
         ("transmission", "shaft_torque_rate", "driveline", "shaft_torque_rate"),
         ("driveline", "wheel_speed", "transmission", "wheel_speed"),
         ("driveline", "wheel_acceleration", "transmission", "wheel_acceleration")]
    c += [("controller", p, "transmission", p) for p in E]
    c += [("driveline", "vehicle_speed_mph", "controller", "vehicle_speed_mph"),
          ("transmission", "turbine_speed", "controller", "turbine_speed"),
          ("transmission", "T_E", "controller", "T_E"),
          ("engine", "torque_max", "controller", "torque_max"),
          ("engine", "torque_min", "controller", "torque_min"),
          ("transmission", "w_CR", "controller", "w_CR"),
          ("driveline", "wheel_speed", "controller", "wheel_speed"),
          ("transmission", "shaft_torque", "controller", "shaft_torque"),
          ("transmission", "shaft_torque_rate", "controller", "shaft_torque_rate"),
          ("driveline", "vehicle_acceleration", "controller", "vehicle_acceleration")]
    for n in interfaces.ELEMENTS:
        for q in ("T", "locked", "slip"):
            c.append(("transmission", f"{q}_{n}", "controller", f"{q}_{n}"))
    return c


def _connector_type(var) -> tuple[str, dict]:
    if var.type == "Real":
        return "Real", {"unit": var.unit}
    return var.type, {}


def ssv_document(name: str, values: dict, table) -> bytes:
    vars_ = {v.name: v for v in table}
    root = etree.Element(_q("ssv", "ParameterSet"), nsmap={"ssv": NS["ssv"], "ssc": NS["ssc"]},
                         version="1.0", name=name)
    ps = etree.SubElement(root, _q("ssv", "Parameters"))
    for pname, value in values.items():
        v = vars_[pname]
        p = etree.SubElement(ps, _q("ssv", "Parameter"), name=pname)
        if v.type == "Real":
            etree.SubElement(p, _q("ssv", "Real"), value=repr(float(value)), unit=v.unit)
        elif v.type == "Integer":
            etree.SubElement(p, _q("ssv", "Integer"), value=str(int(value)))
        elif v.type == "Boolean":
            etree.SubElement(p, _q("ssv", "Boolean"), value="true" if value else "false")
        else:
            etree.SubElement(p, _q("ssv", "String"), value=str(value))
    units = sorted({vars_[n].unit for n in values if vars_[n].type == "Real"})
    if units:
        _units(root, units, "ssv")
    return etree.tostring(root, xml_declaration=True, encoding="UTF-8", pretty_print=True)


def _units(parent, units, prefix):
    u = etree.SubElement(parent, _q(prefix, "Units"))
    for name in units:
        e = etree.SubElement(u, _q("ssc", "Unit"), name=name)
        etree.SubElement(e, _q("ssc", "BaseUnit"), **unit_tables.unit_attributes(name))


def ssd_document(ssd: str, calibrated=frozenset()) -> bytes:
    """The SSD ``ssd``; components in ``calibrated`` have a parameter set
    whether the scenario sets any of their parameters or not."""
    sc = parameter_sets()[ssd]
    root = etree.Element(_q("ssd", "SystemStructureDescription"),
                         nsmap={k: NS[k] for k in ("ssd", "ssc", "ssv", "osp", "oms")},
                         version="1.0", name=sc["name"])
    system = etree.SubElement(root, _q("ssd", "System"), name="HM440",
                              description=sc["description"])
    elements = etree.SubElement(system, _q("ssd", "Elements"))
    units = set()
    for comp, fmu in COMPONENTS.items():
        table = interfaces.ALL[fmu]
        e = etree.SubElement(elements, _q("ssd", "Component"), name=comp,
                             type="application/x-fmu-sharedlibrary",
                             source=f"resources/{fmu}.fmu")
        cons = etree.SubElement(e, _q("ssd", "Connectors"))
        used = {c[1] for c in connections() if c[0] == comp} | {
            c[3] for c in connections() if c[2] == comp}
        for v in table:
            if v.causality not in ("input", "output") or v.name not in used:
                continue
            con = etree.SubElement(cons, _q("ssd", "Connector"), name=v.name, kind=v.causality)
            typ, attrs = _connector_type(v)
            etree.SubElement(con, _q("ssc", typ), **attrs)
            if v.type == "Real":
                units.add(v.unit)
        if sc["params"].get(comp) or comp in calibrated:
            pb = etree.SubElement(e, _q("ssd", "ParameterBindings"))
            etree.SubElement(pb, _q("ssd", "ParameterBinding"),
                             source=f"resources/{ssd}_{comp}.ssv")
    conns = etree.SubElement(system, _q("ssd", "Connections"))
    for a, b, c, d in connections():
        etree.SubElement(conns, _q("ssd", "Connection"), startElement=a, startConnector=b,
                         endElement=c, endConnector=d)
    ann = etree.SubElement(system, _q("ssd", "Annotations"))
    a = etree.SubElement(ann, _q("ssc", "Annotation"), type="org.openmodelica")
    oa = etree.SubElement(a, _q("oms", "Annotations"))
    si = etree.SubElement(oa, _q("oms", "SimulationInformation"))
    etree.SubElement(si, _q("oms", "FixedStepMaster"), description="oms-ma",
                     stepSize=repr(STEP), absoluteTolerance="1e-6", relativeTolerance="1e-6")
    _units(root, sorted(units), "ssd")
    de = etree.SubElement(root, _q("ssd", "DefaultExperiment"), startTime=repr(sc["start"]),
                          stopTime=repr(sc["stop"]))
    dann = etree.SubElement(de, _q("ssd", "Annotations"))
    a = etree.SubElement(dann, _q("ssc", "Annotation"), type="com.opensimulationplatform")
    alg = etree.SubElement(a, _q("osp", "Algorithm"))
    etree.SubElement(alg, _q("osp", "FixedStepAlgorithm"), baseStepSize=repr(STEP))
    return etree.tostring(root, xml_declaration=True, encoding="UTF-8", pretty_print=True)


def source_files(calibration: dict | None = None) -> dict[str, bytes]:
    """{relative path: content} of the ssp/ sources (the .ssd and .ssv files):
    each SSD's scenario parameters and the calibration's ({name: value},
    :mod:`hm440.calibration`; default the thesis's), the calibration's
    winning where both set one but for what the scenario fixes (its
    ``fixed`` names: the damped vehicle in DriveCycle and ClosedLoopUpshifts;
    :func:`scenario_fixed` lists what of a calibration they keep out)."""
    from .. import calibration as cal

    extra = cal.by_component(cal.thesis() if calibration is None else calibration)
    out = {}
    for ssd, sc in parameter_sets().items():
        out[f"{ssd}.ssd"] = ssd_document(ssd, calibrated=set(extra))
        for comp in COMPONENTS:
            kept = _kept(sc, comp, extra)
            values = {**sc["params"].get(comp, {}),
                      **{k: v for k, v in extra.get(comp, {}).items() if k not in kept}}
            if values:
                out[f"resources/{ssd}_{comp}.ssv"] = ssv_document(
                    PARAMETER_SET, values, interfaces.ALL[COMPONENTS[comp]])
    return out


def _kept(sc: dict, comp: str, extra: dict) -> set:
    """The calibration's names (``extra``, by component) a scenario keeps its
    own value of in ``comp``: those it fixes and sets."""
    own = sc["params"].get(comp, {})
    return {k for k in extra.get(comp, {}) if k in sc.get("fixed", ()) and k in own}


def scenario_fixed(calibration: dict) -> list[str]:
    """What of a calibration an SSD keeps its own value of (the scenario's
    wins, :func:`source_files`): one line per SSD and parameter whose values
    differ."""
    from .. import calibration as cal

    extra = cal.by_component(calibration)
    out = []
    for ssd, sc in parameter_sets().items():
        seen = {}
        for comp in COMPONENTS:
            for name in _kept(sc, comp, extra):
                v, c = sc["params"][comp][name], extra[comp][name]
                if c != v:
                    seen[name] = (v, c)
        out += [f"{ssd} keeps {name} = {v!r} (the scenario's), not the calibration's {c!r}"
                for name, (v, c) in seen.items()]
    return out


def write_sources(folder, calibration: dict | None = None) -> list[pathlib.Path]:
    folder = pathlib.Path(folder)
    written = []
    for rel, data in source_files(calibration).items():
        p = folder / rel
        p.parent.mkdir(parents=True, exist_ok=True)
        p.write_bytes(data)
        written.append(p)
    return written


def package(ssp_path, sources_dir, fmu_dir, main: str = "SystemStructure",
            others=("ClosedLoop12",)) -> pathlib.Path:
    """An .ssp: SSD ``main`` as SystemStructure.ssd and ``others`` under their
    own names at the root, the FMUs and the SSDs' .ssv in resources/.
    Entries in a fixed order with a fixed timestamp (same sources, same bytes)."""
    ssp_path = pathlib.Path(ssp_path)
    ssp_path.parent.mkdir(parents=True, exist_ok=True)
    src = pathlib.Path(sources_dir)
    entries = {"SystemStructure.ssd": (src / f"{main}.ssd").read_bytes()}
    for o in others:
        entries[f"{o}.ssd"] = (src / f"{o}.ssd").read_bytes()
    for ssd in (main, *others):
        for p in sorted((src / "resources").glob(f"{ssd}_*.ssv")):
            entries[f"resources/{p.name}"] = p.read_bytes()
    for fmu in COMPONENTS.values():
        entries[f"resources/{fmu}.fmu"] = (pathlib.Path(fmu_dir) / f"{fmu}.fmu").read_bytes()
    with zipfile.ZipFile(ssp_path, "w", zipfile.ZIP_DEFLATED) as z:
        for name, data in entries.items():
            info = zipfile.ZipInfo(name, date_time=(1980, 1, 1, 0, 0, 0))
            info.compress_type = zipfile.ZIP_DEFLATED
            info.external_attr = 0o644 << 16
            z.writestr(info, data)
    return ssp_path


def package_all(out_dir, sources_dir, fmu_dir) -> list[pathlib.Path]:
    """Every package of :data:`PACKAGES` into out_dir."""
    return [package(pathlib.Path(out_dir) / name, sources_dir, fmu_dir, main, others)
            for name, (main, others) in PACKAGES.items()]


# -- validation --------------------------------------------------------------
def _schema(name):
    import fmpy

    d = pathlib.Path(fmpy.__file__).parent / "ssp" / "schema"
    return etree.XMLSchema(etree.parse(str(d / name)))


def validate(data: bytes, kind: str) -> list[str]:
    """Problems of an .ssd or .ssv document against the SSP 1.0 XSD."""
    schema = _schema({"ssd": "SystemStructureDescription.xsd",
                      "ssv": "SystemStructureParameterValues.xsd"}[kind])
    doc = etree.fromstring(data)
    if schema.validate(doc):
        return []
    return [f"line {e.line}: {e.message}" for e in schema.error_log]
