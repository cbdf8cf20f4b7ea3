"""Co-simulation master on fmpy's FMU2Slave: reads an SSD
(:class:`.system.System`), checks its connections and refuses an algebraic
loop among direct-feedthrough outputs (:mod:`.connections`), applies the
parameters before initialization, exchanges values in initialization mode
in dependency order, then at every communication point propagates outputs
to inputs along the feedthrough order ("gauss-seidel") or reads every output
before it sets any input ("jacobi", the plain one-step-delay schedule),
records ``time`` and ``<component>.<variable>`` of every output and steps
every FMU; steps are counted as integers.  The exchange is batched
(:mod:`.exchange`: one fmi2Get/Set call per FMU, type and round, a whole
point in one call of the C stepper); ``batched=False`` makes one call per
value, the plain reading of the schedule, with the same results to the last
bit (tested).
"""
from __future__ import annotations

import math
import shutil

from fmpy import extract, read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import FMU2Slave

from .. import tempdirs
from . import fmi_log, parameters, stepper
from .connections import Wiring
from .exchange import Point, Run, as_list, plan, report_point
from .system import MasterError, System  # noqa: F401 (part of this module's API)



class Master:
    """The FMUs of a :class:`System`, instantiated and owned.

    Use it as a context manager (``with Master(system) as m: m.run()``) or
    call :meth:`close`: that terminates and frees every instance and removes
    the extracted FMUs, also after an error.  A failed constructor leaves
    nothing behind.  :meth:`run` may be called again: the FMUs are reset
    (fmi2Reset) and the parameters applied anew.

    Schedules.  Both step every FMU from the same communication point t to
    t + h (the FMUs' doStep calls do not depend on each other); they differ in
    the exchange at t.  "gauss-seidel" (the default): outputs are read and
    propagated to inputs in the order of the declared direct feedthrough, so a
    feedthrough output (the Engine's torque from its request) is read after
    its inputs were set at t -- ordered propagation, parallel stepping (libcosim
    calls the stepping part "fixed-step Jacobi"; our name is kept because the
    CLI and the report use it).  "jacobi": every output is read before any
    input is set, the plain one-step-delay exchange, as libcosim does it.
    """

    def __init__(self, system: System, step_size: float | None = None,
                 schedule: str = "gauss-seidel", logging: bool = False, overrides=None,
                 batched: bool = True):
        if schedule not in ("gauss-seidel", "jacobi"):
            raise MasterError(f"unknown schedule {schedule!r}")
        self.sys = system
        self.schedule = schedule
        h = step_size if step_size is not None else system.step_size
        if h is None or not (h > 0 and math.isfinite(h)):
            raise MasterError(f"step size must be positive (SSD gives {system.step_size!r})")
        self.h = float(h)
        self.logging = logging
        self.overrides = dict(overrides or {})
        #: one FMI call per FMU, type and direction per communication point
        #: (False: one call per value, the plain reading of the schedule; same
        #: results to the last bit, tested)
        self.batched = batched
        self.fmus = {}
        self.md = {}
        self.vars = {}
        self._dirs = []
        #: instance -> "instantiated", "terminated" or "failed" (the last FMI
        #: call failed: only fmi2Reset or fmi2FreeInstance are allowed)
        self._state = {}
        self.messages = fmi_log.MESSAGES
        try:
            self._load()
            self.wiring = Wiring(system, self.md, self.vars)
            self.links, self.source_of = self.wiring.links, self.wiring.source_of
            self.connected_outputs, self.order = self.wiring.connected_outputs, self.wiring.order
        except BaseException:
            self.close()  # no instance or extracted folder left behind
            raise

    # -- loading and checks ----------------------------------------------
    def _load(self):
        for comp in self.sys.components:
            path = self.sys.fmu_path(comp)
            try:
                md = read_model_description(str(path))
            except Exception as e:  # fmpy's ValidationError, a bad zip, ...
                raise MasterError(f"component {comp}: {path.name} is not a loadable FMU: "
                                  f"{type(e).__name__}: {e}") from None
            d = extract(str(path), unzipdir=tempdirs.make("fmu"))
            self._dirs.append(d)
            f = FMU2Slave(guid=md.guid, unzipDirectory=d,
                          modelIdentifier=md.coSimulation.modelIdentifier, instanceName=comp)
            fmi_log.MESSAGES.pop(comp, None)
            if self.logging:
                fmi_log.ECHO.add(comp)
            else:
                fmi_log.ECHO.discard(comp)
            f.instantiate(callbacks=fmi_log.callbacks(), loggingOn=True)
            self.fmus[comp] = f
            self._state[comp] = "instantiated"
            self.md[comp] = md
            self.vars[comp] = {v.name: v for v in md.modelVariables}

    # -- values -------------------------------------------------------------
    def get(self, comp, v):
        f = self.fmus[comp]
        try:
            if v.type == "Real":
                return f.getReal([v.valueReference])[0]
            if v.type == "Integer":
                return f.getInteger([v.valueReference])[0]
            if v.type == "Boolean":
                return f.getBoolean([v.valueReference])[0]
            return f.getString([v.valueReference])[0]
        except FMICallException as e:
            self._failed(comp, f"fmi2Get{v.type} of {v.name}", None, e)

    def set(self, comp, v, value):
        f = self.fmus[comp]
        try:
            if v.type == "Real":
                f.setReal([v.valueReference], [float(value)])
            elif v.type == "Integer":
                f.setInteger([v.valueReference], [int(value)])
            elif v.type == "Boolean":
                f.setBoolean([v.valueReference], [bool(value)])
            else:
                f.setString([v.valueReference], [str(value)])
        except FMICallException as e:
            self._failed(comp, f"fmi2Set{v.type} of {v.name} = {value!r}", None, e)

    def propagate(self, outputs=()) -> dict:
        """The exchange of a communication point one value at a time, the plain
        reading of the schedule (the oracle of :meth:`exchange`); returns every
        value read, {(component, output): value}.  ``outputs``: [(component,
        variable)] also to be read (for recording): under Jacobi with the
        connected ones, before any input is set (so the record holds what was
        delivered); under Gauss-Seidel after the propagation."""
        if self.schedule == "jacobi":
            values = {(a, va.name): self.get(a, va) for (a, va), _ in self.links}
            for c, v in outputs:
                if (c, v.name) not in values:
                    values[(c, v.name)] = self.get(c, v)
            for (a, va), (c, vc) in self.links:
                self.set(c, vc, values[(a, va.name)])
            return values
        values = {}
        for kind, comp, name in self.order:
            if kind == "out":
                if (comp, name) in self.connected_outputs:
                    values[(comp, name)] = self.get(comp, self.vars[comp][name])
            elif (comp, name) in self.source_of:
                a, va = self.source_of[(comp, name)]
                self.set(comp, self.vars[comp][name], values[(a, va.name)])
        for c, v in outputs:
            if (c, v.name) not in values:
                values[(c, v.name)] = self.get(c, v)
        return values

    # -- the exchange -----------------------------------------------------------
    def _failed(self, comp, call, status, cause=None):
        """Raise the MasterError of a failed FMI call: the FMU, the call, its
        status (or fmpy's exception ``cause``) and the FMU's last messages;
        the FMU is in error from here."""
        self._state[comp] = "failed"
        why = "; ".join(self.messages.get(comp, [])[-3:])
        what = f"returned status {status}" if cause is None else f"failed ({cause})"
        raise MasterError(f"{comp}: {call} {what}" + (f": {why}" if why else "")) from cause

    def point(self, record=(), schedule=None):
        """The batched communication point under ``schedule`` (the master's by
        default), recording the outputs ``record`` ([(comp, name)]): one
        fmi2Get/Set call per FMU, type and round, run by the C stepper
        (:class:`.exchange.Point`).  None where it cannot run: without
        ``batched``, without a C compiler, or with String connections (then
        :meth:`propagate` exchanges one value per call)."""
        links = [((a, va.name), (c, vc.name)) for (a, va), (c, vc) in self.links]
        batches = plan(schedule or self.schedule, links, self.wiring.feedthrough(),
                       lambda k: self.vars[k[0]][k[1]].type, record)
        run = stepper.library() if self.batched else None
        if run is None or any(b.typ == "String" for b in batches):
            return None
        return Point(run, batches, self.fmus, lambda k: self.vars[k[0]][k[1]].valueReference,
                     record, self.h, self._failed)

    def apply_parameters(self):
        """Set every parameter value of :func:`.parameters.values` (the SSD's
        bindings and the master's ``overrides``)."""
        for (comp, name), val in parameters.values(self.sys, self.vars, self.overrides).items():
            self.set(comp, self.vars[comp][name], val)

    # -- run ---------------------------------------------------------------
    def outputs(self):
        """[(component, variable)] of every output, in column order."""
        return [(comp, v) for comp, md in self.md.items() for v in md.modelVariables
                if v.causality == "output"]

    def columns(self, record=True) -> list[str]:
        """The column names of a run with ``record`` (see :meth:`recorded`)."""
        return ["time"] + [f"{c}.{v.name}" for c, v in self.recorded(record)]

    def recorded(self, record=True):
        """[(component, variable)] that a run with ``record`` records: every
        output (True), none (False), or the outputs named in ``record`` (an
        iterable of column names "component.variable", in that order)."""
        if record is True:
            return self.outputs()
        if record is False or record is None:
            return []
        if isinstance(record, str):
            raise MasterError("record: a list of column names, not one string")
        by_name = {f"{c}.{v.name}": (c, v) for c, v in self.outputs()}
        names = list(record)
        unknown = [n for n in names if n not in by_name]
        if unknown:
            raise MasterError(f"record: no such output {', '.join(map(repr, unknown))} "
                              f"(outputs are {', '.join(by_name)})")
        twice = sorted({n for n in names if names.count(n) > 1})
        if twice:
            raise MasterError(f"record: {', '.join(twice)} named more than once")
        return [by_name[n] for n in names]

    def run(self, stop_time: float | None = None, progress=None, record=True, sink=None):
        """Initialize and step to stop_time.  Returns (columns, rows); with
        ``sink`` each row goes there as it is recorded and ``rows`` is empty,
        so memory does not grow with the stop time; on a failed step the rows
        up to it are in the sink when MasterError is raised.  A sink has
        ``.row(values)``, which copies what it keeps (``values`` may be
        reused after the call), and may also lend its block of rows
        (``free``, ``took``: :class:`.exchange.Run`; e.g.
        :class:`hm440.results.CsvSink`), which the master then fills; or
        ``sink`` is a function of the column names that makes one once
        initialization has succeeded.  ``record``: every output (True, the
        default), none (False: ``rows`` stays empty), or the column names
        listed ("component.variable", in that order, after time): an output
        neither connected nor recorded is not read, so an FMU evaluates it
        only when it must."""
        t0 = self.sys.start_time or 0.0
        t_stop = stop_time if stop_time is not None else self.sys.stop_time
        if t_stop is None or not t0 < t_stop < math.inf:  # (NaN fails too)
            raise MasterError(f"stop time must be finite and after the start time {t0:g} s, "
                              f"got {t_stop!r}")
        if not self.fmus:
            raise MasterError("this master is closed: make a new one")
        outputs = self.recorded(record)
        columns = self.columns(record)
        rows = []
        self._reset()
        try:
            self._initialize(t0, t_stop)
            if callable(sink) and not hasattr(sink, "row"):
                # a factory: the sink is made once every FMU has accepted its
                # parameters and initialized (an existing result stays as it
                # is until then)
                sink = sink(columns)
            # (a row is the point's own memory until its next call: copied here)
            emit = (sink.row if sink is not None else lambda r: rows.append(as_list(r))
                    ) if outputs else None
            self._steps(t0, int(round((t_stop - t0) / self.h)), outputs, emit, progress, sink)
            for comp, f in self.fmus.items():
                self._call(comp, "fmi2Terminate", f.terminate)
                self._state[comp] = "terminated"
        except BaseException:
            for comp in self.fmus:  # an FMI call raised: its state is unknown
                if self._state[comp] != "terminated":
                    self._state[comp] = "failed"
            raise
        return columns, rows

    def _initialize(self, t0, t_stop):
        """setupExperiment, the parameters, and initialization mode with the
        exchange in dependency order under either schedule (one Jacobi pass
        would start the FMUs from each other's start values)."""
        for comp, f in self.fmus.items():
            self._call(comp, "fmi2SetupExperiment", f.setupExperiment, startTime=t0,
                       stopTime=t_stop)
        self.apply_parameters()
        for comp, f in self.fmus.items():
            self._call(comp, "fmi2EnterInitializationMode", f.enterInitializationMode)
        point = self.point(schedule="gauss-seidel")
        if point is not None:
            point(t0)
        else:
            schedule, self.schedule = self.schedule, "gauss-seidel"
            try:
                self.propagate()
            finally:
                self.schedule = schedule
        for comp, f in self.fmus.items():
            self._call(comp, "fmi2ExitInitializationMode", f.exitInitializationMode)

    def _steps(self, t0, n, outputs, emit, progress, sink=None):
        """The communication points t0 + k h, k = 0 .. n: the exchange, the
        row to ``emit`` (None: no record), then every FMU's step.  With the
        C stepper, and a sink that lends its block or no record, many points
        a call of the stepper (:class:`.exchange.Run`: a point whose row the
        sink will not keep only exchanges); otherwise one point a call."""
        keys = [(c, v.name) for c, v in outputs]
        point = self.point(keys)
        if point is not None and (emit is None or hasattr(sink, "free")):
            bare = self.point() if keys else point
            return Run(point, bare, t0, n)(sink if emit is not None else None, progress)
        h, second = self.h, 1.0
        report = report_point(t0, h, n, 0, second) if progress else None
        for k in range(n + 1):
            t = t0 + k * h
            if point is not None:  # the exchange, the row and the steps in one call
                row = point(t, k < n, emit)
                if emit is not None:
                    emit(row)
            else:
                values = self.propagate(outputs)
                if emit is not None:
                    # the values exchanged, not a second read (a read after the
                    # inputs were set can differ from what was delivered)
                    emit([t] + [float(values[key]) for key in keys])
                self._step_all(t, h, k < n)
            if k == report:
                progress(t, n, k)
                second += 1.0
                report = report_point(t0, h, n, k + 1, second)

    def _step_all(self, t, h, step=True):
        for comp, f in self.fmus.items() if step else ():
            st = f.dll.fmi2DoStep(f.component, t, h, 1)
            if st > 1:
                self._failed(comp, f"fmi2DoStep at t = {t:.6f} s", st)

    def _call(self, comp, name, fn, *args, **kw):
        """An fmpy call whose failure becomes a MasterError naming the FMU,
        the call and the FMU's last messages."""
        try:
            fn(*args, **kw)
        except FMICallException as e:
            self._failed(comp, name, None, e)

    def _reset(self):
        """Back to the instantiated state before a (further) run."""
        for comp, f in self.fmus.items():
            if self._state[comp] != "instantiated":
                self._call(comp, "fmi2Reset", f.reset)
                self._state[comp] = "instantiated"

    def close(self):
        """Free every instance and remove the extracted FMUs; idempotent.  Every instance is freed
        even when one call fails; the failures are then raised together as
        one MasterError (when no other exception is on its way: see
        __exit__)."""
        problems = []
        for comp, f in self.fmus.items():
            # fmi2FreeInstance is allowed in every state but a fatal one (FMI
            # 2.0, 4.2.4): a run that stopped in error is freed without a
            # fmi2Terminate that its state no longer allows
            try:
                f.freeInstance()
            except Exception as e:  # keep freeing the others
                problems.append(f"{comp}: fmi2FreeInstance failed: {e}")
        self.fmus = {}
        self._state = {}
        for d in self._dirs:
            shutil.rmtree(d, ignore_errors=True)
        self._dirs = []
        if problems:
            raise MasterError("closing the FMUs: " + "; ".join(problems))

    def __enter__(self):
        return self

    def __exit__(self, exc_type, exc, tb):
        try:
            self.close()
        except MasterError:
            if exc_type is None:
                raise  # otherwise the error on its way is the one to report
        return False


def simulate(ssp_path, ssd: str | None = None, stop_time=None, step_size=None,
             schedule="gauss-seidel", progress=None, logging=False, sink=None, overrides=None):
    """Run an SSD of an .ssp with this master; (columns, rows) (rows empty
    with ``sink``: see :meth:`Master.run`)."""
    with System(ssp_path, ssd) as system, \
            Master(system, step_size=step_size, schedule=schedule, logging=logging,
                   overrides=overrides) as m:
        return m.run(stop_time=stop_time, progress=progress, sink=sink)
