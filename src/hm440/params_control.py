"""The controller's parameters: open-loop pressure profiles and driver
(chapter 3), the closed-loop shift (chapter 4) and the shift map; part of
:mod:`hm440.params`.  Standard library only: the FMUs carry a copy."""
from __future__ import annotations

import math
from dataclasses import dataclass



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
    #: and from t_brake until t_release the service brake at the wheels,
    #: brake_torque
    t_brake: float = math.inf  #: s
    t_release: float = math.inf  #: s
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
    #: ours: a downshift's on-coming element without a sprag (the 1-2 band of
    #: 3-2, 4-2 and 3-1): filled, then ramped to line pressure
    profile_down: OncomingProfile = OncomingProfile(p_fill=1.0e5, rate=2.0e6, p_max=1.5e6)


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
    #: the on-coming slip's plan in the inertia phase of the closed-loop
    #: upshifts (control_mode 2; the chapter-4 1-2 controller keeps eq.
    #: 4.2.4): "quintic" (ours: from the slip and its rate at t1 to zero
    #: with zero rate, zero acceleration at both ends) or "cosine" (eq.
    #: 4.2.4: it ends with a slip acceleration, so the engine's retard ends
    #: with a step of the engine's inertia torque, and T_S swings)
    upshift_slip: str = "quintic"
    #: the closed loop is given up when the tracking error eps1 exceeds this
    #: fraction of T_S in magnitude at three decisions in a row (every run
    #: within the controllers' delay margin stays below 1 %): the shift is
    #: then completed open loop, with a warning (1e9: kept on whatever it
    #: sees; ours)
    lost_fraction: float = 0.2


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
    lockup_fraction: float = 0.7
    #: how the lock-up clutch is applied: "slip" (closed on the measured
    #: converter slip, which falls to zero with zero rate over
    #: lockup_slip_time: no lock-up shock) or "ramp" (its pressure ramped to
    #: closed_loop.p_LU over lockup_ramp, open loop)
    lockup_control: str = "slip"
    #: "ramp": the pressure ramped to closed_loop.p_LU over this time, s
    lockup_ramp: float = 0.5
    #: "slip": the converter slip brought to zero over this time, s ...
    lockup_slip_time: float = 1.0
    #: ... its error fed back with this gain, 1/s
    lockup_slip_gain: float = 30.0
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
    #: downshift lines (ours): in gear k the controller shifts down when the
    #: vehicle is slower than speeds_k(k-1) at the throttle now (the same
    #: throttle points, linear between them), to the lowest gear whose line
    #: it is below (4-2 and 3-1 skip shifts): coasting and braking at a closed
    #: throttle, kick-down at a wide open one
    speeds_21: tuple = (7.0, 9.0, 14.0, 22.0, 27.0)  #: mph
    speeds_32: tuple = (14.0, 18.0, 27.0, 42.0, 48.0)  #: mph
    speeds_43: tuple = (22.0, 27.0, 38.0, 58.0, 66.0)  #: mph
    #: the least gap between an upshift line and the downshift line back
    #: (and open_loop.upshift_mph and the 70 deg points), mph: no gear hunts
    hysteresis: float = 4.0
    #: a downshift's off-going elements are vented over this time, s
    down_release: float = 0.1
    #: after a shift ends, no shift the other way for this long, s (a TCU's
    #: shift timer: a driver who floors it after an upshift does not get a
    #: kick-down back at once)
    min_time_in_gear: float = 2.5
    #: the drive cycle's converter clutch (ours, as the 4T60's TCC): applied
    #: by slip control in 3rd and 4th from these speeds, mph ...
    tcc_speeds: tuple = (40.0, 45.0)
    #: ... released below them less this, mph, above tcc_max_throttle, while
    #: the driver brakes and through every shift
    tcc_hysteresis: float = 5.0
    tcc_max_throttle: float = 35.0  #: deg
    #: the power-on downshifts that swap one element (4-3, 3-2, 2-1 and the
    #: skip 4-2, at a throttle above power_on_throttle; 3-1 swaps two and is
    #: always open loop): "open" (the off-going vented over down_release,
    #: the on-coming along open_loop.profile_down) or "closed" (the
    #: off-going's torque shapes the on-coming's slip to zero,
    #: control/downshift.py)
    downshift_control: str = "closed"
    power_on_throttle: float = 10.0  #: deg
    #: "closed": the on-coming slip brought to zero over this time, s ...
    down_slip_time: float = 0.4
    #: ... its error fed back with this gain, 1/s ...
    down_slip_gain: float = 30.0
    #: ... and the on-coming applied once its slip is within this, rad/s
    #: (or the driver lifts below power_on_throttle, or after down_max_time)
    down_sync_slip: float = 2.0
    down_max_time: float = 1.0  #: s

    def problems(self, upshift_mph=None) -> list:
        """What keeps the map from being one with hysteresis: a downshift
        line not at least ``hysteresis`` below its upshift line at some
        throttle point (and below ``upshift_mph``, the open loop's fixed
        points, at the 70 deg point), a line falling with throttle."""
        out = []
        for k, (up, down) in enumerate(((self.speeds_12, self.speeds_21),
                                        (self.speeds_23, self.speeds_32),
                                        (self.speeds_34, self.speeds_43)), start=1):
            n = len(self.throttle)
            if len(up) != n or len(down) != n:
                out.append(f"shift_map: {k}-{k + 1} and {k + 1}-{k} need {n} points")
                continue
            ups = list(up)
            if upshift_mph is not None:
                ups = [min(u, upshift_mph[k - 1]) if th == 70.0 else u
                       for u, th in zip(ups, self.throttle)]
            for th, u, d in zip(self.throttle, ups, down):
                if u - d < self.hysteresis:
                    out.append(f"shift_map.speeds_{k + 1}{k} = {d:g} mph at {th:g} deg: must be "
                               f"at least hysteresis = {self.hysteresis:g} mph below the "
                               f"{k}-{k + 1} upshift ({u:g} mph)")
            if any(b < a for a, b in zip(down, down[1:])):
                out.append(f"shift_map.speeds_{k + 1}{k} must not fall with throttle")
        return out


@dataclass(frozen=True)
class Driver:
    """The longitudinal driver of a speed trace (ours): feed-forward from the
    road load and the inertia, PI on the speed error, throttle or brake."""

    kp: float = 1.0  #: 1/s, proportional gain on the speed error
    ki: float = 0.2  #: 1/s2, integral gain
    #: the rotating parts' inertia as a fraction of the vehicle's mass (the
    #: feed-forward's equivalent mass m (1 + this))
    rotating_mass_factor: float = 0.05
    brake_max: float = 6000.0  #: N.m at the wheels, the most the driver brakes
    #: at a stop (the trace at 0 and the car below stop_speed) the brake holds
    #: the car with brake_hold
    brake_hold: float = 1000.0  #: N.m
    stop_speed: float = 0.5  #: m/s
    #: s, the driver decides this often (its throttle and brake held between)
    sample_time: float = 0.05
