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
    "guid_options_to_change",
    "mode_name",
    "read_full_scales",
    "read_param",
    "request_streams",
    "reset_streams",
    "restore_param",
    "set_mode",
    "set_param",
    "set_raw_thrust",
    "undo_set_up",
]

ARDUCOPTER_MODES = {
    "STABILIZE": 0,
    "ALT_HOLD": 2,
    "GUIDED": 4,
    "LOITER": 5,
    "RTL": 6,
    "LAND": 9,
    "GUIDED_NOGPS": 20,
}
_GUID_OPTIONS = "GUID_OPTIONS"
GUID_OPTIONS_RAW_THRUST = 8  # bit 3: SET_ATTITUDE_TARGET thrust is raw thrust, not a climb rate
_STREAMED = (mavlink2.MAVLINK_MSG_ID_ATTITUDE, mavlink2.MAVLINK_MSG_ID_LOCAL_POSITION_NED)
_QUICK = RetryPolicy(timeout_s=0.3, retries=2)
_QUICK_WITHIN_S = 1.0  # a quick command (on the way out, or to a lost link) gives up after this
_RESET_STREAMS_WITHIN_S = 1.0  # resetting the streams never holds up an exit for longer than this
_RESTORE_PARAM_WITHIN_S = 1.0  # nor does restoring a parameter
_NOT_RESET = "not reset to the vehicle's defaults (they stay until it reboots)"
_STREAMS_LEFT = f"stream rates {_NOT_RESET}"
_DEFAULT_INTERVAL_US = 0.0  # SET_MESSAGE_INTERVAL's "the vehicle's default rate" (-1 is off)
Observer = Callable[[MavMessage], None]


def mode_name(custom_mode: int) -> str:
    """The ArduCopter name of a custom mode number (the dialect's COPTER_MODE, e.g. 2 -> ALT_HOLD), or
    the number itself for one it does not know."""
    entry = mavlink2.enums["COPTER_MODE"].get(custom_mode)
    if entry is None or entry.name == "COPTER_MODE_ENUM_END":
        return str(custom_mode)
    return str(entry.name).removeprefix("COPTER_MODE_")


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
        warn(f"stream rates of messages {ids} {_NOT_RESET}")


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


def set_mode(conn: Connection, mode: str, observer: Observer, *, quick: bool = False) -> None:
    """DO_SET_MODE (176) with an ArduCopter custom mode name. ``quick``: a few tries within 1 s, for a
    link known to be lost (the vehicle may still hear us; an exit must not wait out every resend)."""
    params = [float(mavlink2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED), float(ARDUCOPTER_MODES[mode])]
    if quick:
        conn.command(
            mavlink2.MAV_CMD_DO_SET_MODE, params, policy=_QUICK, timeout_s=_QUICK_WITHIN_S, observer=observer
        )
    else:
        _command(conn, mavlink2.MAV_CMD_DO_SET_MODE, params, observer)


def arm(conn: Connection, observer: Observer) -> None:
    """COMPONENT_ARM_DISARM (400), arming checks on."""
    _command(conn, mavlink2.MAV_CMD_COMPONENT_ARM_DISARM, [1.0], observer)


def read_param(
    conn: Connection, name: str, observer: Observer | None, policy: RetryPolicy | None = None
) -> float:
    assert conn.target_system is not None and conn.target_component is not None
    reader = ParamReader(conn.target_system, conn.target_component, name, policy=policy)
    return conn.run(reader, timeout_s=10.0, observer=observer).value


def set_param(
    conn: Connection,
    name: str,
    value: float,
    param_type: int,
    observer: Observer | None,
    *,
    policy: RetryPolicy | None = None,
    timeout_s: float = 10.0,
) -> None:
    """PARAM_SET confirmed by its echo."""
    assert conn.target_system is not None and conn.target_component is not None
    txn = ParamSetTransaction(
        conn.target_system, conn.target_component, name, value, param_type=param_type, policy=policy
    )
    conn.run(txn, timeout_s=timeout_s, observer=observer)


def guid_options_to_change(conn: Connection, observer: Observer) -> float | None:
    """GUID_OPTIONS as the vehicle has it, when its raw-thrust bit 3 is clear; None when it is set."""
    current = read_param(conn, _GUID_OPTIONS, observer)
    return None if int(current) & GUID_OPTIONS_RAW_THRUST else current


def set_raw_thrust(conn: Connection, guid_options: float, observer: Observer) -> None:
    """Set bit 3 of ``guid_options`` (the value :func:`guid_options_to_change` read), keeping the others.
    The caller records ``guid_options`` first, for :func:`undo_set_up`: a set whose echo is lost may
    still have been made."""
    new = float(int(guid_options) | GUID_OPTIONS_RAW_THRUST)
    set_param(conn, _GUID_OPTIONS, new, mavlink2.MAV_PARAM_TYPE_INT32, observer)


def undo_set_up(
    conn: Connection,
    other_rates_hz: Mapping[int, float] | None,
    guid_options_before: float | None,
    warn: Callable[[str], None],
    *,
    link_lost: bool,
) -> None:
    """On the way out, best effort: GUID_OPTIONS's raw-thrust bit cleared again (None: this run did not
    set it, see :func:`set_raw_thrust`; other bits as they are now), then the streams back to the defaults
    (:func:`reset_streams`), each within 1 s; what could not be undone is told to ``warn``, never raised.
    With ``link_lost`` (known already) nothing is tried, so a dead link does not hold up the exit: one
    warning says what stays changed."""
    if link_lost:
        left = [_STREAMS_LEFT]
        if guid_options_before is not None:
            left.insert(0, _not_restored(_GUID_OPTIONS, guid_options_before))
        warn(f"the link is lost: {'; '.join(left)}")
        return
    if guid_options_before is not None:
        back = _guid_options_back(conn, guid_options_before)
        restore_param(conn, _GUID_OPTIONS, back, mavlink2.MAV_PARAM_TYPE_INT32, warn)
    reset_streams(conn, other_rates_hz, warn)


def _guid_options_back(conn: Connection, before: float) -> float:
    """GUID_OPTIONS as it is now with the raw-thrust bit cleared again: a ground station may have
    changed other bits meanwhile, which stay. ``before`` (the value at start-up, bit 3 clear) when the
    present value cannot be read."""
    try:
        now = read_param(conn, _GUID_OPTIONS, None, _QUICK)
    except (A2cpidError, OSError):
        return before
    return float(int(now) & ~GUID_OPTIONS_RAW_THRUST)


def restore_param(
    conn: Connection, name: str, value: float, param_type: int, warn: Callable[[str], None]
) -> None:
    """On the way out, best effort: set ``name`` back to ``value``, confirmed by its echo.

    Quick tries, all within 1 s, so an unreachable vehicle does not hold up the exit; a set that is not
    confirmed is told to ``warn``, never raised. Nothing received meanwhile is observed.
    """
    try:
        set_param(conn, name, value, param_type, None, policy=_QUICK, timeout_s=_RESTORE_PARAM_WITHIN_S)
    except (A2cpidError, OSError):  # refused, unanswered, or the link itself is gone
        warn(_not_restored(name, value))


def _not_restored(name: str, value: float) -> str:
    return f"{name} not restored to {value:g} (the vehicle keeps the changed value; set it back by hand)"


def read_full_scales(conn: Connection, fallback: FullScales, observer: Observer) -> tuple[FullScales, bool]:
    """The SITL's SIM_ACT_* full scales if the vehicle has them, else ``fallback``; (scales, from vehicle)."""
    names = ("SIM_ACT_THR_N", "SIM_ACT_RLL_N", "SIM_ACT_PIT_N", "SIM_ACT_YAW_NM")
    try:
        values = [read_param(conn, name, observer, _QUICK) for name in names]
    except ParamError:
        return fallback, False
    return FullScales(*values), True
