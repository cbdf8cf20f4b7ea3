"""The report's text: every paragraph and table frame of report.md, filled
in by :mod:`hm440.report`."""

TEMPLATES = {
    "header": (
        "# HM440 reproduction report\n\n**{verdict}**\n\n{glance}"
        "hm440 {version}; generated in {seconds:.0f} s{shortened}.  Thesis: *Modelling and "
        "Control of an Automatic Transmission* (Hydramatic 440).  Rows marked **no** miss the "
        "thesis value by more than the test tolerance; the reason follows the table.\n\n"),
    "fmus": "## FMUs and SSP (`fmus/`, `HM440.ssp`)\n\n{table}",
    "core": "\n## Physics core (chapter 2, section 3.1, section 4.1 coefficients)\n\n{table}",
    "open_loop": (
        "\n## Open-loop 1-4 upshifts (chapter 3), reference run\n\n"
        "Scenario: rest, 800 rpm, C1+B12, 12 deg for 3 s then 70 deg, upshifts at 32.3, "
        "52.8, 70.5 mph; h = 1 ms; {n_rows} rows in `open_loop_reference.csv`.\n\n"
        "{claims}"
        "\n### Shift metrics (metrics.json)\n\n"
        "| shift | command (s) | torque phase end (s) | end (s) | E (kJ) | v at command (mph) |"
        " w_T at end (rpm) | T_S at end (N.m) | T_S peak (N.m) |\n"
        "|---|---:|---:|---:|---:|---:|---:|---:|---:|\n"
        "{shifts}"
        "\n### Co-simulation (four FMUs, `SystemStructure.ssd`, our master) against the "
        "reference\n\n{cosim}"),
    "shift_row": (
        "| {shift} | {command_time:.3f} | {torque_phase_end_time:.3f} | {end_time:.3f} | "
        "{E_kJ:.2f} | {vehicle_speed_mph_at_command:.2f} | {turbine_speed_rpm_at_end:.0f} | "
        "{shaft_torque_at_end_Nm:.0f} | {shaft_torque_peak_Nm:.0f} |\n"),
    "rms": "\nRMS T_S difference over the run: {rms:.2f} N.m, {pct:.3f} % of its {peak:.0f} N.m "
           "peak.\n",
    "masters": "\n### The same SSPs in other masters and at 2 ms\n\n{table}",
    "closed_loop": (
        "\n## Closed-loop 1-2 shift (chapter 4)\n\n"
        "Start from Table 4.2.1 (w_CR, T_S, dT_S honoured; w_V and w_T derived), converter "
        "locked.  Reference: the control law evaluated continuously, lambda = eta = 0 as in "
        "the thesis.  Co-simulation: `ClosedLoop12.ssd`, the Controller FMU sampled at 1 ms "
        "with robustness terms (docs/modelling.md).\n\n"
        "{claims}"
        "\nLargest tracking errors: reference |eps1| {r_eps1:.3f} N.m ({r_eps1_pct:.3f} % of "
        "T_S), |eps2| {r_eps2:.4f} rad/s; co-simulation {c_eps1:.3f} N.m ({c_eps1_pct:.3f} %), "
        "{c_eps2:.4f} rad/s (the tests' limits: |eps1| 0.25 % of T_S for both, |eps2| 0.01 "
        "rad/s for the reference and 0.05 rad/s sampled).\n\n"
        "### Open versus closed loop\n\n{comparison}"),
    "comparison": (
        "| | open loop (reference) | closed loop (reference) | closed loop (co-simulation) |\n"
        "|---|---:|---:|---:|\n"
        "| shift time, command to end (s) | {ol_time:.3f} | {cl_time:.3f} | {cs_time:.3f} |\n"
        "| C2 clutch energy over the shift (kJ) | {ol_E:.2f} | {cl_E:.2f} | {cs_E:.2f} |\n"
        "| T_S peak-to-peak, 0.5 s after the end (N.m) | {ol_ptp:.0f} | {cl_ptp:.1f} | "
        "{cs_ptp:.1f} |\n"
        "| largest T_S in the shift and 1 s after (N.m) | {ol_peak:.0f} | {cl_peak:.0f} | "
        "{cs_peak:.0f} |\n"
        "| largest jerk magnitude (m/s^3) | {ol_jerk:.1f} | {cl_jerk:.1f} | {cs_jerk:.1f} |\n"),
    "figures": "\n## Figures\n\n{items}\n",
    "realizable": (
        "\n## The 1-2 shift this engine can make\n\n"
        "The thesis's closed loop raises the engine torque in the torque phase beyond what "
        "the engine's air path gives (its ideal actuator delivers any request).  The "
        "engine-limited trajectory (closed_loop.trajectory = engine_limited, with "
        "engine.actuator = realizable) plans within the engine's torque_min/torque_max "
        "(thesis 4.4): the engine at its air-path torque in the torque phase while C2 "
        "shapes T_S (it falls to the 2nd-gear level: the dip no engine torque can fill), "
        "spark retard alone pulling the engine down in an inertia phase as long as that "
        "needs, T_S ending at the engine's 2nd-gear torque with its slope.  Each run "
        "starts from the open-loop run's own state at its 1-2 command (the converter "
        "locked there, as section 4.1 assumes); all sampled at 1 ms; C2 energy from the "
        "command to C2's lock; the engine's limit is its air-path torque at the peak.\n"
        "{items}"),
    "upshifts": (
        "\n## Every upshift closed loop\n\n"
        "The engine-limited sliding-mode controller for each upshift (control/upshift.py: "
        "torque phase with the engine at its air-path torque and the on-coming element shaping "
        "T_S until the off-going one's reaction is zero, the 1-2 band then vented; inertia phase "
        "with engine retard and on-coming torque together; coefficients from the solver for "
        "each shift's locked sets), the realizable engine, the shift map of params.ShiftMap "
        "(ours but the 70-deg points), the converter locked before the first shift by slip "
        "control (its lock-up a row of its own: energy the lock-up clutch's); "
        "the damped vehicle (profile `damped`, open and closed loop alike; the controllers "
        "track the shaft spring's torque there); monolithic, sampled at 1 ms.  Flare: the turbine's most above its synchronous speed "
        "of the gear being left (limit {flare:.0f} rpm); tie-up: the off-going element's most "
        "torque against its reaction's sign at the command while it holds (limit {tie:.0f} "
        "N.m).  Energy: the on-coming element's, command to lock; jerk: to 0.5 s after the "
        "lock; T_S peak-to-peak: 0.5 s after the lock; T_S ringing: peak-to-peak about its "
        "quadratic trend over 1 s after the lock (to the next command at most), the drift "
        "with speed removed.  In the tip-out drive the lock-up closes within a few ms of its "
        "command, on a slip the tip-out has already nearly closed: the jerk and ringing in its "
        "row are the surge the tip-out itself excites in the driveline, under way "
        "before the command.  After the tip-out the closed loop "
        "starts the 1-2 shift once the surge the tip-out excites has settled (converter locked, "
        "|dT_S/dt| below shift_map.settle_rate for settle_time: about 2 s at 20 deg, where spark "
        "retard has 27 N.m of authority); the open loop shifts at once.\n{tables}"),
    "upshift_table": (
        "\n### {name}\n\n"
        "| shift | command open / closed (s) | time open / closed (s) | energy open / closed (kJ) | peak jerk open / closed "
        "(m/s^3) | T_S ptp after open / closed (N.m) | T_S ringing open / closed (N.m) | flare "
        "open / closed (rpm) | tie-up open / closed (N.m) |\n|---|---|---|---|---|---|---|---|---|\n"
        "{rows}"),
    "upshift_row": (
        "| {shift} | {o_command_s:.3f} / {c_command_s:.3f} | {o_shift_time_s:.3f} / "
        "{c_shift_time_s:.3f} | {o_oncoming_energy_kJ:.2f} / "
        "{c_oncoming_energy_kJ:.2f} | {o_peak_jerk_m_s3:.1f} / {c_peak_jerk_m_s3:.1f} | "
        "{o_T_S_peak_to_peak_after_Nm:.0f} / {c_T_S_peak_to_peak_after_Nm:.1f} | "
        "{o_T_S_ringing_Nm:.0f} / {c_T_S_ringing_Nm:.2f} | "
        "{o_flare_rpm:.1f} / {c_flare_rpm:.1f} | {o_tie_up_Nm:.1f} / {c_tie_up_Nm:.1f} |\n"),
    "lockup_row": (
        "| lock-up (converter) | - / {command_s:.3f} | - / {shift_time_s:.3f} | - / "
        "{oncoming_energy_kJ:.2f} | - / {peak_jerk_m_s3:.1f} | - | - / {T_S_ringing_Nm:.2f} | - | - |\n"),
    "realizable_throttle": (
        "\n### {throttle:.0f} deg\n\n"
        "Start t0 = {t0:.3f} s: w_T = {w_T:.1f} rad/s, T_S = {T_S:.1f} N.m (the open loop's "
        "pump at {w_P:.1f} rad/s, its converter slipping).\n\n{table}"),
    "studies": ("\n## Studies (small versions of `studies/*.toml`, `hm440 reproduce --studies`)\n\n"
                "{items}"),
    "study": "### `{name}` ({cases} cases, {failed} failed; `studies/{name}/`)\n\n{table}\n",
}
