"""SIGINT and SIGTERM as a clean stop of a run.

Inside :func:`stop_on_signals` the first SIGINT or SIGTERM only records the
signal; the run notices it at its next check (:func:`check`, called from
the runs' progress callbacks, at least once per simulated second) and
raises :class:`Interrupted`, so the run ends between two steps: every FMU
is left in a state it can be freed in, the result's sidecar says
``interrupted`` and no FMU reports a Python error for a signal that was
meant for the run.  A second signal of either kind stops at once
(KeyboardInterrupt), for a run that does not reach a check.
"""
from __future__ import annotations

import contextlib
import signal

_requested: list[int] = []


class Interrupted(Exception):
    """The run was asked to stop by a signal; ``exit_code`` is 128 + its number."""

    def __init__(self, signum: int):
        self.signum = signum
        self.exit_code = 128 + signum
        super().__init__(f"interrupted by {signal.Signals(signum).name}")


def check():
    """Raise Interrupted when a signal asked the run to stop."""
    if _requested:
        raise Interrupted(_requested[0])


def _handler(signum, frame):
    if _requested:
        raise KeyboardInterrupt
    _requested.append(signum)


@contextlib.contextmanager
def stop_on_signals():
    """SIGINT and SIGTERM recorded for :func:`check` while inside (the
    previous handlers restored on leaving)."""
    old = {s: signal.signal(s, _handler) for s in (signal.SIGINT, signal.SIGTERM)}
    _requested.clear()
    try:
        yield
    finally:
        for s, h in old.items():
            signal.signal(s, h)
        _requested.clear()
