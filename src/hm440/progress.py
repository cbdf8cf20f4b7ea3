"""Progress of a long run, on stderr.

On a terminal: a tqdm bar.  Off a terminal (a log file, a CI job, a pipe): a
short line at every tenth of the run and at least every ``interval`` seconds
(30 s), so a long run is never silent::

    hm440 simulate: 40 % (12 of 30 s simulated, 9 s elapsed)

``quiet``: nothing at all.
"""
from __future__ import annotations

import sys
import time


class Progress:
    """``to(done)`` as the run goes (``done`` of ``total`` ``unit``; total
    None when not known beforehand), ``close()`` at its end."""

    def __init__(self, label: str, total, unit: str, quiet: bool = False, stream=None,
                 interval: float = 30.0, clock=time.monotonic, tty=None):
        self.label, self.total, self.unit = label, total, unit
        self.stream = stream if stream is not None else sys.stderr
        self.interval, self.clock = interval, clock
        self.quiet = quiet
        self.bar = None
        self.done = 0
        is_tty = tty if tty is not None else getattr(self.stream, "isatty", lambda: False)()
        if not quiet and is_tty:
            from tqdm import tqdm

            self.bar = tqdm(total=total, unit=unit, file=self.stream, mininterval=0.5)
        self.t0 = self.last = clock()
        self.next_tenth = 1  # the next tenth of the run that prints a line

    def to(self, done) -> None:
        if self.quiet:
            return
        if self.bar is not None:
            self.bar.update(max(done - self.bar.n, 0))
            return
        self.done = done
        now = self.clock()
        tenth = int(10 * done / self.total) if self.total else 0
        if (self.total and tenth >= self.next_tenth and done < self.total) \
                or now - self.last >= self.interval:
            self._line(now)
            self.next_tenth = max(tenth + 1, self.next_tenth)

    def _line(self, now) -> None:
        elapsed = now - self.t0
        if self.total:
            head = f"{100 * self.done / self.total:.0f} % ({self.done:g} of {self.total:g} " \
                   f"{self.unit}"
        else:
            head = f"({self.done:g} {self.unit}"
        print(f"{self.label}: {head}, {elapsed:.0f} s elapsed)", file=self.stream, flush=True)
        self.last = now

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()
            self.bar = None
