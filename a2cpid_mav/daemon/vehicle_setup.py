"""Start-up exchanges with the vehicle: streams, params, mode and arming, each a blocking MAVLink exchange.

Every function drives one exchange over the :class:`~a2cpid_mav.mavlink.connection.Connection`; the
``observer`` sees the messages that arrive meanwhile (so telemetry is not lost while we wait).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from a2cpid_mav.daemon.actuation import FullScales
from a2cpid_mav.errors import A2cpidError, ParamError
from a2cpid_mav.mavlink.codec import MavMessage
from a2cpid_mav.mavlink.connection import Connection
from a2cpid_mav.mavlink.exchange import RetryPolicy
from a2cpid_mav.mavlink.params import ParamReader, ParamSetTransaction

__all__ = [
    "ARDUCOPTER_MODES",
    "GUID_OPTIONS_RAW_THRUST",
    "arm",
    "ensure_raw_thrust",
    "mode_name",
    "read_full_scales",
    "read_param",
    "request_streams",
    "reset_streams",
    "set_mode",
    "set_param",
]

ARDUCOPTER_MODES = {"STABILIZE": 0, "ALT_HOLD": 2, "GUIDED": 4, "LAND": 9, "GUIDED_NOGPS": 20}
GUID_OPTIONS_RAW_THRUST = 8  # bit 3: SET_ATTITUDE_TARGET thrust is raw thrust, not a climb rate
_STREAMED = (mavlink2.MAVLINK_MSG_ID_ATTITUDE, mavlink2.MAVLINK_MSG_ID_LOCAL_POSITION_NED)
_QUICK = RetryPolicy(timeout_s=0.3, retries=2)
_RESET_STREAMS_WITHIN_S = 1.0  # resetting the streams never holds up an exit for longer than this
_DEFAULT_INTERVAL_US = 0.0  # SET_MESSAGE_INTERVAL's "the vehicle's default rate" (-1 is off)
Observer = Callable[[MavMessage], None]


def mode_name(custom_mode: int) -> str:
    """The ArduCopter name of a custom mode number (the number itself if it has none here)."""
    for name, number in ARDUCOPTER_MODES.items():
        if number == custom_mode:
            return name
    return str(custom_mode)


def _command(conn: Connection, command: int, params: list[float], observer: Observer) -> None:
    conn.command(command, params, timeout_s=10.0, observer=observer)


def request_streams(
    conn: Connection, rate_hz: float, observer: Observer, other_rates_hz: Mapping[int, float] | None = None
) -> None:
    """Ask for ATTITUDE and LOCAL_POSITION_NED at the control rate ``rate_hz``, and for the ids of
    ``other_rates_hz`` at theirs, where 0 switches a stream off on this link (511, interval -1)."""
    other = dict(other_rates_hz or {})
    for msg_id in _requested_ids(other):
        hz = other.get(msg_id, rate_hz)
        interval_us = 1e6 / hz if hz > 0 else -1.0
        _command(conn, mavlink2.MAV_CMD_SET_MESSAGE_INTERVAL, [float(msg_id), interval_us], observer)


def reset_streams(
    conn: Connection, other_rates_hz: Mapping[int, float] | None, warn: Callable[[str], None]
) -> None:
    """On the way out, best effort: every stream :func:`request_streams` asked for (with the same
    ``other_rates_hz``) back to the vehicle's default rate (511, interval 0).

    Quick tries, all within 1 s, so an unreachable vehicle does not hold up the exit; what could not be
    reset is told to ``warn``, never raised. Nothing received meanwhile is observed: it is of no use now.
    """
    deadline_s = conn.clock() + _RESET_STREAMS_WITHIN_S
    not_reset = [
        msg_id
        for msg_id in _requested_ids(other_rates_hz or {})
        if not _reset_to_default_rate(conn, msg_id, deadline_s)
    ]
    if not_reset:
        ids = ", ".join(str(msg_id) for msg_id in not_reset)
        warn(
            f"stream rates of messages {ids} not reset to the vehicle's defaults (they stay until it reboots)"
        )


def _requested_ids(other_rates_hz: Mapping[int, float]) -> list[int]:
    """The message ids whose rates :func:`request_streams` sets: ours, then the others, each once."""
    return list(dict.fromkeys([*_STREAMED, *other_rates_hz]))


def _reset_to_default_rate(conn: Connection, msg_id: int, deadline_s: float) -> bool:
    """SET_MESSAGE_INTERVAL ``msg_id`` to the default rate, acknowledged before ``deadline_s``."""
    left_s = deadline_s - conn.clock()
    if left_s <= 0.0:
        return False
    try:
        conn.command(
            mavlink2.MAV_CMD_SET_MESSAGE_INTERVAL,
            [float(msg_id), _DEFAULT_INTERVAL_US],
            policy=_QUICK,
            timeout_s=left_s,
        )
    except (A2cpidError, OSError):  # refused, unanswered, or the link itself is gone
        return False
    return True


def set_mode(conn: Connection, mode: str, observer: Observer) -> None:
    """DO_SET_MODE (176) with an ArduCopter custom mode name."""
    _command(
        conn,
        mavlink2.MAV_CMD_DO_SET_MODE,
        [float(mavlink2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED), float(ARDUCOPTER_MODES[mode])],
        observer,
    )


def arm(conn: Connection, observer: Observer) -> None:
    """COMPONENT_ARM_DISARM (400), arming checks on."""
    _command(conn, mavlink2.MAV_CMD_COMPONENT_ARM_DISARM, [1.0], observer)


def read_param(conn: Connection, name: str, observer: Observer, policy: RetryPolicy | None = None) -> float:
    assert conn.target_system is not None and conn.target_component is not None
    reader = ParamReader(conn.target_system, conn.target_component, name, policy=policy)
    return conn.run(reader, timeout_s=10.0, observer=observer).value


def set_param(conn: Connection, name: str, value: float, param_type: int, observer: Observer) -> None:
    """PARAM_SET confirmed by its echo."""
    assert conn.target_system is not None and conn.target_component is not None
    txn = ParamSetTransaction(conn.target_system, conn.target_component, name, value, param_type=param_type)
    conn.run(txn, timeout_s=10.0, observer=observer)


def ensure_raw_thrust(conn: Connection, observer: Observer) -> None:
    """Set GUID_OPTIONS bit 3, keeping the other bits."""
    current = int(read_param(conn, "GUID_OPTIONS", observer))
    if not current & GUID_OPTIONS_RAW_THRUST:
        set_param(
            conn,
            "GUID_OPTIONS",
            float(current | GUID_OPTIONS_RAW_THRUST),
            mavlink2.MAV_PARAM_TYPE_INT32,
            observer,
        )


def read_full_scales(conn: Connection, fallback: FullScales, observer: Observer) -> tuple[FullScales, bool]:
    """The SITL's SIM_ACT_* full scales if the vehicle has them, else ``fallback``; (scales, from vehicle)."""
    names = ("SIM_ACT_THR_N", "SIM_ACT_RLL_N", "SIM_ACT_PIT_N", "SIM_ACT_YAW_NM")
    try:
        values = [read_param(conn, name, observer, _QUICK) for name in names]
    except ParamError:
        return fallback, False
    return FullScales(*values), True
