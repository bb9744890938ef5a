"""Fuzz the MAVLink input of the SITL endpoint and of the daemon (codec -> gate -> handlers), no sockets.

Random, mutated (bit flips, truncation, splices, byte insertions) and hypothesis-generated datagrams,
over 100k into each side: nothing raises, nothing invalid changes any state, and the bad frames are counted
where the status lines read them.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from a2cpid_mav.config import Config
from a2cpid_mav.daemon import Daemon, RunOptions
from a2cpid_mav.mavlink.codec import Codec
from a2cpid_mav.mavlink.connection import Connection
from a2cpid_mav.mavlink.telemetry import TelemetryGate
from a2cpid_mav.transport import memory_pair
from sitl.airframe import load_airframe
from sitl.endpoint import Endpoint
from sitl.params import REAL32, ParamStore
from sitl.vehicle import Vehicle

RANDOM_DATAGRAMS = 55_000
MUTATED_DATAGRAMS = 55_000  # each side gets both: 110k datagrams per side, plus hypothesis


def _seed_frames() -> list[bytes]:
    """Valid frames of every kind both sides act on (vehicle telemetry and ground-station commands)."""
    gcs = mavlink2.MAVLink(None, srcSystem=255, srcComponent=190)
    veh = mavlink2.MAVLink(None, srcSystem=1, srcComponent=1)
    msgs = [
        (gcs, gcs.command_long_encode(1, 1, 400, 0, 1, 21196, 0, 0, 0, 0, 0)),
        (gcs, gcs.command_long_encode(1, 1, 176, 0, 1, 4, 0, 0, 0, 0, 0)),
        (gcs, gcs.param_set_encode(1, 1, b"ATC_RAT_RLL_P", 0.3, REAL32)),
        (gcs, gcs.set_attitude_target_encode(0, 1, 1, 128, [1, 0, 0, 0], 0.5, 0, 0, 0.9)),
        (gcs, gcs.set_actuator_control_target_encode(0, 0, 1, 1, [0.5, 0, 0, 0.9, 0, 0, 0, 0])),
        (gcs, gcs.set_mode_encode(1, 1, 4)),
        (veh, veh.heartbeat_encode(2, 3, 129, 20, 4)),
        (veh, veh.attitude_encode(1000, 0.1, 0.1, 0.1, 0, 0, 0)),
        (veh, veh.local_position_ned_encode(1000, 0, 0, -1, 0, 0, 0)),
    ]
    return [bytes(m.pack(mav)) for mav, m in msgs]


def _mutate(rng: np.random.Generator, frame: bytes) -> bytes:
    data = bytearray(frame)
    kind = rng.integers(4)
    if kind == 0:  # flip 1-4 bits anywhere after the start marker
        for _ in range(int(rng.integers(1, 5))):
            i = int(rng.integers(1, len(data)))
            data[i] ^= 1 << int(rng.integers(8))
    elif kind == 1:  # truncate
        data = data[: int(rng.integers(1, len(data)))]
    elif kind == 2:  # splice two frames' halves
        cut = int(rng.integers(1, len(data)))
        data = data[:cut] + bytearray(frame[::-1][cut:])
    else:  # insert random bytes
        i = int(rng.integers(1, len(data)))
        data[i:i] = rng.bytes(int(rng.integers(1, 8)))
    return bytes(data)


def _datagrams(seed: int) -> tuple[list[bytes], list[bytes]]:
    rng = np.random.default_rng(seed)
    frames = _seed_frames()
    rand = [rng.bytes(int(rng.integers(1, 300))) for _ in range(RANDOM_DATAGRAMS)]
    for i in range(0, RANDOM_DATAGRAMS, 3):  # a start marker up front, so the parser tries to frame it
        rand[i] = b"\xfd" + rand[i]
    mutated = [_mutate(rng, frames[int(rng.integers(len(frames)))]) for _ in range(MUTATED_DATAGRAMS)]
    return rand, mutated


def _is_valid(data: bytes) -> bool:
    """Does a fresh reference parser find any valid message in ``data``? (A mutation can be valid.)"""
    ref = mavlink2.MAVLink(None)
    ref.robust_parsing = True
    try:
        got = ref.parse_buffer(data) or []
    except Exception:
        return False
    return any(
        m.get_type() not in ("BAD_DATA", "UNKNOWN") and not m.get_type().startswith("UNKNOWN") for m in got
    )


def _sitl_state(ep: Endpoint) -> tuple[Any, ...]:
    ap = ep.ap
    return (ap.armed, ap.mode, ep.params.version, ep.count.rx_control, tuple(ep.v.plant.s))


def test_sitl_endpoint_survives_110k_hostile_datagrams_and_counts_them() -> None:
    ep = Endpoint(Vehicle(load_airframe("paper"), ParamStore(None)), ["fuzz"])
    rand, mutated = _datagrams(1)
    before = _sitl_state(ep)
    invalid = 0
    for data in rand + mutated:
        if _is_valid(data):
            continue  # a mutation that is a valid frame is not "invalid input"; skip it
        ep.receive(0, data)
        invalid += 1
        ep.links[0].out.clear()
    assert invalid > 100_000
    assert _sitl_state(ep) == before, "no invalid frame changed the vehicle"
    assert ep.count.rx_bad > 50_000 and ep.count.rx_msgs == 0
    assert ep.count.rx_bad + ep.count.rx_unknown > 0.9 * MUTATED_DATAGRAMS


def _daemon() -> Daemon:
    a, _ = memory_pair()
    daemon = Daemon(Config(), Connection(a, Codec(1, 191)), RunOptions(), out=None)
    daemon.intake.gate = TelemetryGate(1, 1)
    return daemon


def _daemon_state(d: Daemon) -> tuple[Any, ...]:
    return (
        d.phase,
        d._attitude,
        d._position,
        d.mode_state.mode,
        d.mode_state.armed,
        d.controller.steps,
        d.monitor.state,
    )


def test_daemon_message_path_survives_110k_hostile_datagrams_and_counts_them() -> None:
    daemon = _daemon()
    codec = daemon.conn.codec
    rand, mutated = _datagrams(2)
    before = _daemon_state(daemon)
    for data in rand + mutated:
        if _is_valid(data):
            continue
        for msg in codec.decode(data):
            daemon._on_message(msg)
        codec.end_datagram()  # as Connection.poll does after each datagram: no carry-over hides a frame
    assert _daemon_state(daemon) == before, "no invalid frame reached the daemon's state"
    stats = codec.stats
    assert stats.frames_ok == 0 and stats.bad_frames > 50_000  # the status line's "bad frames"


@settings(max_examples=400, deadline=None)
@given(st.lists(st.binary(min_size=0, max_size=280), min_size=1, max_size=8))
def test_hypothesis_streams_never_crash_either_side(chunks: list[bytes]) -> None:
    ep = Endpoint(Vehicle(load_airframe("paper"), ParamStore(None)), ["fuzz"])
    daemon = _daemon()
    for data in chunks:
        ep.receive(0, data)
        for msg in daemon.conn.codec.decode(data):  # a stream: frames may span chunks
            daemon._on_message(msg)
    assert np.all(np.isfinite(ep.v.plant.s))
