"""The engine's parameters (the mean-value model of the thesis's section 2.1
and ours: idle, start, actuators); part of :mod:`hm440.params`.  Standard
library only: the FMUs carry a copy."""
from __future__ import annotations

import math
from dataclasses import dataclass

from .units import RPM, THROTTLE_FULL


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
    by ``tools/engine_calibration.py``.  The peak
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
    #    never leaves 650-6000 rpm): see docs/modelling.md, "Engine" --------------
    #: the regression's air-free part (friction and pumping, -37 N.m at
    #: 800 rpm) is scaled by tanh(N / drag_speed): it opposes rotation and
    #: vanishes at standstill, smoothly (no chattering at zero), rad/s
    drag_speed: float = 5.0
    #: combustion needs a turning engine: its torque is scaled by a smoothstep
    #: from 0 at standstill to 1 at fire_speed (143 rpm, cranking speed), rad/s
    fire_speed: float = 15.0
    #: the rev limiter, a fuel cut-off (ours): combustion and fuel fade
    #: linearly from rev_limit to nothing at rev_cut (a hard cut at rev_limit
    #: when rev_cut is not above it); the chapter-3 run peaks at 3930 rpm,
    #: rad/s
    rev_limit: float = 6200.0 * RPM
    rev_cut: float = 6500.0 * RPM
    #: the deceleration fuel cut-off (ours): with the throttle closed (at or
    #: below idle_throttle) the fuel fades linearly from fuel_resume_speed to
    #: nothing at fuel_cut_speed, and comes back the same way as the engine
    #: slows (a fade in speed, no state: nothing to chatter), rad/s
    fuel_resume_speed: float = 1200.0 * RPM
    fuel_cut_speed: float = 1600.0 * RPM
    #: the closed throttle's minimum air (ours): the plate and its bore leak,
    #: a minimum effective area; the throttle passes at least this at choked
    #: flow (the characteristic passes it from 8.1 deg: the thesis's runs, 12 and 70 deg,
    #: do not see it), kg/s
    throttle_leak_flow: float = 0.002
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
    idle_kp: float = 0.02  #: valve opening per rad/s of speed error
    idle_ki: float = 0.04  #: valve opening per rad/s per s
    #: the throttle follower (ours; GM's name for it): with the throttle closed
    #: the ECU holds the bypass open at least idle_decel_opening from
    #: idle_decel_speed, linearly less down to none at idle_speed, so that a
    #: closed throttle at speed leaves the manifold at tens of kPa (decel
    #: vacuum of 23-27 inHg, 10-23 kPa absolute) and the return to idle does
    #: not stall; rad/s
    idle_decel_opening: float = 0.7
    idle_decel_speed: float = 3000.0 * RPM
    #: the idle spark reserve (ours; the fast torque path ECUs pair with the
    #: slow idle air): with the throttle closed the spark fired is the input
    #: spark retarded by idle_spark_retard at the idle speed, advanced by
    #: idle_spark_gain per rad/s below it (at most idle_spark_retard beyond
    #: the input spark, short of the regression's best spark at idle, 33 deg)
    #: and retarded above it (at most twice idle_spark_retard under the input
    #: spark; all of it fading with the deceleration fuel cut-off: no fuel,
    #: no firing): a load the air path takes a few tenths of a second to
    #: meet is met at the next firing; deg, and deg per rad/s
    idle_spark_retard: float = 10.0
    idle_spark_gain: float = 12.0
    #: starter motor (the Engine FMU's ``start`` input): torque falling
    #: linearly to zero at starter_speed, N.m and rad/s
    starter_torque: float = 80.0
    starter_speed: float = 300.0 * RPM
