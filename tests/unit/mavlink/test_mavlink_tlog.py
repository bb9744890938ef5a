from __future__ import annotations

from pathlib import Path

import pytest
from pymavlink import mavutil
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from a2cpid_mav.mavlink.codec import Codec, SigningConfig, signing_key_from_passphrase
from a2cpid_mav.mavlink.tlog import TlogReader, TlogWriter, frame_length

T0_US = 1_700_000_000_000_000


def _write(path: Path, signed: bool = False) -> list[bytes]:
    signing = SigningConfig(signing_key_from_passphrase("p"), initial_timestamp_10us=5) if signed else None
    codec = Codec(1, 191, signing=signing)
    frames = []
    with TlogWriter(path) as log:
        for i in range(5):
            msg = mavlink2.MAVLink_attitude_message(i * 10, 0.1 * i, 0, 0, 0, 0, 0)
            frames.append(codec.encode(msg))
            log.write(msg, T0_US + i * 10_000)  # encode left the frame on the message
        assert log.records == 5
    return frames


@pytest.mark.parametrize("signed", [False, True])
def test_mavutil_reads_what_we_write(tmp_path: Path, signed: bool) -> None:
    path = tmp_path / "a.tlog"
    _write(path, signed)
    log = mavutil.mavlink_connection(str(path))
    got = []
    while (msg := log.recv_match(type="ATTITUDE")) is not None:
        got.append((msg.time_boot_ms, round(msg._timestamp, 3)))
    assert got == [(i * 10, round((T0_US + i * 10_000) / 1e6, 3)) for i in range(5)]


def test_reader_round_trip_and_truncated_tail(tmp_path: Path) -> None:
    path = tmp_path / "b.tlog"
    frames = _write(path)
    records = list(TlogReader(path))
    assert [(t, m.time_boot_ms) for t, m in records] == [(T0_US + i * 10_000, i * 10) for i in range(5)]
    path.write_bytes(path.read_bytes()[:-7])  # a crash mid-record
    reader = TlogReader(path)
    assert len(list(reader)) == 4 and reader.truncated
    assert frame_length(frames[0][:3]) == len(frames[0])
    assert frame_length(b"\x00\x01\x02") is None


def test_append_mode_keeps_old_records(tmp_path: Path) -> None:
    path = tmp_path / "c.tlog"
    _write(path)
    frame = Codec(1, 1).encode(mavlink2.MAVLink_heartbeat_message(2, 3, 0, 0, 3, 3))
    with TlogWriter(path, append=True) as log:
        log.write_frame(frame, T0_US + 1)
    assert [m.get_type() for _, m in TlogReader(path)][-2:] == ["ATTITUDE", "HEARTBEAT"]
