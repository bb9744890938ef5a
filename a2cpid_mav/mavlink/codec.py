"""MAVLink 2 encoder / decoder over pymavlink's generated ``ardupilotmega`` dialect, with no I/O.

:class:`Codec` wraps one ``pymavlink.dialects.v20.ardupilotmega.MAVLink(None, src_system, src_component)``
object used only as a byte-level encoder and a streaming decoder. :meth:`Codec.decode` never raises on
garbage: invalid frames are dropped and counted in :class:`DecodeStats`.

Decoding is a byte stream: a frame split over two calls is reassembled. A corrupted length byte makes
the decoder wait for (and then discard) that many bytes before it resynchronises on the next start
marker; this matches the C reference parser and pymavlink. :meth:`Codec.decode_datagram` decodes one
whole datagram (UDP, in-memory) with the same results, and a datagram of whole MAVLink 2 frames faster.

Signing (MAVLink 2, HMAC-SHA256 truncated to 48 bits) is pymavlink's own implementation, configured
from a :class:`SigningConfig`; the 48-bit timestamp is in units of 10 us since 2015-01-01 00:00 UTC.
"""

from __future__ import annotations

import hashlib
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

__all__ = [
    "SIGNING_EPOCH_UNIX_S",
    "Codec",
    "DecodeStats",
    "MavMessage",
    "SigningConfig",
    "frame_length",
    "signing_key_from_passphrase",
    "signing_timestamp_10us",
]

#: A decoded or to-be-encoded pymavlink message object (pymavlink ships no type information).
MavMessage = Any

#: Unix time of the MAVLink signing epoch, 2015-01-01 00:00:00 UTC [s].
SIGNING_EPOCH_UNIX_S = 1_420_070_400

_V2, _V1 = 0xFD, 0xFE  # start markers


def frame_length(head: bytes) -> int | None:
    """Total length [bytes] of the MAVLink frame starting ``head`` (at least 3 bytes); None if no frame."""
    if len(head) < 3:
        return None
    if head[0] == _V2:
        return 10 + head[1] + 2 + (13 if head[2] & 0x01 else 0)
    if head[0] == _V1:
        return 6 + head[1] + 2
    return None


def _whole_frames(data: bytes) -> list[bytes] | None:
    """``data`` cut into its frames if it is nothing but whole MAVLink 2 frames without incompatibility
    flags other than "signed"; None for anything else (MAVLink 1, junk, a cut frame, unknown flags)."""
    frames = []
    pos, end = 0, len(data)
    while pos < end:
        head = data[pos : pos + 3]
        length = frame_length(head)
        if length is None or head[0] != _V2 or head[2] & ~mavlink2.MAVLINK_IFLAG_SIGNED or pos + length > end:
            return None
        frames.append(data[pos : pos + length])
        pos += length
    return frames


def signing_key_from_passphrase(passphrase: str) -> bytes:
    """The 32-byte signing key MAVProxy's ``signing setup PASSPHRASE`` derives: sha256 of the UTF-8 text."""
    return hashlib.sha256(passphrase.encode("utf-8")).digest()


def signing_timestamp_10us(unix_s: float) -> int:
    """MAVLink signing timestamp for a Unix time ``unix_s`` [s]: 10 us ticks since 2015-01-01 (>= 0)."""
    return max(0, int((unix_s - SIGNING_EPOCH_UNIX_S) * 100_000))


@dataclass(frozen=True)
class SigningConfig:
    """MAVLink 2 signing setup.

    Attributes
    ----------
    key:
        The 32-byte secret key (see :func:`signing_key_from_passphrase`).
    link_id:
        Link id 0..255 written into every outgoing signature.
    initial_timestamp_10us:
        Starting signing timestamp [10 us since 2015-01-01]; pass :func:`signing_timestamp_10us` of the
        wall clock. It only moves forward (each signed frame adds 1, :meth:`Codec.advance_signing_time`).
    sign_outgoing:
        Sign every encoded frame.
    allow_unsigned:
        ``allow_unsigned(msgid) -> bool`` decides whether an unsigned or badly signed incoming frame is
        accepted anyway; ``None`` rejects all of them.
    """

    key: bytes
    link_id: int = 0
    initial_timestamp_10us: int = 0
    sign_outgoing: bool = True
    allow_unsigned: Callable[[int], bool] | None = None

    def __post_init__(self) -> None:
        if len(self.key) != 32:
            raise ValueError(f"signing key must be 32 bytes, got {len(self.key)}")
        if not 0 <= self.link_id <= 255:
            raise ValueError(f"signing link_id must be 0..255, got {self.link_id}")
        if self.initial_timestamp_10us < 0:
            raise ValueError("signing timestamp must be >= 0")


@dataclass(frozen=True)
class DecodeStats:
    """Counters of everything :meth:`Codec.decode` has seen [frames or bytes, since construction].

    ``malformed`` covers bytes outside any frame (bad start marker), impossible lengths, unknown
    incompatibility flags and payloads pymavlink could not unpack.
    """

    bytes_in: int = 0
    frames_ok: int = 0
    crc_errors: int = 0
    malformed: int = 0
    unknown_ids: int = 0
    signature_errors: int = 0

    @property
    def bad_frames(self) -> int:
        """All rejected frames: CRC errors, malformed, unknown ids and bad signatures."""
        return self.crc_errors + self.malformed + self.unknown_ids + self.signature_errors


class Codec:
    """Pure MAVLink 2 encoder / decoder for one link.

    Parameters
    ----------
    source_system, source_component:
        Our own ids written into every encoded frame (1..255).
    signing:
        Optional MAVLink 2 signing; ``None`` sends unsigned frames and accepts signed and unsigned ones
        without checking signatures.
    """

    def __init__(self, source_system: int, source_component: int, *, signing: SigningConfig | None = None):
        _check_id("source_system", source_system)
        _check_id("source_component", source_component)
        self._mav = mavlink2.MAVLink(None, source_system, source_component)
        self._mav.robust_parsing = True
        self._bytes_in = 0
        self._ok = 0
        self._crc = 0
        self._malformed = 0
        self._unknown = 0
        self._signature = 0
        self._signing = signing
        if signing is not None:
            s = self._mav.signing
            s.secret_key = signing.key
            s.link_id = signing.link_id
            s.timestamp = signing.initial_timestamp_10us
            s.sign_outgoing = signing.sign_outgoing
            allow = signing.allow_unsigned
            s.allow_unsigned_callback = None if allow is None else (lambda _mav, msgid: bool(allow(msgid)))

    @property
    def source_system(self) -> int:
        """Our system id in outgoing frames."""
        return int(self._mav.srcSystem)

    @property
    def source_component(self) -> int:
        """Our component id in outgoing frames."""
        return int(self._mav.srcComponent)

    @property
    def signing(self) -> SigningConfig | None:
        """The signing setup, or ``None`` when signing is off."""
        return self._signing

    def set_source(self, source_system: int, source_component: int) -> None:
        """Change our ids for frames encoded from now on (e.g. to adopt the vehicle's system id)."""
        _check_id("source_system", source_system)
        _check_id("source_component", source_component)
        self._mav.srcSystem = source_system
        self._mav.srcComponent = source_component

    def advance_signing_time(self, unix_s: float) -> None:
        """Move the outgoing signing timestamp up to the wall-clock time ``unix_s`` [s]; never backwards."""
        s = self._mav.signing
        s.timestamp = max(int(s.timestamp), signing_timestamp_10us(unix_s))

    def encode(self, msg: MavMessage) -> bytes:
        """Pack ``msg`` into one MAVLink 2 frame (signed if configured); advances the sequence number.

        pymavlink stores the frame on the message too, so ``msg.get_msgbuf()`` is the sent frame afterwards.
        """
        frame = bytes(msg.pack(self._mav))
        self._mav.seq = (self._mav.seq + 1) % 256
        return frame

    def decode(self, data: bytes) -> list[MavMessage]:
        """Feed received bytes; return the complete, valid messages of known types, in order.

        Never raises on bad input: bad frames are dropped and counted in :attr:`stats`.
        """
        self._bytes_in += len(data)
        out: list[MavMessage] = []
        chunk: bytes = data
        # Until the parser has no message left; once every byte is used, asking again would only say None.
        while self._read(self._mav.parse_char, chunk, out) and self._mav.buf_len() > 0:
            chunk = b""
        return out

    def decode_datagram(self, data: bytes) -> list[MavMessage]:
        """Decode one whole datagram: the messages and counts of :meth:`decode` and :meth:`end_datagram`.

        A datagram of whole MAVLink 2 frames (what a vehicle sends) goes frame by frame to pymavlink's
        frame decoder (header, length, CRC, signature, payload) instead of byte by byte through its
        stream parser, which takes a fifth longer to find the same frames; anything else is left to the
        stream parser, which counts junk and cut frames as it always has.
        """
        frames = _whole_frames(data) if self._mav.buf_len() == 0 else None
        if frames is None:
            out = self.decode(data)
            self.end_datagram()
            return out
        self._bytes_in += len(data)
        out = []
        for frame in frames:
            if not self._read(self._decode_frame, frame, out):
                break  # pymavlink raised: the rest of the datagram is dropped, as in decode()
        return out

    def _read(self, parse: Callable[[bytes], MavMessage | None], data: bytes, out: list[MavMessage]) -> bool:
        """``parse(data)`` (the parser's next message or None), counted, and appended to ``out`` if valid;
        False when there is no message to carry on after (None, or pymavlink raised)."""
        signing = self._mav.signing
        # pymavlink records a stream's signing timestamp before it checks the signature, so one
        # forged frame with a far-future timestamp would make every genuine frame look replayed.
        saved = dict(signing.stream_timestamps) if self._signing is not None else None
        try:
            msg = parse(data)
        except Exception:
            # pymavlink is third-party: whatever it raises on hostile input must not take the link
            # down. Count it, drop the partial frame and carry on.
            self._malformed += 1
            self._reset_parser()
            return False
        if msg is None:
            return False
        if not self._classify(msg, out) and saved is not None:
            signing.stream_timestamps = saved
        return True

    def _decode_frame(self, frame: bytes) -> MavMessage:
        """One whole MAVLink 2 frame through pymavlink's frame decoder; a frame it refuses is bad data,
        as its stream parser (robust parsing) makes it."""
        buf = bytearray(frame)
        try:
            return self._mav.decode(buf)
        except mavlink2.MAVError as err:
            return mavlink2.MAVLink_bad_data(buf, err.message)

    def reset(self) -> None:
        """Drop any partially received frame (e.g. after reopening the transport)."""
        self._reset_parser()

    def end_datagram(self) -> None:
        """A datagram was decoded in full: a frame it left incomplete is malformed (a datagram holds whole
        frames) and is dropped, so that it cannot swallow the start of the next datagram."""
        if self._mav.buf_len() > 0:
            self._malformed += 1
            self._reset_parser()

    @property
    def signed_frames_unchecked(self) -> int:
        """Signed frames received by a codec without a signing key (their signatures go unchecked): a
        vehicle that signs, which will ignore whatever this codec sends it unsigned."""
        return 0 if self._signing is not None else int(self._mav.signing.sig_count)

    @property
    def stats(self) -> DecodeStats:
        """A snapshot of the decode counters."""
        return DecodeStats(
            bytes_in=self._bytes_in,
            frames_ok=self._ok,
            crc_errors=self._crc,
            malformed=self._malformed,
            unknown_ids=self._unknown,
            signature_errors=self._signature,
        )

    def _classify(self, msg: MavMessage, out: list[MavMessage]) -> bool:
        """Count ``msg``; append it to ``out`` if valid. True unless it was a signature failure."""
        if isinstance(msg, mavlink2.MAVLink_unknown):
            self._unknown += 1
        elif isinstance(msg, mavlink2.MAVLink_bad_data):
            reason = str(msg.reason)
            if "CRC" in reason:
                self._crc += 1
            elif "signature" in reason:
                self._signature += 1
                return False
            else:
                self._malformed += 1
        else:
            self._ok += 1
            out.append(msg)
        return True

    def _reset_parser(self) -> None:
        self._mav.buf = bytearray()
        self._mav.buf_index = 0
        self._mav.expected_length = mavlink2.HEADER_LEN_V1 + 2
        self._mav.have_prefix_error = False


def _check_id(name: str, value: int) -> None:
    if not 1 <= value <= 255:
        raise ValueError(f"{name} must be 1..255, got {value}")
