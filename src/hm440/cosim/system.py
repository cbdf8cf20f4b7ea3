"""An SSD as the co-simulation master reads it: from an .ssp package or an
unpacked folder, validated against the SSP 1.0 XSD (lxml), its components,
connectors, connections, parameter bindings (.ssv, component- and
system-level) and DefaultExperiment; the step size from the OSP or
OpenModelica annotation."""
from __future__ import annotations

import pathlib
import shutil
import zipfile

from lxml import etree

from .. import tempdirs
from . import ssp as sspmod

Q = sspmod._q


class MasterError(RuntimeError):
    """A problem with the system: missing FMU, bad connection, loop, failed step."""


def _float(x):
    return float(x) if x is not None else None


class System:
    """An SSD read from an .ssp file or an unpacked folder."""

    def __init__(self, path, ssd_name: str | None = None):
        self.path = pathlib.Path(path)
        if not self.path.exists():
            raise MasterError(f"no such SSP: {self.path}")
        self._tmp = None
        tempdirs.remove_orphans()  # those of killed runs, once per system read
        if self.path.is_dir():
            self.root = self.path
        else:
            self._tmp = tempdirs.make("ssp")
            try:
                with zipfile.ZipFile(self.path) as z:
                    z.extractall(self._tmp)
            except (zipfile.BadZipFile, OSError, EOFError) as e:
                self.close()
                raise MasterError(f"{self.path} is not a readable SSP package (a zip "
                                  f"file): {e}") from None
            self.root = pathlib.Path(self._tmp)
        try:
            self._read(ssd_name)
        except BaseException:
            self.close()  # no extracted folder left behind
            raise

    def _read(self, ssd_name):
        name = (ssd_name or "SystemStructure")
        if not name.endswith(".ssd"):
            name += ".ssd"
        ssd = self.root / name
        if not ssd.exists():
            have = sorted(p.name for p in self.root.glob("*.ssd"))
            raise MasterError(f"{name} not in {self.path} (it has {', '.join(have)})")
        data = ssd.read_bytes()
        problems = sspmod.validate(data, "ssd")
        if problems:
            raise MasterError(f"{name} is not valid SSP 1.0: " + "; ".join(problems[:5]))
        self.ssd = etree.fromstring(data)
        self.name = name
        self._parse()

    def close(self):
        """Remove the extracted package (idempotent)."""
        if self._tmp:
            shutil.rmtree(self._tmp, ignore_errors=True)
            self._tmp = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
        return False

    def _parse(self):
        sysel = self.ssd.find(Q("ssd", "System"))
        self.components = {}
        for c in sysel.find(Q("ssd", "Elements")).findall(Q("ssd", "Component")):
            name = c.get("name")
            conns = {}
            ce = c.find(Q("ssd", "Connectors"))
            for con in (ce if ce is not None else []):
                typ = con[0] if len(con) else None
                conns[con.get("name")] = {
                    "kind": con.get("kind"),
                    "type": etree.QName(typ).localname if typ is not None else None,
                    "unit": typ.get("unit") if typ is not None else None}
            self.components[name] = {"source": c.get("source"), "connectors": conns,
                                     "bindings": self._bindings(c)}
        self.system_bindings = self._bindings(sysel)
        self.connections = []
        for c in sysel.find(Q("ssd", "Connections")).findall(Q("ssd", "Connection")):
            self.connections.append((c.get("startElement"), c.get("startConnector"),
                                     c.get("endElement"), c.get("endConnector")))
        de = self.ssd.find(Q("ssd", "DefaultExperiment"))
        self.start_time = _float(de.get("startTime")) if de is not None else 0.0
        self.stop_time = _float(de.get("stopTime")) if de is not None else None
        self.step_size = None
        for fs in self.ssd.iter(Q("osp", "FixedStepAlgorithm")):
            self.step_size = float(fs.get("baseStepSize"))
        if self.step_size is None:
            for fs in self.ssd.iter(Q("oms", "FixedStepMaster")):
                self.step_size = float(fs.get("stepSize"))

    def _bindings(self, el) -> list[dict]:
        """[{name: value}] in document order (a later binding wins)."""
        out = []
        pbs = el.find(Q("ssd", "ParameterBindings"))
        if pbs is None:
            return out
        for pb in pbs.findall(Q("ssd", "ParameterBinding")):
            prefix = pb.get("prefix") or ""
            src = pb.get("source")
            if src:
                f = self.root / src
                if not f.exists():
                    raise MasterError(f"parameter set {src} not found in {self.path}")
                data = f.read_bytes()
                problems = sspmod.validate(data, "ssv")
                if problems:
                    raise MasterError(f"{src} is not valid SSP 1.0: " + "; ".join(problems[:5]))
                ps = etree.fromstring(data)
            else:
                pv = pb.find(Q("ssd", "ParameterValues"))
                ps = pv.find(Q("ssv", "ParameterSet")) if pv is not None else None
                if ps is None:
                    continue
            values = {}
            for p in ps.iter(Q("ssv", "Parameter")):
                name = p.get("name")
                if prefix:
                    if not name.startswith(prefix):
                        continue
                    name = name[len(prefix):]
                v = p[0]
                kind = etree.QName(v).localname
                raw = v.get("value")
                val = {"Real": float, "Integer": int, "Boolean": lambda s: s == "true",
                       "String": str}.get(kind, str)(raw)
                values[name] = (kind, val, v.get("unit"))
            out.append(values)
        return out

    def fmu_path(self, comp) -> pathlib.Path:
        src = self.components[comp]["source"]
        p = self.root / src
        if not p.exists():
            raise MasterError(f"component {comp}: FMU {src} not found in {self.path}")
        return p
