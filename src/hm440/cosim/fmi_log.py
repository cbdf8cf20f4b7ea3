"""The fmi2CallbackFunctions the master gives every FMU: one for the process,
whose logger keeps each instance's last warnings and errors (a failed call
then says why, with logging on or off) and echoes the instances asked for."""
from __future__ import annotations

_LABELS = ["OK", "WARNING", "DISCARD", "ERROR", "FATAL", "PENDING"]
#: instance name -> its last warnings and errors; instance names echoed
MESSAGES: dict = {}
ECHO: set = set()


def _logger(component, instance, status, category, message):
    name = instance.decode("utf-8", "replace") if instance else "?"
    # (the message is a printf format without arguments: "%%" is a percent sign)
    text = message.decode("utf-8", "replace").replace("%%", "%") if message else ""
    label = _LABELS[status] if 0 <= status < len(_LABELS) else str(status)
    if status >= 1:
        msgs = MESSAGES.setdefault(name, [])
        msgs.append(f"[{label}] {text}")
        del msgs[:-20]
    if name in ECHO:
        print(f"[{label}] {name}: {text}")


def _make_callbacks():
    """One fmi2CallbackFunctions for the process, alive as long as it is (an
    FMU may keep the pointer): its logger keeps each instance's warnings and
    errors, so that a failed step says why with logging on or off.  No
    fmpy logger proxy: it keeps one global logger pointer, which a second
    struct would overwrite (and pythonfmu's messages are plain strings)."""
    from fmpy import calloc, free
    from fmpy.fmi2 import (fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE,
                           fmi2CallbackFunctions, fmi2CallbackLoggerTYPE)

    cb = fmi2CallbackFunctions()
    cb.logger = fmi2CallbackLoggerTYPE(_logger)
    cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
    cb.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
    return cb


_CALLBACKS = None


def callbacks():
    global _CALLBACKS
    if _CALLBACKS is None:
        _CALLBACKS = _make_callbacks()
    return _CALLBACKS
