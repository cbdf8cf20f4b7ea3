"""Temporary folders of a run (extracted SSP packages and FMUs).

Each is named ``hm440-<kind>-<pid>-…`` in the system's temporary folder and
removed when its owner closes, on every exit path Python controls (normal
end, an error, SIGINT, SIGTERM).  A folder left by a process that was
killed (SIGKILL, a crash) is removed by the next run (each SSP read,
:class:`hm440.cosim.master.System`, calls :func:`remove_orphans`): its
process id no longer exists.
"""
from __future__ import annotations

import os
import pathlib
import re
import shutil
import tempfile

_NAME = re.compile(r"^hm440-[a-z]+-(\d+)-")


def pid_alive(pid: int) -> bool:
    """Whether process ``pid`` exists (another user's counts)."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # another user's
        return True
    return True


def remove_orphans(root=None) -> list[pathlib.Path]:
    """Remove the hm440 temporary folders whose process is gone; the removed ones."""
    root = pathlib.Path(root or tempfile.gettempdir())
    gone = []
    try:
        entries = list(root.iterdir())
    except OSError:
        return gone
    for p in entries:
        m = _NAME.match(p.name)
        if m and p.is_dir() and int(m.group(1)) != os.getpid() and not pid_alive(int(m.group(1))):
            shutil.rmtree(p, ignore_errors=True)
            gone.append(p)
    return gone


def make(kind: str) -> str:
    """A new temporary folder for ``kind`` ("ssp", "fmu") of this process."""
    return tempfile.mkdtemp(prefix=f"hm440-{kind}-{os.getpid()}-")
