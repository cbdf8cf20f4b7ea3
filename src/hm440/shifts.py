"""Every shift of a run, found from what any result has: the gear the
transmission is in (``transmission.gear``: 0 while no gear is locked), and
where the run has it the controller's shift phase (0 none, 1 torque phase,
2 inertia phase) for the command time.

A shift is a change between two different gears (a launch's brief slip out
of 1st and back is none); up or down; its on-coming and off-going elements
from the gears' locked sets (Table 2.2.1): the one each gear has that the
other has not (a single shift, 2-4 and 4-2; none for 1-3 and 3-1).  The command is the last start of a shift phase before
the new gear locks (the first row, when the run starts inside a shift: the
closed loop of chapter 4), else the moment the old gear was left.
"""
from __future__ import annotations

import numpy as np

from .physics.gearbox import swap


def elements(a: int, b: int):
    """(on-coming, off-going) of the shift from gear a to gear b (None, None
    where the two gears do not differ by one element each way: 1-3, 3-1)."""
    return swap(a, b) or (None, None)


def find_shifts(run) -> list[dict]:
    """[{shift "a-b", kind "up"/"down", from_gear, to_gear, oncoming,
    offgoing, i_command, i_gear}]: ``i_command`` the row of the command,
    ``i_gear`` the first row in the new gear."""
    g = np.rint(run["transmission.gear"]).astype(int)
    phase = run["controller.shift_phase"] if "controller.shift_phase" in run.columns else None
    starts = [] if phase is None else \
        [i for i in range(1, len(phase)) if phase[i - 1] == 0 and phase[i] > 0]
    out = []
    last, i_left = (int(g[0]), None) if g[0] != 0 else (None, 0)
    for i in range(1, len(g)):
        if g[i] == g[i - 1]:
            continue
        if g[i] == 0:  # no gear locked: the old one left
            i_left = i
            continue
        if last is not None and g[i] != last:
            before = [s for s in starts if s <= i]
            if before:
                i_cmd = before[-1]
            elif phase is not None and phase[0] > 0:
                i_cmd = 0
            else:
                i_cmd = i_left if i_left is not None else i
            on, off = elements(last, int(g[i]))
            out.append({"shift": f"{last}-{int(g[i])}", "kind": "up" if g[i] > last else "down",
                        "from_gear": last, "to_gear": int(g[i]), "oncoming": on,
                        "offgoing": off, "i_command": i_cmd, "i_gear": i})
        last, i_left = int(g[i]), None
    return out
