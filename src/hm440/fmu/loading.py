"""Finding and loading a Python FMU's own parts: its resources folder, its
GUID and its slave class (for :mod:`.bridge`)."""
from __future__ import annotations

import importlib.util
import os
import sys
import urllib.parse
import urllib.request
import xml.etree.ElementTree as ET

ERROR = 3


class Refused(Exception):
    """A refused call: the message and its fmi2Status."""

    def __init__(self, msg, status=ERROR):
        super().__init__(msg)
        self.status = status


def resources_path(uri: str, fallback: str) -> str:
    """The folder of an fmuResourceLocation URI (file:///..., file:/...,
    file://localhost/...); the binary's own ../../resources when the URI is
    empty or names no folder."""
    if uri:
        parsed = urllib.parse.urlparse(uri)
        if parsed.scheme == "file" and parsed.netloc in ("", "localhost"):
            path = urllib.request.url2pathname(parsed.path)
            if os.path.isdir(path):
                return path
    return fallback


def guid_of(resources: str):
    md = os.path.join(os.path.dirname(os.path.abspath(resources)), "modelDescription.xml")
    try:
        return ET.parse(md).getroot().get("guid")
    except (OSError, ET.ParseError):
        return None


_CLASSES = {}


def slave_class(resources: str, model: str):
    """The FMU's slave class, from resources/<model>.py loaded under a name
    unique to this runtime (two builds of one FMU in a process never share
    a module)."""
    path = os.path.join(resources, model + ".py")
    key = (os.path.realpath(path), __name__)
    if key not in _CLASSES:
        if resources not in sys.path:
            sys.path.insert(0, resources)
        name = __name__.split(".")[0] + "_wrapper_" + model
        spec = importlib.util.spec_from_file_location(name, path)
        if spec is None:
            raise Refused(f"cannot load {path}")
        mod = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(mod)
        _CLASSES[key] = getattr(mod, model)
    return _CLASSES[key]
