"""MAVLink 2 signing for the vehicle: one key, one timestamp, shared by every link's encoder and parser.

Like ArduPilot, the vehicle signs everything it sends and, once a key is set, accepts only frames signed
with that key whose timestamp is newer than the last one seen from the same (link id, system,
component) stream. A new stream is accepted if its timestamp is at most one minute behind ours. The
signature is pymavlink's (first 6 bytes of SHA-256 over key + frame + link id + timestamp), so MAVProxy's
``signing setup PASSPHRASE`` / ``signing key PASSPHRASE`` (key = sha256 of the passphrase) talks to it.
"""

from __future__ import annotations

import hashlib
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from .errors import SitlError

__all__ = ["SIGNING_EPOCH_UNIX_S", "Signer", "key_from_file", "key_from_passphrase"]

#: Unix time of the MAVLink signing epoch, 2015-01-01 00:00:00 UTC [s].
SIGNING_EPOCH_UNIX_S = 1_420_070_400


def key_from_passphrase(passphrase: str) -> bytes:
    """The 32-byte key MAVProxy derives from ``signing setup PASSPHRASE``: sha256 of the text."""
    return hashlib.sha256(passphrase.encode("utf-8")).digest()


def key_from_file(path: Path) -> bytes:
    """The key of a passphrase file (one line; surrounding white space ignored). SitlError if unusable."""
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise SitlError(f"--signing-key {path}: cannot read: {exc.strerror or exc}") from None
    except UnicodeDecodeError:
        raise SitlError(f"--signing-key {path}: not UTF-8 text (expected one passphrase line)") from None
    lines = [line.strip() for line in text.splitlines() if line.strip()]
    if not lines:
        raise SitlError(f"--signing-key {path}: empty (expected one passphrase line)")
    if len(lines) > 1:
        raise SitlError(f"--signing-key {path}: {len(lines)} lines (expected one passphrase line)")
    return key_from_passphrase(lines[0])


class Signer:
    """The vehicle's signing state and its counters.

    Parameters
    ----------
    key:
        32-byte secret key.
    wall_clock:
        Unix time [s]; the outgoing timestamp never falls behind it (10 us units since 2015).
    link_id:
        Link id written into our signatures.
    """

    def __init__(self, key: bytes, wall_clock: Callable[[], float] = time.time, link_id: int = 0) -> None:
        if len(key) != 32:
            raise ValueError(f"signing key must be 32 bytes, got {len(key)}")
        self.state = mavlink.MAVLinkSigning()
        self.state.secret_key = key
        self.state.link_id = link_id
        self.state.sign_outgoing = True
        self.state.allow_unsigned_callback = None  # nothing unsigned is accepted
        self._wall_clock = wall_clock
        self.advance()
        self.replayed = 0  # signed with our key but a stale timestamp
        self.bad_signature = 0  # signed, but not with our key (or altered)

    def advance(self) -> None:
        """Move the outgoing timestamp up to the wall clock (never backwards)."""
        now = int((self._wall_clock() - SIGNING_EPOCH_UNIX_S) * 100_000)
        self.state.timestamp = max(self.state.timestamp, now)

    def attach(self, mav: Any) -> None:
        """Make pymavlink object ``mav`` sign with, and check against, this state."""
        mav.signing = self.state
        check = mav.check_signature

        def checked(msgbuf: bytearray, src_system: int, src_component: int) -> bool:
            # pymavlink stores a stream's timestamp before it verifies the signature: a forged frame
            # with a far-future timestamp would make every genuine frame after it look replayed.
            key = (msgbuf[-13], src_system, src_component)
            known = self.state.stream_timestamps.get(key)
            stamp = int.from_bytes(bytes(msgbuf[-12:-6]), "little")
            ok = bool(check(msgbuf, src_system, src_component))
            if not ok:
                if known is None:
                    self.state.stream_timestamps.pop(key, None)
                else:
                    self.state.stream_timestamps[key] = known
                if (known is not None and stamp <= known) or self._too_old(stamp, known):
                    self.replayed += 1
                else:
                    self.bad_signature += 1
            return ok

        mav.check_signature = checked

    def _too_old(self, stamp: int, known: int | None) -> bool:
        return known is None and stamp + 6_000_000 < self.state.timestamp
