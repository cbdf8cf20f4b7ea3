"""PNG figures of what the thesis plots (its figures are missing from the
text; these show our runs with the same quantities and units)."""
from __future__ import annotations

import pathlib

from .analysis import Run, jerk
from .params import RPM


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _fig(plt, title, ylabel, xlabel="time (s)"):
    fig, ax = plt.subplots(figsize=(8, 4.5))
    ax.set_title(title)
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.grid(True, alpha=0.4)
    return fig, ax


def _save(fig, path):
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    import matplotlib.pyplot as plt

    plt.close(fig)
    return path


#: Figures 3.2-3.6, the 1-4 run: (file, title, y label, [(label, column, scale)])
RUN_FIGURES = [
    ("fig_3_2_speeds.png", "Figure 3.2: engine and turbine speed", "speed (rpm)",
     [("engine (pump)", "transmission.engine_speed", 1 / RPM),
      ("turbine", "transmission.turbine_speed", 1 / RPM)]),
    ("fig_3_3_engine_pump_torque.png", "Figure 3.3: engine and pump torque", "torque (N.m)",
     [("engine", "engine.engine_torque", 1.0), ("pump", "transmission.pump_torque", 1.0)]),
    ("fig_3_4_pump_turbine_torque.png", "Figure 3.4: pump and turbine torque", "torque (N.m)",
     [("pump", "transmission.pump_torque", 1.0), ("turbine", "transmission.turbine_torque", 1.0)]),
    ("fig_3_5_shaft_torque.png", "Figure 3.5: output shaft torque", "T_S (N.m)",
     [("T_S", "transmission.shaft_torque", 1.0)]),
    ("fig_3_6_vehicle_acceleration.png", "Figure 3.6: vehicle acceleration",
     "acceleration (m/s^2)", [("a", "driveline.vehicle_acceleration", 1.0)]),
]
#: Figures 3.1.1-3.1.8, the 1-2 shift: (number, title, y label, series, file stem)
SHIFT_FIGURES = [
    (1, "engine and turbine speed", "speed (rpm)",
     [("engine", "transmission.engine_speed", 1 / RPM),
      ("turbine", "transmission.turbine_speed", 1 / RPM)], "speeds"),
    (2, "engine and pump torque", "torque (N.m)",
     [("engine", "engine.engine_torque", 1.0), ("pump", "transmission.pump_torque", 1.0),
      ("turbine", "transmission.turbine_torque", 1.0)], "torques"),
    (3, "clutch torques", "torque (N.m)",
     [("T_C1 (input, off-going)", "transmission.T_C1", 1.0),
      ("T_C2 (second, on-coming)", "transmission.T_C2", 1.0)], "clutch_torques"),
    (4, "output shaft torque", "T_S (N.m)", [("T_S", "transmission.shaft_torque", 1.0)],
     "shaft_torque"),
    (5, "vehicle acceleration", "acceleration (m/s^2)",
     [("a", "driveline.vehicle_acceleration", 1.0)], "acceleration"),
    (6, "turbine speed and w_RR = 1.57 w_CR", "speed (rad/s)",
     [("w_T", "transmission.turbine_speed", 1.0), ("w_RR", "transmission.w_RR", 1.0)],
     "slip_c2"),
    (7, "shaft torque rate", "dT_S/dt (N.m/s)",
     [("dT_S/dt", "transmission.shaft_torque_rate", 1.0)], "shaft_torque_rate"),
    (8, "shaft torque", "T_S (N.m)", [("T_S", "transmission.shaft_torque", 1.0)],
     "shaft_torque_b"),
]


def open_loop_figures(run: Run, shifts: list[dict], out_dir) -> list[pathlib.Path]:
    """Figures 3.2-3.6 (the 1-4 run) and 3.1.1-3.1.8 (the 1-2 shift), from
    RUN_FIGURES and SHIFT_FIGURES, and the 1-2 shift's jerk."""
    plt = _plt()
    out = pathlib.Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    t = run.t
    files = []

    def marks(ax, window=None):
        """The shifts' command (dotted) and end (dashed) lines, each kind
        named once in the legend."""
        named = set()
        for s in shifts:
            for key, style, label in (("command_time", ":", "shift command"),
                                      ("end_time", "--", "shift end")):
                x = s[key]
                if window is None or window[0] <= x <= window[1]:
                    ax.axvline(x, color="grey", ls=style, lw=0.8,
                               label=None if label in named else label)
                    named.add(label)

    def figure(path, title, ylabel, series, m=slice(None), window=None):
        fig, ax = _fig(plt, title, ylabel)
        for label, y in series:
            ax.plot(t[m], y[m], label=label)
        marks(ax, window)
        ax.legend(fontsize="small")
        files.append(_save(fig, path))

    def columns(series):
        return [(label, run[col] * scale if scale != 1.0 else run[col])
                for label, col, scale in series]

    for name, title, ylabel, series in RUN_FIGURES:
        figure(out / name, title, ylabel, columns(series))
    if not shifts:
        return files
    s = shifts[0]
    w = (s["command_time"] - 0.2, s["end_time"] + 1.0)
    m = (t >= w[0]) & (t <= w[1])
    for num, title, ylabel, series, stem in SHIFT_FIGURES:
        figure(out / f"fig_3_1_{num}_{stem}.png", f"Figure 3.1.{num}: {title} (1-2 shift)",
               ylabel, columns(series), m, w)
    figure(out / "fig_1_2_jerk.png", "1-2 shift: vehicle jerk", "jerk (m/s^3)",
           [("jerk", jerk(run))], m, w)
    return files


def closed_loop_figures(cl: Run, ol: Run, ol_shift: dict, out_dir,
                        cl_cosim: Run | None = None) -> list[pathlib.Path]:
    """Figures 4.2.1-4.2.6 and the open- versus closed-loop comparison."""
    plt = _plt()
    out = pathlib.Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    files = []
    t = cl.t

    def fig(name, title, ylabel, series):
        f, ax = _fig(plt, title, ylabel)
        for label, tt, y in series:
            ax.plot(tt, y, label=label)
        ax.legend(fontsize="small")
        files.append(_save(f, out / name))

    co = [] if cl_cosim is None else [cl_cosim]
    fig("fig_4_2_1_turbine_speed.png", "Figure 4.2.1: turbine speed, closed loop", "w_T (rad/s)",
        [("reference", t, cl["transmission.turbine_speed"])]
        + [("co-simulation", c.t, c["transmission.turbine_speed"]) for c in co])
    fig("fig_4_2_2_shaft_torque.png", "Figure 4.2.2: output shaft torque, closed loop",
        "T_S (N.m)", [("T_S", t, cl["transmission.shaft_torque"]),
                      ("T_SD (desired)", t, cl["controller.T_SD"])]
        + [("T_S co-simulation", c.t, c["transmission.shaft_torque"]) for c in co])
    fig("fig_4_2_3_eps1.png", "Figure 4.2.3: shaft torque error eps1", "eps1 (N.m)",
        [("reference", t, cl["controller.eps1"])]
        + [("co-simulation", c.t, c["controller.eps1"]) for c in co])
    fig("fig_4_2_4_eps2.png", "Figure 4.2.4: turbine speed error eps2", "eps2 (rad/s)",
        [("reference", t, cl["controller.eps2"])]
        + [("co-simulation", c.t, c["controller.eps2"]) for c in co])
    fig("fig_4_2_5_engine_torque.png", "Figure 4.2.5: engine torque (control input)",
        "T_eng (N.m)", [("reference", t, cl["controller.torque_request"])]
        + [("co-simulation", c.t, c["controller.torque_request"]) for c in co])
    fig("fig_4_2_6_clutch_torque.png", "Figure 4.2.6: second clutch torque (control input)",
        "T_C2 (N.m)", [("reference", t, cl["transmission.T_C2"])]
        + [("co-simulation", c.t, c["transmission.T_C2"]) for c in co])
    # open versus closed loop, aligned at the 1-2 command
    ot = ol.t - ol_shift["command_time"]
    m = (ot >= -0.1) & (ot <= 1.5)
    ct = t - t[0]
    for name, title, ylabel, col, f_ol in (
            ("fig_compare_shaft_torque.png", "1-2 shift: output shaft torque", "T_S (N.m)",
             "transmission.shaft_torque", None),
            ("fig_compare_acceleration.png", "1-2 shift: vehicle acceleration", "a (m/s^2)",
             "driveline.vehicle_acceleration", None)):
        fig(name, title + " (time from the shift command)", ylabel,
            [("open loop", ot[m], ol[col][m]), ("closed loop", ct, cl[col])])
    fig("fig_compare_jerk.png", "1-2 shift: vehicle jerk (time from the shift command)",
        "jerk (m/s^3)", [("open loop", ot[m], jerk(ol)[m]), ("closed loop", ct, jerk(cl))])
    return files


def realizable_figures(results: dict, throttle: float, out_dir) -> list[pathlib.Path]:
    """The 1-2 shift at ``throttle`` (:func:`hm440.realizable.runs`),
    open loop and the closed-loop variants aligned at the 1-2 command: shaft
    torque, engine torque with the engine's limits, C2 slip."""
    from .realizable import VARIANTS

    plt = _plt()
    out = pathlib.Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    ol, s12 = results["open"]
    t0 = s12["command_time"]
    runs = [("open loop", ol)] + [(label, results[label][0]) for label, _ in VARIANTS]
    tag = f"{throttle:.0f}deg"
    files = []
    for col, name, ylabel in (("transmission.shaft_torque", "shaft_torque", "T_S (N.m)"),
                              ("transmission.slip_C2", "slip_C2", "C2 slip (rad/s)"),
                              ("engine.engine_torque", "engine_torque", "engine torque (N.m)")):
        f, ax = _fig(plt, f"1-2 shift at {throttle:.0f} deg: {ylabel}", ylabel,
                     "time since the 1-2 command (s)")
        for label, run in runs:
            m = (run.t >= t0 - 0.1) & (run.t <= t0 + 2.0)
            ax.plot(run.t[m] - t0, run[col][m], label=label)
        if col == "engine.engine_torque":
            run = results[VARIANTS[1][0]][0]
            m = (run.t >= t0) & (run.t <= t0 + 2.0)
            for lim in ("torque_max", "torque_min"):
                ax.plot(run.t[m] - t0, run[f"engine.{lim}"][m], "k--", lw=0.8,
                        label=f"engine's {lim} (engine-limited run)")
        ax.legend(fontsize=7)
        files.append(_save(f, out / f"fig_realizable_12_{tag}_{name}.png"))
    return files


def upshift_figures(ol: Run, cl: Run, out_dir, tag: str) -> list[pathlib.Path]:
    """Open loop against every upshift closed loop over the drive:
    shaft torque, turbine speed, engine torque (with the engine's limits)."""
    plt = _plt()
    out = pathlib.Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    files = []
    for col, name, ylabel, scale in (
            ("transmission.shaft_torque", "shaft_torque", "T_S (N.m)", 1.0),
            ("transmission.turbine_speed", "turbine_speed", "w_T (rpm)", 1.0 / RPM),
            ("engine.engine_torque", "engine_torque", "engine torque (N.m)", 1.0)):
        f, ax = _fig(plt, f"Upshifts, {tag.replace('_', '-')}: {ylabel}", ylabel)
        ax.plot(ol.t, ol[col] * scale, label="open loop", lw=0.8)
        ax.plot(cl.t, cl[col] * scale, label="closed loop (engine-limited)", lw=0.8)
        if col == "engine.engine_torque":
            ax.plot(cl.t, cl["engine.torque_max"], "k--", lw=0.6, label="engine's torque_max")
            ax.plot(cl.t, cl["engine.torque_min"], "k:", lw=0.6, label="engine's torque_min")
        ax.legend(fontsize=7)
        files.append(_save(f, out / f"fig_upshifts_{tag}_{name}.png"))
    return files
