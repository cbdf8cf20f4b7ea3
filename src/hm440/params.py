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

RPM = 2.0 * math.pi / 60.0  #: rad/s per rpm
MPH = 0.44704  #: m/s per mph
KPH = 1.0 / 3.6  #: m/s per km/h
#: deg, the throttle plate fully open (the throttle inputs' and limits' range)
THROTTLE_FULL = 90.0
#: rad/s, the engine speed at the open-loop run's start (chapter 3: the car at rest,
#: the engine at 800 rpm); also the FMUs' default initial speed
START_ENGINE_SPEED = 800.0 * RPM
#: rad/s: |speed| above this (95,000 rpm) is no physical state of any part of
#: the powertrain: a model step that reaches it fails, an FMU refuses a speed
#: input beyond it
SPEED_LIMIT = 1.0e4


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


@dataclass(frozen=True)
class Driveline:
    """Output shaft and vehicle of section 2.3 (Appendix I for m and r)."""

    k: float = 7625.0  #: shaft spring rate, N.m/rad
    mass: float = 1644.0  #: vehicle mass, kg
    tire_radius: float = 0.3214  #: m
    load_c0: float = 158.2  #: rolling resistance, N (eq. 2.3.2)
    load_c2: float = 4.479e-2  #: aerodynamic term, N/(km/h)^2 (eq. 2.3.2)

    @property
    def I_V(self) -> float:
        """Equivalent vehicle inertia I_V = m r^2 (eq. 2.3.1)."""
        return self.mass * self.tire_radius ** 2


@dataclass(frozen=True)
class Engine:
    """Mean-value 3.8 L V6: throttle flow, manifold filling,
    speed-density breathing, 180 deg induction-to-power delay, and the torque
    regression of Crossley & Cook (1991) / Moskwa & Hedrick.

    The throttle is Cho & Hedrick's 3.8 L V6 characteristic with MAX = 0.20
    kg/s (ours); the volumetric-efficiency curve eta_v(N) is our calibration:
    the full-throttle steady-state torque peaks at 262 N.m at 2000 rpm (thesis)
    and is 214 N.m at 3800 rpm (114 hp; GM's carbureted 3.8 L V6 of the period
    was rated 110 hp at 3800 rpm), the value at which the open-loop run
    reaches the 1-2 shift point with the shaft torque of Table 4.2.1; fitted
    by ``benchmarks/engine_calibration.py``.  The peak
    eta_v of 1.04 reflects intake tuning and the regression's origin (a
    different engine), not a literal breathing efficiency.
    """

    V_d: float = 3.8e-3  #: displacement, m^3
    n_cyl: int = 6
    V_m: float = 3.0e-3  #: intake manifold volume, m^3 (ours)
    P_amb: float = 101325.0  #: Pa
    T_m: float = 298.15  #: manifold air temperature, K
    R_air: float = 287.05  #: J/(kg.K)
    #: throttle characteristic: "cho_hedrick" (3.8 L V6 of Cho & Hedrick:
    #: m_ai = MAX TC(theta) PRI(P_m), TC = 1 - cos(1.14459 theta - 1.06) deg up to
    #: 79.46 deg, PRI = 1 - exp(9 (P_m/P_amb - 1))) or "crossley_cook" (the
    #: four-cylinder f(theta) g(P_m) of the MSL example)
    throttle_model: str = "cho_hedrick"
    throttle_max_flow: float = 0.20  #: MAX, kg/s (cho_hedrick; ours)
    #: crossley_cook: f(theta) = sum c_i theta^i, g/s, theta in deg
    throttle_flow: tuple = (2.821, -0.05231, 0.10299, -0.00063)
    #: volumetric efficiency eta_v(N) = eta_peak - eta_curv (N/N_peak - 1)^2
    eta_peak: float = 1.0410
    eta_curv: float = 0.2915
    N_eta_peak: float = 2383.0 * RPM
    eta_min: float = 0.30  #: floor of the eta_v parabola
    #: induction-to-power delay as a crank angle, rad (180 deg)
    delay_angle: float = math.pi
    #: speed below which the delay angle is converted at this speed (rad/s)
    delay_min_speed: float = 30.0
    #: torque regression coefficients (N.m; m_a in g, N in rad/s, sigma deg)
    c0: float = -181.3
    c_ma: float = 379.36
    c_af: float = 21.91
    c_af2: float = -0.85
    c_sa: float = 0.26
    c_sa2: float = -0.0028
    c_n: float = 0.027
    c_n2: float = -0.000107
    c_nsa: float = 0.00048
    c_sama: float = 2.55
    c_sa2ma: float = -0.05
    spark_advance: float = 15.0  #: nominal, deg BTDC
    air_fuel_ratio: float = 14.6  #: nominal
    throttle_max: float = THROTTLE_FULL  #: deg
    #: the torque request's actuator (torque_request_active): "ideal" (the
    #: thesis's section 4: any request is delivered, through request_lag and
    #: request_min/max) or "realizable" (ours: only what the engine
    #: can do now: at most the air path's torque at the driver's throttle and
    #: nominal spark (manifold dynamics and the induction delay included; the
    #: full-throttle curve is its ceiling), at least that torque with its
    #: combustion part cut to retard_min_fraction by spark retard, reached
    #: through the lag retard_lag; the ECU does not open the throttle beyond
    #: the driver's)
    actuator: str = "ideal"
    #: ideal actuator: first-order lag and limits, off by default (lag 0,
    #: limits infinite); request_min/max also bound the realizable actuator
    request_lag: float = 0.0
    request_min: float = -math.inf
    request_max: float = math.inf
    #: realizable actuator, ours: spark retard alone takes the combustion
    #: torque down to about half its MBT value before combustion degrades
    #: (fuel cut-off, which goes further, is not modelled) ...
    retard_min_fraction: float = 0.5
    #: ... within the next firing: 120 deg of crank for six cylinders, 5 ms at
    #: 4000 rpm, s
    retard_lag: float = 0.005
    #: s, a transport delay of the torque request (a bus or ECU delay; ours,
    #: for delay-margin studies; 0: none): the request acts this long after it
    #: is set, whole communication steps at a time
    request_delay: float = 0.0
    # -- standstill, idle and start (ours; not in the thesis, whose engine
    #    never leaves 650-6000 rpm): see docs/modelling.md, M8 --------------
    #: the regression's air-free part (friction and pumping, -37 N.m at
    #: 800 rpm) is scaled by tanh(N / drag_speed): it opposes rotation and
    #: vanishes at standstill, smoothly (no chattering at zero), rad/s
    drag_speed: float = 5.0
    #: combustion needs a turning engine: its torque is scaled by a smoothstep
    #: from 0 at standstill to 1 at fire_speed (143 rpm, cranking speed), rad/s
    fire_speed: float = 15.0
    #: idle-speed control: a bypass (idle air) valve, opening u in [0, 1],
    #: flow u idle_max_flow through the throttle's pressure-ratio law:
    #: u = idle_base (with the throttle closed, below idle_throttle: the ECU's
    #: closed-throttle switch) + a PI controller on engine speed with
    #: conditional-integration anti-windup; target 650 rpm in gear.  The thesis
    #: run never closes the throttle nor falls below 673 rpm: the valve stays
    #: shut there, rad/s
    idle_speed: float = 650.0 * RPM
    idle_max_flow: float = 0.020  #: kg/s (a 3.8 L engine idles on about 5 g/s)
    idle_throttle: float = 1.0  #: deg: the closed-throttle switch
    idle_base: float = 0.25  #: opening with the throttle closed, before the PI
    idle_kp: float = 0.005  #: valve opening per rad/s of speed error
    idle_ki: float = 0.005  #: valve opening per rad/s per s
    #: starter motor (the Engine FMU's ``start`` input): torque falling
    #: linearly to zero at starter_speed, N.m and rad/s
    starter_torque: float = 80.0
    starter_speed: float = 300.0 * RPM


@dataclass(frozen=True)
class OncomingProfile:
    """On-coming pressure of an open-loop upshift (Figure 3.1 of the thesis is missing):
    at the shift command the element is filled to ``p_fill``, then the
    pressure ramps at ``rate`` up to ``p_max``; once the element locks it is
    held at line pressure."""

    p_fill: float  #: Pa
    rate: float  #: Pa/s
    p_max: float  #: Pa

    def pressure(self, tau: float) -> float:
        """Pressure ``tau`` seconds after the shift command, Pa."""
        if tau < 0.0:
            return 0.0
        return min(self.p_max, self.p_fill + self.rate * tau)


@dataclass(frozen=True)
class OpenLoop:
    """Open-loop shift control of chapter 3."""

    throttle_warmup: float = 12.0  #: deg, first t_warmup seconds
    t_warmup: float = 3.0  #: s
    throttle: float = 70.0  #: deg afterwards
    #: ours, for scenarios beyond the thesis: from t_tip_out the throttle is
    #: throttle_tip_out (never in the thesis run)
    t_tip_out: float = math.inf  #: s
    throttle_tip_out: float = 0.0  #: deg
    #: and from t_brake the service brake at the wheels, brake_torque
    t_brake: float = math.inf  #: s
    brake_torque: float = 0.0  #: N.m
    upshift_mph: tuple = (32.3, 52.8, 70.5)  #: 1-2, 2-3, 3-4 shift points
    #: Pa, applied elements.  At 1.2 MPa the second clutch (765 N.m static)
    #: is loaded to 754 N.m at the end of the 2-3 shift and slips at the lock
    #: of C3 in some step sizes; 1.5 MPa gives it a margin
    p_line: float = 1.5e6
    #: Pa, the fourth clutch: with Appendix I's geometry (2 surfaces) it holds
    #: 4th gear at 70 deg throttle only above about 1.6 MPa
    p_line_C4: float = 2.0e6
    profile_12: OncomingProfile = OncomingProfile(p_fill=2.0e5, rate=2.05e6, p_max=1.2e6)
    profile_23: OncomingProfile = OncomingProfile(p_fill=1.0e5, rate=2.7e6, p_max=1.2e6)
    profile_34: OncomingProfile = OncomingProfile(p_fill=1.0e5, rate=6.0e6, p_max=2.0e6)


@dataclass(frozen=True)
class ClosedLoop:
    """Sliding-mode 1-2 shift of chapter 4 (section 4.2 design values)."""

    T_C2_rate: float = 1000.0  #: N.m/s, on-coming torque ramp in the torque phase
    ddT_SD: float = 278.5  #: N.m/s^2, desired T_S second derivative (Table 4.2.1)
    shift_time: float = 0.3  #: s, inertia phase duration (t_f - t1)
    lambda1: float = 0.0  #: 1/s, eq. 4.1.1.1 (0 in the thesis)
    eta1: float = 0.0  #: N.m/s^2, eq. 4.1.1.7
    phi1: float = 1.0  #: N.m/s, boundary layer of S1
    lambda2: float = 0.0  #: 1/s, eq. 4.1.2.7
    eta2: float = 0.0  #: rad/s^2, eq. 4.1.2.10
    phi2: float = 1.0  #: rad/s, boundary layer of S2
    p_LU: float = 1.5e6  #: Pa, lock-up clutch (converter locked, section 4.1)
    #: s, the controller's sample period: p_C2 is chosen so that the mean C2
    #: torque over the coming sample equals T_C2 (the slip, and with it mu,
    #: changes within the sample)
    sample_time: float = 1e-3
    #: 0-1, filter gain of the on-line friction estimate (0: off, the thesis)
    mu_adaptation: float = 0.0
    #: ours: T_S and dT_S/dt from a shaft-torque observer on speed
    #: pickups (w_CR, w_V) instead of ideal torque sensors (the thesis)
    observer: bool = False
    #: the pickups: teeth per revolution, the edge timer's resolution (a 1 MHz
    #: capture timer), Gaussian edge-time jitter (0: none), s; seed
    pickup_teeth: int = 60
    pickup_resolution: float = 1e-6
    pickup_jitter: float = 0.0
    pickup_seed: int = 1
    #: 1/s, the observer's double error pole (carrier and shaft)
    observer_pole: float = 200.0
    #: the 1-2 shaft-torque trajectory: "thesis" (section 4.2: the engine
    #: torque rises in the torque phase to hold T_S up; needs an ideal engine
    #: actuator) or "engine_limited" (ours, the plan of thesis 4.4 within
    #: the engine's torque_min/torque_max: engine at its air-path torque in the
    #: torque phase while C2 shapes T_S; the inertia phase as long as spark
    #: retard needs to pull the engine down; T_S ends at what the engine gives
    #: in 2nd gear, with its slope)
    trajectory: str = "thesis"
    #: engine_limited: the torque phase's T_SD aims this fraction of T_S's
    #: fall beyond the handover (C1's reaction zero), so that it crosses it
    #: (ours)
    handover_overshoot: float = 0.05
    #: engine_limited: the planned engine torque stays this fraction of the
    #: retard range (torque_max - torque_min at t1) above the floor (room for
    #: the feedback terms; ours)
    retard_margin: float = 0.1
    #: engine_limited: s, the shortest torque phase planned (at part throttle
    #: the C2 ramp reaches the handover in a few ms; ours)
    min_torque_phase: float = 0.1
    #: engine_limited: s, the longest inertia phase planned (ours)
    max_shift_time: float = 3.0


@dataclass(frozen=True)
class ShiftMap:
    """The closed-loop upshifts' shift map (ours but the 70 deg
    points, which are chapter 3's 32.3, 52.8 and 70.5 mph): the vehicle
    speed of each upshift against throttle, linear between the points, so
    that part throttle and a tip-out shift where drivers expect (earlier the
    lighter the throttle)."""

    throttle: tuple = (0.0, 20.0, 45.0, 70.0, 90.0)  #: deg
    speeds_12: tuple = (12.0, 15.0, 22.0, 32.3, 34.0)  #: mph
    speeds_23: tuple = (20.0, 25.0, 36.0, 52.8, 56.0)  #: mph
    speeds_34: tuple = (28.0, 35.0, 49.0, 70.5, 75.0)  #: mph
    #: the converter's lock-up clutch is applied from this fraction of the
    #: 1-2 speed (section 4.1's controller needs it locked) ...
    lockup_fraction: float = 0.8
    #: ... ramped to closed_loop.p_LU over this time, s
    lockup_ramp: float = 0.5
    #: between shifts, with the converter locked: the engine's torque is cut
    #: by spark retard by this much per N.m/s of rising shaft torque (an
    #: anti-jerk damper: the locked driveline's surge mode has no damping but
    #: the road's, and a swinging T_S at a shift command is a T_SD the
    #: controller cannot follow), N.m s/N.m (0: off)
    surge_damping: float = 0.004
    #: an upshift starts only once the converter has been locked this long
    #: (its lock-up shock, a tip-out's torque drop damped first), s ...
    settle_time: float = 0.3
    #: ... and with |dT_S/dt| below this (the driveline's surge settled: a
    #: T_S swinging at the command gives a T_SD the controller cannot
    #: follow with the one-sided authority it has), N.m/s
    settle_rate: float = 2000.0
    #: the open-loop controller shifts by this map too (for comparisons;
    #: default off: chapter 3's fixed points open_loop.upshift_mph)
    in_open_loop: bool = False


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
    ("driveline.k", 1.0, 1e9, False),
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
    ("engine.idle_", 0.0, math.inf, False), ("engine.starter_", 0.0, math.inf, False),
    # pressures: the Transmission FMU's pressure inputs take at most 1e8 Pa
    ("open_loop.p_", 0.0, 1e8, False), ("open_loop.profile", 0.0, 1e8, False),
    ("open_loop.profile_12.rate", 0.0, math.inf, False),
    ("open_loop.profile_23.rate", 0.0, math.inf, False),
    ("open_loop.profile_34.rate", 0.0, math.inf, False),
    ("open_loop.throttle", 0.0, THROTTLE_FULL, False), ("open_loop.brake_torque", 0.0, math.inf, False),
    ("closed_loop.shift_time", 0.0, math.inf, True), ("closed_loop.phi", 0.0, math.inf, True),
    ("closed_loop.sample_time", 0.0, math.inf, False),
    ("closed_loop.mu_adaptation", 0.0, 1.0, False), ("closed_loop.p_LU", 0.0, 1e8, False),
    ("closed_loop.pickup_teeth", 1, 100000, False), ("closed_loop.pickup_resolution", 0.0, 1.0, True),
    ("closed_loop.pickup_jitter", 0.0, 1.0, False), ("closed_loop.pickup_seed", 0, 2**31 - 1, False),
    ("closed_loop.observer_pole", 0.0, math.inf, True),
    ("closed_loop.handover_overshoot", 0.0, 1.0, False),
    ("closed_loop.retard_margin", 0.0, 1.0, False),
    ("closed_loop.min_torque_phase", 0.0, math.inf, False),
    ("closed_loop.max_shift_time", 0.0, math.inf, True),
    ("shift_map.", 0.0, math.inf, False),
    ("valves.rate", 0.0, math.inf, True), ("valves.resolution", 0.0, math.inf, False),
]
THROTTLE_MODELS = ("cho_hedrick", "crossley_cook")
ACTUATORS = ("ideal", "realizable")
TRAJECTORIES = ("thesis", "engine_limited")
#: the string parameters and the values each may take
CHOICES = {"engine.throttle_model": THROTTLE_MODELS, "engine.actuator": ACTUATORS,
           "closed_loop.trajectory": TRAJECTORIES}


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
    read from this module's source: the comment on a field's line, else the
    ``#:`` lines above the run of consecutive fields it belongs to."""
    import ast
    import io
    import re
    import tokenize

    with open(__file__, encoding="utf-8") as f:
        src = f.read()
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
    if problems:
        raise ValueError("parameters out of range: " + "; ".join(problems))
    return p
