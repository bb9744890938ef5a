"""MAVLink 2 framing for the outgoing side, with a fast path for the high-rate telemetry.

pymavlink's `msg.pack(mav)` neither advances the sequence number (its `send` does) nor is it cheap; `pack`
here does both jobs for any message, and `pack_fields` frames a payload straight from values in wire order
(no message object), byte-identical to pymavlink (tested).
"""

from __future__ import annotations

import hashlib
import struct
from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as mavlink

__all__ = ["pack", "pack_fields"]

_HEADER = struct.Struct("<BBBBBBBHB")
_CRC = struct.Struct("<H")
_LINK_TS = struct.Struct("<BQ")


def pack(mav: Any, msg: Any) -> bytes:
    """Frame `msg` with `mav`'s ids and sequence number, then advance the sequence."""
    data = bytes(msg.pack(mav))
    mav.seq = (mav.seq + 1) % 256
    return data


def pack_fields(mav: Any, cls: Any, *wire_values: Any) -> bytes:
    """Frame message class `cls` from its field values in wire order (arrays flattened); signed when `mav`
    signs (``mav.signing.sign_outgoing``), as pymavlink would."""
    payload = cls.unpacker.pack(*wire_values)
    plen = len(payload)
    while plen > 1 and payload[plen - 1] == 0:  # MAVLink 2 trims trailing zero bytes
        plen -= 1
    msgid = cls.id
    signing = mav.signing
    signed = signing.sign_outgoing
    frame = _HEADER.pack(
        253,
        plen,
        mavlink.MAVLINK_IFLAG_SIGNED if signed else 0,
        0,
        mav.seq,
        mav.srcSystem,
        mav.srcComponent,
        msgid & 0xFFFF,
        msgid >> 16,
    )
    frame += payload[:plen]
    crc = mavlink.x25crc(frame[1:])
    crc.accumulate(bytes((cls.crc_extra,)))
    mav.seq = (mav.seq + 1) % 256
    crc_value: int = crc.crc
    out: bytes = frame + _CRC.pack(crc_value)
    if signed:
        out += _LINK_TS.pack(signing.link_id, signing.timestamp)[:7]
        out += hashlib.sha256(signing.secret_key + out).digest()[:6]
        signing.timestamp += 1
    return out
