"""Codec.decode_datagram: the messages and counts of decode() + end_datagram(), whatever the datagram.

Each case feeds the same datagrams to two fresh codecs, one through each path, and compares every
message (type, source, sequence, frame bytes, fields) and every counter after every datagram.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from a2cpid_mav.mavlink.codec import Codec, SigningConfig, _whole_frames, signing_key_from_passphrase

_KEY = signing_key_from_passphrase("pass")


def _frames(codec: Codec) -> list[bytes]:
    return [
        codec.encode(mavlink2.MAVLink_heartbeat_message(2, 3, 129, 4, 4, 3)),
        codec.encode(mavlink2.MAVLink_attitude_message(1234, 0.1, -0.2, 3.0, 0.01, -0.02, 0.5)),
        codec.encode(mavlink2.MAVLink_local_position_ned_message(1234, 1.0, -2.0, -3.0, 0.1, 0.2, 0.0)),
        codec.encode(mavlink2.MAVLink_statustext_message(6, b"hello", 0, 0)),
    ]


def _summary(msg: Any) -> tuple[Any, ...]:
    return (msg.get_type(), msg.get_srcSystem(), msg.get_seq(), bytes(msg.get_msgbuf()), str(msg))


def _assert_same_paths(datagrams: list[bytes], signing: SigningConfig | None = None) -> None:
    by_stream, by_datagram = Codec(1, 191, signing=signing), Codec(1, 191, signing=signing)
    for data in datagrams:
        expected = by_stream.decode(data)
        by_stream.end_datagram()
        got = by_datagram.decode_datagram(data)
        assert [_summary(m) for m in got] == [_summary(m) for m in expected], data.hex()
        assert by_datagram.stats == by_stream.stats, data.hex()


def test_whole_frames_are_cut_apart_and_anything_else_is_left_to_the_stream_parser() -> None:
    frames = _frames(Codec(1, 1))
    assert _whole_frames(b"".join(frames)) == frames
    assert _whole_frames(b"") == []
    assert _whole_frames(b"".join(frames)[:-1]) is None  # a cut frame
    assert _whole_frames(b"\x00" + frames[0]) is None  # junk before a frame
    v1 = mavlink2.MAVLink(None, 1, 1)
    assert _whole_frames(bytes(v1.heartbeat_encode(2, 3, 129, 4, 4).pack(v1, force_mavlink1=True))) is None
    flagged = bytearray(frames[0])
    flagged[2] |= 0x02  # an incompatibility flag nobody knows
    assert _whole_frames(bytes(flagged)) is None


def test_clean_datagrams_give_the_same_messages() -> None:
    frames = _frames(Codec(1, 1))
    _assert_same_paths([b"".join(frames), frames[1] + frames[2], frames[0], b""])


def test_bad_crc_unknown_ids_and_cut_frames_are_counted_the_same() -> None:
    frames = _frames(Codec(1, 1))
    bad_crc = bytearray(frames[1])
    bad_crc[-1] ^= 0xFF
    unknown = bytearray(frames[0])
    unknown[7] = 0xEE  # a message id this dialect does not know (the CRC no longer matters)
    _assert_same_paths(
        [
            bytes(bad_crc) + frames[2],
            bytes(unknown) + frames[1],
            frames[1] + frames[2][:-3],
            b"\x01\x02" + frames[1],
        ]
    )


def test_signed_streams_replays_and_forgeries_are_counted_the_same() -> None:
    tx = Codec(1, 1, signing=SigningConfig(_KEY, link_id=3, initial_timestamp_10us=1000))
    guess = signing_key_from_passphrase("guess")
    forger = Codec(1, 1, signing=SigningConfig(guess, link_id=3, initial_timestamp_10us=2**40))
    genuine = _frames(tx)
    _assert_same_paths(
        [
            genuine[0] + genuine[1],
            genuine[1],  # a replay
            forger.encode(mavlink2.MAVLink_heartbeat_message(2, 3, 129, 4, 4, 3)) + genuine[2],
            _frames(Codec(1, 1))[1],  # unsigned
            genuine[3],
        ],
        signing=SigningConfig(_KEY),
    )


def test_seeded_mutations_of_datagrams_are_decoded_the_same() -> None:
    rng = np.random.default_rng(7)
    frames = _frames(Codec(1, 1))
    datagrams = []
    for _ in range(3000):
        data = bytearray(b"".join(frames[i] for i in rng.integers(len(frames), size=int(rng.integers(1, 4)))))
        for _ in range(int(rng.integers(0, 3))):  # 0 leaves a clean datagram
            data[int(rng.integers(len(data)))] ^= 1 << int(rng.integers(8))
        datagrams.append(bytes(data))
    _assert_same_paths(datagrams)


@settings(max_examples=200, deadline=None)
@given(st.lists(st.binary(max_size=120), min_size=1, max_size=6))
def test_arbitrary_datagrams_are_decoded_the_same(datagrams: list[bytes]) -> None:
    marked = [b"\xfd" + d if i % 2 else d for i, d in enumerate(datagrams)]
    _assert_same_paths(marked)
