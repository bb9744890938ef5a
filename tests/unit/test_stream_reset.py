"""On the way out the daemon and tune mode set the streams they asked for back to the vehicle's default
rate (SET_MESSAGE_INTERVAL, interval 0), and the daemon restores GUID_OPTIONS: best effort, never
raising, and bounded in time."""

from __future__ import annotations

import time

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from a2cpid_mav.daemon import vehicle_setup
from a2cpid_mav.mavlink.codec import Codec
from a2cpid_mav.mavlink.connection import Connection
from a2cpid_mav.transport import memory_pair

from .gains.fakes import MemoryVehicle

ATTITUDE, LOCAL_POSITION_NED = mavlink2.MAVLINK_MSG_ID_ATTITUDE, mavlink2.MAVLINK_MSG_ID_LOCAL_POSITION_NED
RC_CHANNELS, SERVO_OUTPUT_RAW = mavlink2.MAVLINK_MSG_ID_RC_CHANNELS, mavlink2.MAVLINK_MSG_ID_SERVO_OUTPUT_RAW
OTHER_RATES_HZ = {RC_CHANNELS: 20.0, SERVO_OUTPUT_RAW: 0.0, ATTITUDE: 50.0}
ALL_IDS = [ATTITUDE, LOCAL_POSITION_NED, RC_CHANNELS, SERVO_OUTPUT_RAW]


def _connection_to_a_silent_vehicle() -> Connection:
    """Connected to a vehicle that sent one heartbeat and then falls silent: no answer ever."""
    ours, theirs = memory_pair()
    vehicle = Connection(theirs, Codec(1, 1))
    vehicle.send(
        mavlink2.MAVLink_heartbeat_message(
            mavlink2.MAV_TYPE_QUADROTOR, mavlink2.MAV_AUTOPILOT_ARDUPILOTMEGA, 0, 0, 3, 3
        )
    )
    conn = Connection(ours, Codec(1, 191))
    conn.wait_heartbeat(1.0)
    return conn


def _intervals_received(vehicle: MemoryVehicle) -> list[tuple[int, float]]:
    return [
        (int(m.param1), float(m.param2))
        for m in vehicle.vehicle.received
        if m.get_type() == "COMMAND_LONG" and m.command == mavlink2.MAV_CMD_SET_MESSAGE_INTERVAL
    ]


def test_every_stream_asked_for_goes_back_to_the_default_rate() -> None:
    warnings: list[str] = []
    with MemoryVehicle({}) as vehicle:
        conn = Connection(vehicle.near, Codec(1, 191))
        conn.wait_heartbeat(2.0)
        vehicle_setup.request_streams(conn, 100.0, lambda _msg: None, OTHER_RATES_HZ)
        requested = _intervals_received(vehicle)
        vehicle_setup.reset_streams(conn, OTHER_RATES_HZ, warnings.append)
        reset = _intervals_received(vehicle)[len(requested) :]
    assert [msg_id for msg_id, _ in requested] == ALL_IDS
    assert reset == [(msg_id, 0.0) for msg_id in ALL_IDS], "each once, interval 0 (default), not -1 (off)"
    assert warnings == []


def test_a_vehicle_that_refuses_is_told_not_raised() -> None:
    warnings: list[str] = []
    with MemoryVehicle({}) as vehicle:
        vehicle.vehicle.ack_result = mavlink2.MAV_RESULT_DENIED
        conn = Connection(vehicle.near, Codec(1, 191))
        conn.wait_heartbeat(2.0)
        vehicle_setup.reset_streams(conn, OTHER_RATES_HZ, warnings.append)
    (warning,) = warnings
    assert (
        f"messages {ATTITUDE}, {LOCAL_POSITION_NED}, {RC_CHANNELS}, {SERVO_OUTPUT_RAW} not reset" in warning
    )


def test_an_unreachable_vehicle_holds_up_the_exit_for_at_most_a_second() -> None:
    conn = _connection_to_a_silent_vehicle()
    warnings: list[str] = []
    started = time.monotonic()
    vehicle_setup.reset_streams(conn, OTHER_RATES_HZ, warnings.append)
    assert time.monotonic() - started < 1.3
    assert len(warnings) == 1 and "not reset" in warnings[0]


def test_an_unanswered_restore_is_told_not_raised_and_bounded() -> None:
    conn = _connection_to_a_silent_vehicle()
    warnings: list[str] = []
    started = time.monotonic()
    vehicle_setup.restore_param(conn, "GUID_OPTIONS", 0.0, mavlink2.MAV_PARAM_TYPE_INT32, warnings.append)
    assert time.monotonic() - started < 1.3
    (warning,) = warnings
    assert warning.startswith("GUID_OPTIONS not restored to 0 ")
