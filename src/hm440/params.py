"""Every parameter of the HM440 model, in one place (SI units).

Appendix I of the thesis (inertias, planetary moduli, clutch and band geometry,
vehicle), the converter coefficients of eqs. 2.2.4.1-3, the driveline of section
2.3, the friction law of section 2.2.3, and the values the thesis does not give
(lock-up clutch geometry, engine air path): those are ours and are documented in
``docs/modelling.md``.

Names follow the thesis symbols (I_SI, R_RR, ...).  The module is standard
library only: the FMUs carry a copy of it.
"""
from __future__ import annotations

from dataclasses import dataclass, field, fields, replace
import math

from .params_control import ClosedLoop, Driver, OncomingProfile, OpenLoop, ShiftMap  # noqa: F401
from .params_engine import Engine  # noqa: F401
from .units import KPH, MPH, RPM, SPEED_LIMIT, START_ENGINE_SPEED, THROTTLE_FULL  # noqa: F401


@dataclass(frozen=True)
class Inertias:
    """Lumped inertias of Appendix I, kg.m^2."""

    I_E: float = 0.087  #: engine
    I_P: float = 0.058  #: converter pump
    I_T: float = 0.05623  #: turbine, chain, input and third clutch housings
    I_SI: float = 0.00102  #: input sun, two sprags, fourth clutch plate
    I_RR: float = 0.00902  #: reaction ring, input carrier, reverse drum
    I_SR: float = 0.00452  #: reaction sun
    I_CR: float = 0.005806  #: reaction carrier, input ring, final drive gear


@dataclass(frozen=True)
class Planetary:
    """Transformer moduli of the compound planetary (eqs. 2.2.1.4-5, Appendix I)."""

    R_SI: float = 0.2955
    R_RI: float = 0.7045
    R_SR: float = 0.3621
    R_RR: float = 0.6379
    R_D: float = 0.3521  #: final drive, w_o = R_D w_CR (eq. 2.2.3.8)


@dataclass(frozen=True)
class PlateClutch:
    """Plate clutch of Appendix I: T = N P mu A R Sgn(w) (eq. 2.2.3.1 with N, the number of surfaces)."""

    N: int  #: number of friction surfaces
    R: float  #: effective plate radius, m
    A: float  #: piston area, m^2


@dataclass(frozen=True)
class Band:
    """Band of Appendix I: T = P A R (exp(mu theta) - 1) Sgn(w) (eq. 2.2.3.2)."""

    theta: float  #: wrap angle, rad
    R: float  #: drum radius, m
    A: float  #: piston area, m^2


@dataclass(frozen=True)
class Friction:
    """Friction coefficient of section 2.2.3: mu(0) = 0.1545, else
    mu = 0.0631 + 0.0504 exp(-0.033 |w|), w the slip in rad/s."""

    mu_static: float = 0.1545
    mu_0: float = 0.0631
    mu_1: float = 0.0504
    mu_decay: float = 0.033  #: s/rad
    #: slip below which an element counts as not slipping (rad/s); numerical
    #: zero for the drift of a locked constraint, far below any physical slip
    slip_zero: float = 1e-9


@dataclass(frozen=True)
class Clutches:
    """The friction elements: four plate clutches, two bands, the lock-up clutch.

    Lock-up clutch geometry is not in the thesis.  Ours: one friction
    disc with two surfaces on a 0.125 m effective radius and a 0.030 m^2
    piston, giving 580 N.m static capacity at 0.5 MPa, about twice the peak
    engine torque.
    """

    C1: PlateClutch = PlateClutch(N=8, R=0.052, A=0.0070)  #: input
    C2: PlateClutch = PlateClutch(N=10, R=0.055, A=0.0075)  #: second
    C3: PlateClutch = PlateClutch(N=8, R=0.050, A=0.0059)  #: third
    C4: PlateClutch = PlateClutch(N=2, R=0.055, A=0.0078)  #: fourth
    B12: Band = Band(theta=12.0, R=0.069, A=0.0043)  #: 1-2 band
    BR: Band = Band(theta=6.0, R=0.075, A=0.0044)  #: reverse band
    LU: PlateClutch = PlateClutch(N=2, R=0.125, A=0.030)  #: lock-up (ours)


@dataclass(frozen=True)
class Converter:
    """Torque converter of section 2.2.5, torques in N.m, speeds in rad/s.

    Converter mode (eqs. 2.2.4.1-2) T = a w_P^2 + b w_P w_T + c w_T^2;
    coupling mode (eq. 2.2.4.3) T_P = T_T with the coupling coefficients.
    """

    pump: tuple = (3.4325e-3, 2.2210e-3, -4.6041e-3)  #: eq. 2.2.4.1
    turbine: tuple = (5.7656e-3, 3.107e-4, -5.4323e-3)  #: eq. 2.2.4.2
    coupling: tuple = (-6.7644e-3, 3.20084e-2, -2.52441e-2)  #: eq. 2.2.4.3
    #: speed ratio w_T/w_P below which both torques keep their value at it
    #: (ours; 0: the printed curves, whose turbine torque rises with w_T up
    #: to w_T/w_P = 0.0286 and so feeds a turbine oscillation near stall)
    stall_ratio: float = 0.0
    #: "static": the torques of the curves at every instant (the thesis);
    #: "dynamic": both torques lag the curves' with time_constant, the
    #: fluid's inertia (t_c dT/dt + T = T_steady, Simscape Driveline's
    #: torque-converter lag; ours)
    model: str = "static"
    time_constant: float = 0.02  #: s, the dynamic model's lag


@dataclass(frozen=True)
class Driveline:
    """Output shaft and vehicle of section 2.3 (Appendix I for m and r)."""

    k: float = 7625.0  #: shaft spring rate, N.m/rad
    #: shaft damping, N.m.s/rad, in parallel with the spring: T_S = T_k +
    #: c (R_D w_CR - w_V) (ours; 0: the thesis's undamped shaft)
    c: float = 0.0
    mass: float = 1644.0  #: vehicle mass, kg
    tire_radius: float = 0.3214  #: m
    load_c0: float = 158.2  #: rolling resistance, N (eq. 2.3.2)
    load_c2: float = 4.479e-2  #: aerodynamic term, N/(km/h)^2 (eq. 2.3.2)

    @property
    def I_V(self) -> float:
        """Equivalent vehicle inertia I_V = m r^2 (eq. 2.3.1)."""
        return self.mass * self.tire_radius ** 2


@dataclass(frozen=True)
class Valves:
    """The clutch-pressure valves (ours; the thesis
    applies every commanded pressure at once): each element's pressure follows
    its command at most ``rate`` Pa/s, in steps of ``resolution`` Pa (a
    solenoid valve's pressure control resolution).  Ideal by default."""

    rate: float = math.inf  #: Pa/s
    resolution: float = 0.0  #: Pa


@dataclass(frozen=True)
class HM440:
    """The whole parameter set."""

    inertias: Inertias = field(default_factory=Inertias)
    planetary: Planetary = field(default_factory=Planetary)
    clutches: Clutches = field(default_factory=Clutches)
    friction: Friction = field(default_factory=Friction)
    converter: Converter = field(default_factory=Converter)
    driveline: Driveline = field(default_factory=Driveline)
    engine: Engine = field(default_factory=Engine)
    open_loop: OpenLoop = field(default_factory=OpenLoop)
    closed_loop: ClosedLoop = field(default_factory=ClosedLoop)
    valves: Valves = field(default_factory=Valves)
    shift_map: ShiftMap = field(default_factory=ShiftMap)
    driver: Driver = field(default_factory=Driver)


DEFAULT = HM440()

def with_values(obj, values: dict):
    """A copy of a parameter dataclass with dotted names replaced."""
    nested: dict = {}
    direct = {}
    for key, value in values.items():
        head, _, rest = key.partition(".")
        if head not in obj.__dataclass_fields__:
            raise KeyError(f"unknown parameter {key!r}")
        if rest:
            nested.setdefault(head, {})[rest] = value
        else:
            direct[head] = value
    for head, sub in nested.items():
        direct[head] = with_values(getattr(obj, head), sub)
    return replace(obj, **direct)


#: physical ranges of parameters, by dotted-name pattern: (lo, hi, lo open?)
#: checked by :func:`check`; a pattern ending in "." covers a group
#: (masses, inertias, lengths, volumes and the shaft stiffness have physical
#: minima: a value 10^3-10^6 below the HM440's is refused, not divided by)
_RANGES = [
    ("inertias.", 1e-6, 1e3, False), ("planetary.", 0.0, 1.0, True),
    ("clutches.", 0.0, math.inf, True), ("clutches.C", 1e-3, 10.0, False),
    ("clutches.B", 1e-3, 10.0, False), ("clutches.LU", 1e-3, 10.0, False),
    ("clutches.C1.N", 1, 100, False), ("clutches.C2.N", 1, 100, False),
    ("clutches.C3.N", 1, 100, False), ("clutches.C4.N", 1, 100, False),
    ("clutches.LU.N", 1, 100, False), ("clutches.B12.theta", 0.1, 100.0, False),
    ("clutches.BR.theta", 0.1, 100.0, False),
    ("driveline.k", 1.0, 1e9, False), ("driveline.c", 0.0, 1e6, False),
    ("converter.stall_ratio", 0.0, 0.5, False), ("converter.time_constant", 1e-3, 10.0, False),
    ("driveline.mass", 1.0, 1e6, False), ("driveline.tire_radius", 0.01, 10.0, False),
    ("driveline.load_c", 0.0, math.inf, False), ("friction.mu_static", 0.0, math.inf, True),
    ("friction.mu_0", 0.0, math.inf, False), ("friction.mu_1", 0.0, math.inf, False),
    ("friction.mu_decay", 0.0, math.inf, False), ("friction.slip_zero", 0.0, math.inf, True),
    ("engine.V_d", 1e-5, 1.0, False), ("engine.V_m", 1e-5, 1.0, False),
    ("engine.n_cyl", 1, 16, False), ("engine.P_amb", 1e3, 1e6, False),
    ("engine.T_m", 100.0, 1000.0, False), ("engine.R_air", 1.0, 1e4, False),
    ("engine.throttle_max_flow", 0.0, math.inf, False), ("engine.eta_", 0.0, math.inf, False),
    ("engine.N_eta_peak", 0.0, math.inf, True), ("engine.delay_", 0.0, math.inf, True),
    ("engine.throttle_max", 0.0, THROTTLE_FULL, True), ("engine.request_lag", 0.0, math.inf, False),
    ("engine.retard_min_fraction", 0.0, 1.0, False), ("engine.retard_lag", 0.0, math.inf, False),
    ("engine.request_delay", 0.0, 1.0, False),
    ("engine.drag_speed", 0.0, math.inf, True), ("engine.fire_speed", 0.0, math.inf, True),
    ("engine.rev_", 0.0, math.inf, True), ("engine.fuel_", 0.0, math.inf, True),
    ("engine.throttle_leak_flow", 0.0, math.inf, False),
    ("engine.idle_decel_opening", 0.0, 1.0, False),
    ("engine.idle_", 0.0, math.inf, False), ("engine.starter_", 0.0, math.inf, False),
    # pressures: the Transmission FMU's pressure inputs take at most 1e8 Pa
    ("open_loop.p_", 0.0, 1e8, False), ("open_loop.profile", 0.0, 1e8, False),
    ("open_loop.profile_12.rate", 0.0, math.inf, False),
    ("open_loop.profile_23.rate", 0.0, math.inf, False),
    ("open_loop.profile_34.rate", 0.0, math.inf, False),
    ("open_loop.throttle", 0.0, THROTTLE_FULL, False), ("open_loop.brake_torque", 0.0, math.inf, False),
    ("closed_loop.shift_time", 0.0, math.inf, True), ("closed_loop.phi", 0.0, math.inf, True),
    ("closed_loop.sample_time", 0.0, math.inf, False), ("closed_loop.lost_fraction", 0.0, math.inf, True),
    ("closed_loop.mu_adaptation", 0.0, 1.0, False), ("closed_loop.p_LU", 0.0, 1e8, False),
    ("closed_loop.pickup_teeth", 1, 100000, False), ("closed_loop.pickup_resolution", 0.0, 1.0, True),
    ("closed_loop.pickup_jitter", 0.0, 1.0, False), ("closed_loop.pickup_seed", 0, 2**31 - 1, False),
    ("closed_loop.observer_pole", 0.0, math.inf, True),
    ("closed_loop.handover_overshoot", 0.0, 1.0, False),
    ("closed_loop.retard_margin", 0.0, 1.0, False),
    ("closed_loop.min_torque_phase", 0.0, math.inf, False),
    ("closed_loop.max_shift_time", 0.0, math.inf, True),
    ("shift_map.", 0.0, math.inf, False), ("shift_map.lockup_slip_time", 1e-3, 10.0, False),
    ("shift_map.down_slip_time", 1e-3, 10.0, False),
    ("valves.rate", 0.0, math.inf, True), ("valves.resolution", 0.0, math.inf, False),
    ("driver.", 0.0, math.inf, False), ("driver.rotating_mass_factor", 0.0, 1.0, False),
]
THROTTLE_MODELS = ("cho_hedrick", "crossley_cook")
ACTUATORS = ("ideal", "realizable")
TRAJECTORIES = ("thesis", "engine_limited")
LOCKUP_CONTROLS = ("slip", "ramp")
CONVERTER_MODELS = ("static", "dynamic")
#: the string parameters and the values each may take
CHOICES = {"engine.throttle_model": THROTTLE_MODELS, "engine.actuator": ACTUATORS,
           "closed_loop.trajectory": TRAJECTORIES, "shift_map.lockup_control": LOCKUP_CONTROLS,
           "converter.model": CONVERTER_MODELS, "shift_map.downshift_control": ("open", "closed"),
           "closed_loop.upshift_slip": ("quintic", "cosine")}


def flat_items(obj, prefix=""):
    """(dotted name, value) of every leaf parameter, tuple entries as
    name[1], name[2], ... (the FMU parameter names)."""
    for f in fields(obj):
        v = getattr(obj, f.name)
        name = f"{prefix}{f.name}"
        if hasattr(v, "__dataclass_fields__"):
            yield from flat_items(v, name + ".")
        elif isinstance(v, tuple):
            for i, x in enumerate(v, start=1):
                yield f"{name}[{i}]", x
        else:
            yield name, v


def param_range(name: str):
    """(lo, hi, lo_open) of the core parameter ``name`` (dotted, as
    :func:`flat_items` names it), None when it has no range."""
    best = None
    for pat, lo, hi, open_lo in _RANGES:
        if name.startswith(pat) and (best is None or len(pat) > len(best[0])):
            best = (pat, lo, hi, open_lo)
    return None if best is None else best[1:]


def _field_docs() -> dict:
    """{class name: (class doc's first sentence, {field: its ``#:`` comment})}
    read from the sources of the parameter modules: the comment on a field's
    line, else the ``#:`` lines above the run of consecutive fields it belongs
    to."""
    import os

    out = {}
    for name in ("params.py", "params_engine.py", "params_control.py"):
        with open(os.path.join(os.path.dirname(__file__), name), encoding="utf-8") as f:
            out.update(_field_docs_of(f.read()))
    return out


def _field_docs_of(src: str) -> dict:
    import ast
    import io
    import re
    import tokenize

    comments, own_line = {}, set()
    for tok in tokenize.generate_tokens(io.StringIO(src).readline):
        if tok.type == tokenize.COMMENT and tok.string.startswith("#:"):
            comments[tok.start[0]] = tok.string[2:].strip()
            if tok.line.strip().startswith("#"):
                own_line.add(tok.start[0])
    out = {}
    for node in ast.parse(src).body:
        if not isinstance(node, ast.ClassDef):
            continue
        docs = {}
        # a #: block above a run of scalar fields documents them all
        block, block_end = None, -1
        for st in node.body:
            if isinstance(st, ast.AnnAssign) and isinstance(st.target, ast.Name):
                text = comments.get(st.lineno) if st.lineno not in own_line else None
                above, k = [], st.lineno - 1
                while k in own_line:
                    above.insert(0, comments[k])
                    k -= 1
                scalar = isinstance(st.annotation, ast.Name) and st.annotation.id in (
                    "float", "int", "bool", "str", "tuple")
                if above:
                    block = " ".join(above) if scalar else None
                elif st.lineno != block_end + 1 or not scalar:
                    block = None
                block_end = st.end_lineno
                text = text or block
                if text:
                    docs[st.target.id] = text
        para = " ".join((ast.get_docstring(node) or "").strip().split("\n\n")[0].split())
        first = re.split(r"\.\s+(?=[A-Z])", para)[0].rstrip(".")  # the first sentence
        out[node.name] = (first or node.name, docs)
    return out


def describe(name: str, with_range: bool = True) -> str:
    """What the core parameter ``name`` (dotted, tuple entries as name[i])
    is: its symbol, its ``#:`` comment in this module (else its group's
    description), the member it belongs to, its allowed values or range,
    e.g. ``"N: number of friction surfaces (C1, input: Plate clutch of
    Appendix I); >= 1, <= 100"``."""
    docs = _field_docs()
    obj, parts, what = DEFAULT, name.split("."), []
    index = None
    last = parts[-1]
    if last.endswith("]"):
        last, _, i = last[:-1].partition("[")
        index = int(i)
        parts[-1] = last
    for part in parts:
        cls = type(obj).__name__
        head, fields_ = docs.get(cls, (cls, {}))
        what.append((part, fields_.get(part), head))
        obj = getattr(obj, part)
    part, doc, head = what[-1]
    text = f"{part}: {doc or head}"
    if index is not None:
        text += f", entry {index}"
    if doc and len(doc.split()) < 4 and len(what) == 2:  # a unit, a number: say of what
        text += f" ({head})"
    if len(what) > 2:  # a member of a group member (clutches.C1.N): say which
        p, d, _ = what[-2]
        text += f" ({p}{', ' + d if d else ''}: {head})"
    rng = param_range(name)
    if not with_range:
        return text
    if isinstance(getattr_path(name), str) and name in CHOICES:
        text += "; one of " + ", ".join(f'"{c}"' for c in CHOICES[name])
    elif rng is not None:
        lo, hi, open_lo = rng
        text += f"; {'>' if open_lo else '>='} {lo:g}" + (f", <= {hi:g}" if hi < math.inf else "")
    return text


def getattr_path(name: str):
    """The default value of the core parameter ``name`` (dotted, name[i])."""
    return dict(flat_items(DEFAULT))[name]


def check(p: HM440) -> HM440:
    """Every parameter within its physical range (positive inertias,
    stiffness, mass, radii, areas, plate counts; friction coefficients and
    pressures not negative; throttle angles 0-90 deg; a known throttle model);
    ValueError naming the parameter, its value and the allowed range."""
    problems = []
    for name, v in flat_items(p):
        if isinstance(v, str):
            if name in CHOICES and v not in CHOICES[name]:
                problems.append(f"{name} = {v!r}: must be one of {', '.join(CHOICES[name])}")
            continue
        if isinstance(v, float) and math.isnan(v):
            problems.append(f"{name} = nan: must be a number")
            continue
        rng = param_range(name)
        if rng is None:
            continue
        lo, hi, open_lo = rng
        if (v <= lo if open_lo else v < lo) or v > hi:
            rng = f"{'(' if open_lo else '['}{lo:g}, {hi:g}]"
            problems.append(f"{name} = {v!r}: must lie in {rng}")
    problems += p.shift_map.problems(p.open_loop.upshift_mph)
    if problems:
        raise ValueError("parameters out of range: " + "; ".join(problems))
    return p
