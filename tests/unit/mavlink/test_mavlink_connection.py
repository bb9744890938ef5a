"""Connection over an in-memory vehicle on a fake clock: no threads, no sleeps."""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Callable
from pathlib import Path

import pytest
from mav_peers import VEHICLE, FakeVehicle
from pymavlink import mavutil
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from a2cpid_mav.errors import CommandError, LinkError, ParamRefusedError
from a2cpid_mav.mavlink import messages
from a2cpid_mav.mavlink.codec import Codec, MavMessage
from a2cpid_mav.mavlink.connection import Connection
from a2cpid_mav.mavlink.exchange import RetryPolicy
from a2cpid_mav.mavlink.params import ParamSetTransaction
from a2cpid_mav.mavlink.tlog import TlogWriter
from a2cpid_mav.transport import Transport, memory_pair

FAST = RetryPolicy(timeout_s=0.5, retries=2)


class FakeClock:
    def __init__(self) -> None:
        self.now_s = 1000.0

    def __call__(self) -> float:
        return self.now_s


class VehicleTransport:
    """A Transport whose far end is a FakeVehicle; an idle recv advances the fake clock by its timeout."""

    url = "memory:vehicle"
    datagrams = True
    send_failures = 0
    send_error = None

    def __init__(self, clock: FakeClock, vehicle: FakeVehicle, drop: Callable[[MavMessage], bool]) -> None:
        self.clock = clock
        self.vehicle = vehicle
        self.drop = drop
        self.codec = Codec(*VEHICLE)
        self.inbox: deque[bytes] = deque()

    def push(self, msg: MavMessage, src: tuple[int, int] = VEHICLE) -> None:
        self.inbox.append(Codec(*src).encode(msg))

    def send(self, data: bytes) -> None:
        for msg in self.codec.decode(data):
            for reply in self.vehicle.handle(msg):
                if not self.drop(reply):
                    self.inbox.append(self.codec.encode(reply))

    def recv(self, timeout_s: float) -> bytes | None:
        if self.inbox:
            return self.inbox.popleft()
        self.clock.now_s += timeout_s
        return None

    def close(self) -> None:
        pass

    def __enter__(self) -> VehicleTransport:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _connection(
    tmp_path: Path | None = None, drop: Callable[[MavMessage], bool] = lambda _m: False
) -> tuple[Connection, VehicleTransport, FakeVehicle]:
    clock = FakeClock()
    vehicle = FakeVehicle()
    transport = VehicleTransport(clock, vehicle, drop)
    assert isinstance(transport, Transport)
    tlog = TlogWriter(tmp_path / "run.tlog") if tmp_path is not None else None
    conn = Connection(transport, Codec(255, 191), clock=clock, wall_clock=clock, tlog=tlog)
    return conn, transport, vehicle


def _hb(kind: int, autopilot: int) -> MavMessage:
    return mavlink2.MAVLink_heartbeat_message(kind, autopilot, 0, 0, 3, 3)


def test_wait_heartbeat_skips_gcs_and_companions_and_adopts_the_vehicle() -> None:
    conn, transport, _ = _connection()
    transport.push(_hb(6, 8), (255, 190))  # ground station
    transport.push(_hb(18, 8), (1, 191))  # another onboard computer
    transport.push(_hb(2, 3), (7, 1))  # the autopilot
    hb = conn.wait_heartbeat(5.0)
    assert (hb.sysid, hb.compid, hb.type) == (7, 1, 2)
    assert (conn.target_system, conn.target_component) == (7, 1)
    assert (conn.codec.source_system, conn.codec.source_component) == (7, 191)


def test_wait_heartbeat_timeout_names_url_and_timeout() -> None:
    conn, transport, _ = _connection()
    transport.push(_hb(6, 8), (255, 190))
    transport.inbox.append(b"\x00garbage")
    with pytest.raises(LinkError, match=r"no autopilot heartbeat on memory:vehicle within 2 s.*1 bad"):
        conn.wait_heartbeat(2.0)


def _datagram(*msgs: MavMessage) -> bytes:
    """Several frames in one datagram, as ArduPilot and the bundled SITL send them."""
    codec = Codec(*VEHICLE)
    return b"".join(codec.encode(m) for m in msgs)


def _attitude(time_boot_ms: int) -> MavMessage:
    return mavlink2.MAVLink_attitude_message(time_boot_ms, 0, 0, 0, 0, 0, 0)


def test_wait_heartbeat_leaves_what_came_with_it_for_the_next_poll() -> None:
    # A lock-step vehicle sends its telemetry with its first heartbeat and then not again until it is
    # commanded: dropping it would leave the daemon waiting for the vehicle's idle resend.
    conn, transport, _ = _connection()
    transport.inbox.append(_datagram(_hb(2, 3), _attitude(0), _attitude(1)))
    seen: list[str] = []
    conn.wait_heartbeat(1.0, observer=lambda m: seen.append(m.get_type()))
    assert seen == ["HEARTBEAT"]
    assert [m.time_boot_ms for m in conn.poll(0.0)] == [0, 1]
    assert conn.poll(0.0) == []
    assert conn.messages_in == 3  # counted once, when received


def test_run_leaves_what_came_after_the_reply_for_the_next_poll() -> None:
    conn, transport, _ = _connection()
    transport.push(_hb(2, 3))
    conn.wait_heartbeat(1.0)
    ack = mavlink2.MAVLink_command_ack_message(400, 0, 0, 0, 1, 191)
    transport.inbox.append(_datagram(ack, _attitude(7)))
    seen: list[str] = []
    conn.command(400, (1.0,), policy=FAST, observer=lambda m: seen.append(m.get_type()))
    assert seen == ["COMMAND_ACK"]
    # The vehicle's own acknowledgement of the command was drained in the same poll, after them.
    assert [m.get_type() for m in conn.poll(0.0)] == ["ATTITUDE", "COMMAND_ACK"]


def test_an_exchange_never_takes_a_message_left_from_before_it_as_its_reply() -> None:
    # A refusal of an earlier, resent command came with the heartbeat: the next command is acknowledged
    # by the vehicle itself, and only the observer sees the old one.
    conn, transport, _ = _connection()
    stale = mavlink2.MAVLink_command_ack_message(400, mavlink2.MAV_RESULT_DENIED, 0, 0, 1, 191)
    transport.inbox.append(_datagram(_hb(2, 3), stale))
    conn.wait_heartbeat(1.0)
    seen: list[int] = []
    ack = conn.command(400, (1.0,), policy=FAST, observer=lambda m: seen.append(int(m.result)))
    assert ack.result == mavlink2.MAV_RESULT_ACCEPTED
    assert seen == [mavlink2.MAV_RESULT_DENIED, mavlink2.MAV_RESULT_ACCEPTED]


def test_run_param_set_with_a_lost_echo(tmp_path: Path) -> None:
    lost = [0]

    def drop_first(_msg: MavMessage) -> bool:
        lost[0] += 1
        return lost[0] == 1

    conn, _, vehicle = _connection(drop=drop_first)
    pv = conn.run(ParamSetTransaction(1, 1, "ATC_RAT_RLL_P", 0.2, policy=FAST), timeout_s=10.0)
    assert math.isclose(pv.value, 0.2, rel_tol=1e-6)
    assert len(vehicle.received) == 2


def test_run_raises_the_exchange_error() -> None:
    conn, _, vehicle = _connection()
    vehicle.refuse.add("ATC_RAT_RLL_P")
    with pytest.raises(ParamRefusedError):
        conn.run(ParamSetTransaction(1, 1, "ATC_RAT_RLL_P", 0.2, policy=FAST), timeout_s=10.0)


def test_run_safety_timeout_is_a_link_error() -> None:
    conn, _, _ = _connection(drop=lambda _m: True)
    slow = RetryPolicy(timeout_s=5.0, retries=10)
    with pytest.raises(LinkError, match="ParamSetTransaction on memory:vehicle did not finish within 3 s"):
        conn.run(ParamSetTransaction(1, 1, "ATC_RAT_RLL_P", 0.2, policy=slow), timeout_s=3.0)


def test_run_passes_other_traffic_to_the_observer() -> None:
    conn, transport, _ = _connection()
    transport.push(mavlink2.MAVLink_attitude_message(5, 0, 0, 0, 0, 0, 0))
    seen: list[str] = []
    conn.run(
        ParamSetTransaction(1, 1, "ATC_RAT_RLL_I", 0.1, policy=FAST),
        timeout_s=10.0,
        observer=lambda m: seen.append(m.get_type()),
    )
    assert seen == ["ATTITUDE", "PARAM_VALUE"]


def test_tlog_records_both_directions_readable_by_mavutil(tmp_path: Path) -> None:
    conn, transport, _ = _connection(tmp_path)
    transport.push(_hb(2, 3))
    conn.wait_heartbeat(1.0)
    conn.send(messages.companion_heartbeat())
    conn.run(ParamSetTransaction(1, 1, "ATC_RAT_RLL_P", 0.3, policy=FAST), timeout_s=10.0)
    conn.close()
    log = mavutil.mavlink_connection(str(tmp_path / "run.tlog"))
    types = []
    while (msg := log.recv_match()) is not None:
        types.append((msg.get_type(), msg.get_srcComponent()))
        assert msg._timestamp == pytest.approx(1000.0, abs=5.0)
    assert types == [("HEARTBEAT", 1), ("HEARTBEAT", 191), ("PARAM_SET", 191), ("PARAM_VALUE", 1)]


def test_command_uses_the_adopted_ids_and_reports_refusal() -> None:
    conn, transport, vehicle = _connection()
    with pytest.raises(LinkError, match="wait_heartbeat"):
        conn.command(400, (1.0,))
    transport.push(_hb(2, 3))
    conn.wait_heartbeat(1.0)
    ack = conn.command(400, (1.0,), policy=FAST)  # the fake vehicle acks to (1, 191)
    assert ack.result == 0
    vehicle.ack_result = 2
    with pytest.raises(CommandError, match="MAV_RESULT_DENIED"):
        conn.command(176, (1.0, 4.0), policy=FAST)
    assert [m.command for m in vehicle.received if m.get_type() == "COMMAND_LONG"] == [400, 176]


def test_each_long_text_gets_its_own_chunk_id_and_a_short_one_none() -> None:
    ours, theirs = memory_pair()
    sender = Connection(ours, Codec(1, 191))
    receiver = Connection(theirs, Codec(255, 190))
    for text in ("x" * 60, "short", "y" * 60):
        sender.send_text(4, text)
    texts = [m for m in receiver.poll(0.1) if m.get_type() == "STATUSTEXT"]
    assert [(m.id, m.chunk_seq) for m in texts] == [(1, 0), (1, 1), (0, 0), (2, 0), (2, 1)]
    sender.close()
    receiver.close()


def test_a_torn_frame_in_one_datagram_does_not_swallow_the_next() -> None:
    """A datagram holding only the start of a frame (junk from anyone): the vehicle's next datagrams
    are still read whole, and the torn one is counted as malformed."""
    ours, theirs = memory_pair()
    conn = Connection(ours, Codec(1, 191))
    vehicle = Codec(*VEHICLE)
    for i in range(6):
        if i % 2 == 0:
            theirs.send(b"\xfd\xff\x00")  # a MAVLink 2 start that promises 255 bytes of payload
        theirs.send(vehicle.encode(mavlink2.MAVLink_attitude_message(10 * i, 0, 0, 0, 0, 0, 0)))
    got = [m for m in conn.poll(0.1) if m.get_type() == "ATTITUDE"]
    assert [m.time_boot_ms for m in got] == [0, 10, 20, 30, 40, 50]
    assert conn.stats.malformed == 3
    conn.close()


class _StreamTransport:
    """A byte stream (as TCP or serial): a frame may span two reads."""

    url = "tcp:fake:1"
    datagrams = False
    send_failures = 0
    send_error = None

    def __init__(self, chunks: list[bytes]) -> None:
        self.chunks = chunks

    def send(self, data: bytes) -> None:
        pass

    def recv(self, timeout_s: float) -> bytes | None:
        return self.chunks.pop(0) if self.chunks else None

    def close(self) -> None:
        pass

    def __enter__(self) -> _StreamTransport:
        return self

    def __exit__(self, *_exc: object) -> None:
        self.close()


def test_on_a_byte_stream_a_frame_split_across_reads_is_read() -> None:
    frame = Codec(*VEHICLE).encode(mavlink2.MAVLink_attitude_message(70, 0, 0, 0, 0, 0, 0))
    conn = Connection(_StreamTransport([frame[:9], frame[9:]]), Codec(1, 191))
    assert [m.time_boot_ms for m in conn.poll(0.0)] == [70]
