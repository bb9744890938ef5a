from __future__ import annotations

import hashlib
import struct

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from a2cpid_mav.mavlink.codec import (
    Codec,
    SigningConfig,
    signing_key_from_passphrase,
    signing_timestamp_10us,
)


def _heartbeat() -> mavlink2.MAVLink_heartbeat_message:
    return mavlink2.MAVLink_heartbeat_message(2, 3, 129, 4, 4, 3)


def _attitude(t_ms: int = 1234) -> mavlink2.MAVLink_attitude_message:
    return mavlink2.MAVLink_attitude_message(t_ms, 0.1, -0.2, 3.0, 0.01, -0.02, 0.5)


def _frames() -> list[bytes]:
    c = Codec(1, 1)
    return [
        c.encode(_heartbeat()),
        c.encode(_attitude()),
        c.encode(mavlink2.MAVLink_param_value_message(b"ATC_RAT_RLL_P", 0.135, 9, 300, 7)),
        c.encode(mavlink2.MAVLink_statustext_message(6, b"hello", 0, 0)),
    ]


def test_round_trip_keeps_fields_source_ids_and_sequence() -> None:
    tx, rx = Codec(7, 191), Codec(1, 1)
    frames = [tx.encode(_attitude(10)), tx.encode(_attitude(20))]
    msgs = rx.decode(b"".join(frames))
    assert [m.get_type() for m in msgs] == ["ATTITUDE", "ATTITUDE"]
    assert [m.time_boot_ms for m in msgs] == [10, 20]
    assert msgs[0].yaw == pytest.approx(3.0)
    assert (msgs[0].get_srcSystem(), msgs[0].get_srcComponent()) == (7, 191)
    assert [m.get_seq() for m in msgs] == [0, 1]
    assert frames[0][0] == 0xFD  # MAVLink 2
    assert rx.stats.frames_ok == 2 and rx.stats.bad_frames == 0


def test_param_id_arrives_as_str_without_padding() -> None:
    (msg,) = Codec(1, 1).decode(_frames()[2])
    assert msg.param_id == "ATC_RAT_RLL_P"


def test_frame_split_byte_by_byte_is_reassembled() -> None:
    rx = Codec(1, 1)
    data = b"".join(_frames())
    out = []
    for i in range(len(data)):
        out.extend(rx.decode(data[i : i + 1]))
    assert [m.get_type() for m in out] == ["HEARTBEAT", "ATTITUDE", "PARAM_VALUE", "STATUSTEXT"]


def test_set_source_changes_outgoing_ids() -> None:
    tx = Codec(255, 191)
    tx.set_source(1, 191)
    (msg,) = Codec(2, 2).decode(tx.encode(_heartbeat()))
    assert msg.get_srcSystem() == 1
    with pytest.raises(ValueError):
        tx.set_source(0, 191)


def test_crc_error_is_counted_and_the_next_frame_still_decodes() -> None:
    good = _frames()[1]
    bad = bytearray(good)
    bad[12] ^= 0x40
    rx = Codec(1, 1)
    msgs = rx.decode(bytes(bad) + good)
    assert [m.get_type() for m in msgs] == ["ATTITUDE"]
    assert rx.stats.crc_errors == 1


def test_unknown_message_id_is_counted_not_returned() -> None:
    payload = b"\x01\x02\x03"
    header = struct.pack("<BBBBBBBHB", 0xFD, len(payload), 0, 0, 0, 1, 1, 0xBEEF, 0x7F)
    rx = Codec(1, 1)
    assert rx.decode(header + payload + b"\x00\x00") == []
    assert rx.stats.unknown_ids == 1


@settings(max_examples=300, deadline=None)
@given(st.binary(max_size=600))
def test_garbage_never_raises(data: bytes) -> None:
    rx = Codec(1, 1)
    out = rx.decode(data)
    assert isinstance(out, list)
    assert rx.stats.bytes_in == len(data)


@settings(max_examples=200, deadline=None)
@given(st.binary(min_size=1, max_size=300).map(lambda b: bytes(x for x in b if x not in (0xFD, 0xFE))))
def test_garbage_without_start_markers_is_malformed_and_does_not_hide_the_next_frame(data: bytes) -> None:
    rx = Codec(1, 1)
    msgs = rx.decode(data + _frames()[0])
    assert [m.get_type() for m in msgs] == ["HEARTBEAT"]
    assert rx.stats.malformed >= (1 if data else 0)


def _covered_positions(frame: bytes) -> list[int]:
    # CRC-covered bytes whose change keeps the framing and the CRC_EXTRA: seq, ids, payload, checksum.
    return [i for i in range(3, len(frame)) if i not in (7, 8, 9)]


@settings(max_examples=300, deadline=None)
@given(
    st.sampled_from(range(4)),
    st.integers(min_value=0, max_value=10_000),
    st.integers(min_value=1, max_value=255),
)
def test_single_byte_corruption_is_always_rejected(which: int, where: int, flip: int) -> None:
    frames = _frames()
    frame = bytearray(frames[which])
    positions = _covered_positions(bytes(frame))
    frame[positions[where % len(positions)]] ^= flip
    rx = Codec(1, 1)
    # CRC-16 detects every error burst up to 16 bits, so one changed byte can never pass.
    assert rx.decode(bytes(frame)) == []
    assert rx.stats.bad_frames == 1
    assert [m.get_type() for m in rx.decode(frames[0])] == ["HEARTBEAT"]


@settings(max_examples=200, deadline=None)
@given(st.lists(st.tuples(st.integers(0, 10_000), st.integers(0, 255)), min_size=1, max_size=8))
def test_arbitrary_mutations_never_raise(mutations: list[tuple[int, int]]) -> None:
    data = bytearray(b"".join(_frames()))
    for where, value in mutations:
        data[where % len(data)] = value
    rx = Codec(1, 1)
    out = rx.decode(bytes(data))
    assert len(out) <= 4
    assert rx.stats.frames_ok == len(out)


def test_seeded_random_stream_of_mutated_frames() -> None:
    rng = np.random.default_rng(7)
    frames = _frames()
    rx = Codec(1, 1)
    sent_ok = 0
    for _ in range(3000):
        frame = bytearray(frames[int(rng.integers(len(frames)))])
        if rng.random() < 0.5:
            frame[int(rng.integers(len(frame)))] = int(rng.integers(256))
        else:
            sent_ok += 1
        rx.decode(bytes(frame))
    s = rx.stats
    assert s.frames_ok > 0.8 * sent_ok  # a corrupted length byte may swallow a following frame
    assert s.bad_frames > 0


def test_signing_key_is_sha256_of_passphrase() -> None:
    assert signing_key_from_passphrase("secret") == hashlib.sha256(b"secret").digest()
    assert signing_timestamp_10us(1_420_070_401.5) == 150_000


def _signed_pair(rx_key: bytes | None = None, allow_unsigned: bool = False) -> tuple[Codec, Codec, bytes]:
    key = signing_key_from_passphrase("pass")
    tx = Codec(1, 191, signing=SigningConfig(key, link_id=3, initial_timestamp_10us=1000))
    rx = Codec(
        1,
        1,
        signing=SigningConfig(
            rx_key or key, link_id=0, allow_unsigned=(lambda _msgid: True) if allow_unsigned else None
        ),
    )
    return tx, rx, key


def test_signed_frames_are_accepted_and_replays_rejected() -> None:
    tx, rx, _ = _signed_pair()
    frame = tx.encode(_heartbeat())
    (msg,) = rx.decode(frame)
    assert msg.get_signed() and msg.get_link_id() == 3
    assert rx.decode(frame) == []  # same timestamp again: replay
    assert rx.stats.signature_errors == 1
    assert len(rx.decode(tx.encode(_heartbeat()))) == 1


def test_wrong_key_and_unsigned_frames_are_rejected_and_counted() -> None:
    tx, rx, _ = _signed_pair(rx_key=signing_key_from_passphrase("other"))
    assert rx.decode(tx.encode(_heartbeat())) == []
    assert rx.decode(Codec(1, 1).encode(_heartbeat())) == []
    assert rx.stats.signature_errors == 2


def test_forged_frame_with_future_timestamp_does_not_block_the_genuine_stream() -> None:
    tx, rx, _ = _signed_pair()
    forger = Codec(
        1,
        191,
        signing=SigningConfig(signing_key_from_passphrase("guess"), link_id=3, initial_timestamp_10us=2**40),
    )
    assert rx.decode(forger.encode(_heartbeat())) == []
    assert len(rx.decode(tx.encode(_heartbeat()))) == 1
    assert rx.stats.signature_errors == 1


def test_allow_unsigned_callback_accepts_unsigned() -> None:
    _, rx, _ = _signed_pair(allow_unsigned=True)
    assert len(rx.decode(Codec(1, 1).encode(_heartbeat()))) == 1


def test_signing_timestamp_only_moves_forward() -> None:
    tx, rx, _ = _signed_pair()
    tx.advance_signing_time(1_420_070_400 + 10.0)
    first = tx.encode(_heartbeat())
    tx.advance_signing_time(1_420_070_400 + 5.0)  # clock stepped back: ignored
    second = tx.encode(_heartbeat())
    stamp = [int.from_bytes(f[-12:-6], "little") for f in (first, second)]
    assert stamp == [1_000_000, 1_000_001]
    assert len(rx.decode(first + second)) == 2


def test_bad_signing_config_is_refused() -> None:
    with pytest.raises(ValueError, match="32 bytes"):
        SigningConfig(b"short")
