"""A Python FMU's serialized state: a magic line, the FMU's GUID, a checksum
(SHA-256, 32 hex digits) and the state as JSON."""
from __future__ import annotations

import hashlib
import json

MAGIC = b"HM440-FMUSTATE-1\n"


def pack(guid: str, snap: dict) -> bytes:
    body = json.dumps(snap, sort_keys=True).encode()
    digest = hashlib.sha256(body).hexdigest()[:32].encode()
    return MAGIC + guid.encode() + b"\n" + digest + b"\n" + body


def unpack(guid: str, blob: bytes) -> dict:
    """The state of ``blob``; ValueError saying why it is not one of this
    FMU (``guid``)."""
    parts = blob.split(b"\n", 3)
    if len(parts) != 4 or parts[0] + b"\n" != MAGIC:
        raise ValueError(f"not a serialized HM440 FMU state ({len(blob)} bytes)")
    _, their, digest, body = parts
    if their.decode("utf-8", "replace") != guid:
        raise ValueError("the state is of another FMU or build (GUID "
                         f"{their.decode('utf-8', 'replace')}, this FMU {guid})")
    if hashlib.sha256(body).hexdigest()[:32].encode() != digest:
        raise ValueError("the state is corrupted (checksum mismatch)")
    try:
        snap = json.loads(body)
    except ValueError as e:
        raise ValueError(f"unreadable state ({e})") from None
    if not isinstance(snap, dict) or "slave" not in snap:
        raise ValueError("unreadable state (no slave part)")
    return snap
