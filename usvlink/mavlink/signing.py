"""MAVLink 2 signing as ArduPilot does it (``libraries/GCS_MAVLink/GCS_Signing.cpp``).

A 32-byte secret per vessel; every frame carries link id, a 48-bit timestamp (10 us units since
2015-01-01) and the first 6 bytes of SHA-256(key, frame, link id, timestamp). A receiver with a
key refuses unsigned or badly signed frames, except RADIO_STATUS and RADIO (ArduPilot's
``accept_unsigned_callback`` list), and, per (link id, sysid, compid) stream, any timestamp not
newer than the last accepted one (a replay); a new stream may start at most one minute behind.

Key files hold the secret as 64 hex digits. MAVProxy derives its key from a passphrase
(SHA-256, ``key_from_passphrase``): a key file written from the same passphrase is the same key.
Files written here are mode 0600.
"""

from __future__ import annotations

import hashlib
import os
import secrets
import time
from pathlib import Path
from typing import Any

from usvlink.errors import EndpointError
from usvlink.mavlink.codec import accept_unsigned

KEY_BYTES = 32
#: The signing epoch, 2015-01-01, as a Unix time; timestamps count 10 us from it.
SIGNING_EPOCH_UNIX_S = 1420070400
TICKS_PER_S = 100_000


def signing_timestamp(unix_s: float | None = None) -> int:
    """Now, in signing ticks (10 us since 2015-01-01)."""
    now = time.time() if unix_s is None else unix_s
    return int(max(now - SIGNING_EPOCH_UNIX_S, 0.0) * TICKS_PER_S)


def key_from_passphrase(passphrase: str) -> bytes:
    """The key MAVProxy's ``signing setup|key PASSPHRASE`` uses: SHA-256 of the passphrase."""
    return hashlib.sha256(passphrase.encode("ascii")).digest()


def write_key(path: Path, key: bytes) -> None:
    """A key file (64 hex digits, mode 0600)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
    with os.fdopen(fd, "w") as fh:
        fh.write(key.hex() + "\n")


def generate_key(path: Path) -> bytes:
    """A new random key written to ``path`` (mode 0600)."""
    key = secrets.token_bytes(KEY_BYTES)
    write_key(path, key)
    return key


def load_key(path: Path) -> bytes:
    """The key in ``path`` (64 hex digits); an ``EndpointError`` naming the file otherwise."""
    try:
        text = path.read_text(encoding="ascii").strip()
        key = bytes.fromhex(text)
    except (OSError, ValueError, UnicodeDecodeError) as exc:
        raise EndpointError(f"{path}: not a signing key (64 hex digits): {exc}") from exc
    if len(key) != KEY_BYTES:
        raise EndpointError(f"{path}: a signing key has {KEY_BYTES} bytes, this one {len(key)}")
    return key


def key_path(key_dir: Path, vessel_id: int) -> Path:
    return key_dir / f"vessel-{vessel_id}.key"


def advance_signing_clock(mav: Any, unix_s: float | None = None) -> None:
    """Bring a packer's signing timestamp up to the clock. pymavlink, like the MAVLink C
    library, only adds one tick per frame, so a link sending 300 frames a second falls a
    minute behind in about a minute, and a receiver that starts afresh (a restarted
    companion) then refuses it as a new stream more than a minute old. ArduPilot moves the
    timestamp up to GPS time (``GCS_MAVLINK::update_signing_timestamp``); senders here call
    this about once a second."""
    if mav.signing.sign_outgoing:
        mav.signing.timestamp = max(mav.signing.timestamp, signing_timestamp(unix_s))


def sign_outgoing(mav: Any, key: bytes, link_id: int) -> None:
    """Make a pymavlink packer sign everything it packs."""
    mav.signing.secret_key = key
    mav.signing.sign_outgoing = True
    mav.signing.link_id = link_id
    mav.signing.timestamp = max(mav.signing.timestamp, signing_timestamp())
    mav.signing.allow_unsigned_callback = accept_unsigned
