"""Builders for the messages the companion sends; pure functions returning pymavlink message objects.

Source ids are not part of a message: they come from the :class:`~a2cpid_mav.mavlink.codec.Codec` that
encodes it. A companion uses the vehicle's system id and component :data:`COMPANION_COMPONENT_ID` (191).

Every builder refuses non-finite numbers with :class:`~a2cpid_mav.errors.ProtocolError`, so a NaN can
never reach the vehicle as a command.
"""

from __future__ import annotations

import math

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from a2cpid_mav.errors import ProtocolError
from a2cpid_mav.mavlink.codec import MavMessage

__all__ = [
    "ARM_FORCE_MAGIC",
    "ATTITUDE_TARGET_BODY_RATES",
    "COMPANION_COMPONENT_ID",
    "DISARM_FORCE_MAGIC",
    "MAV_CMD_COMPONENT_ARM_DISARM",
    "MAV_CMD_DO_SET_MODE",
    "MAV_CMD_REQUEST_MESSAGE",
    "MAV_CMD_SET_MESSAGE_INTERVAL",
    "STATUSTEXT_LEN",
    "STATUSTEXT_MAX_CHUNKS",
    "arm_disarm",
    "command_long",
    "companion_heartbeat",
    "do_set_mode",
    "set_actuator_control_target",
    "set_attitude_target_rates",
    "set_message_interval",
    "statustext",
]

COMPANION_COMPONENT_ID = 191  # MAV_COMP_ID_ONBOARD_COMPUTER
MAV_CMD_DO_SET_MODE = 176
MAV_CMD_COMPONENT_ARM_DISARM = 400
MAV_CMD_SET_MESSAGE_INTERVAL = 511
MAV_CMD_REQUEST_MESSAGE = 512
# ArduPilot's param2 of ARM_DISARM that forces it: an arm without the pre-arm checks, a disarm in the air.
ARM_FORCE_MAGIC = 2989
DISARM_FORCE_MAGIC = 21196
#: SET_ATTITUDE_TARGET type_mask: bit 7 (128) ignore the attitude quaternion; body rates and thrust are used.
#: Bit 6 (64, ignore throttle) is never set.
ATTITUDE_TARGET_BODY_RATES = 128
STATUSTEXT_LEN = 50
STATUSTEXT_MAX_CHUNKS = 4

_MAV_TYPE_ONBOARD_CONTROLLER = 18
_MAV_AUTOPILOT_INVALID = 8
_MAV_STATE_ACTIVE = 4
_MAVLINK_VERSION = 3
_MAV_MODE_FLAG_CUSTOM_MODE_ENABLED = 1
_UINT32 = 2**32


def _finite(what: str, *values: float) -> None:
    if not all(math.isfinite(v) for v in values):
        raise ProtocolError(f"{what}: refusing to send non-finite values {values}")


def _clip(x: float, lo: float, hi: float) -> float:
    return min(hi, max(lo, x))


def companion_heartbeat(system_status: int = _MAV_STATE_ACTIVE) -> MavMessage:
    """HEARTBEAT of an onboard computer: type ONBOARD_CONTROLLER (18), autopilot INVALID (8), no mode."""
    return mavlink2.MAVLink_heartbeat_message(
        _MAV_TYPE_ONBOARD_CONTROLLER, _MAV_AUTOPILOT_INVALID, 0, 0, system_status, _MAVLINK_VERSION
    )


def command_long(
    target_system: int, target_component: int, command: int, *params: float, confirmation: int = 0
) -> MavMessage:
    """COMMAND_LONG with up to 7 params (missing ones 0). Prefer a CommandTransaction to get the ack."""
    if len(params) > 7:
        raise ProtocolError(f"COMMAND_LONG {command}: at most 7 params, got {len(params)}")
    values = [float(p) for p in params] + [0.0] * (7 - len(params))
    _finite(f"COMMAND_LONG {command}", *values)
    return mavlink2.MAVLink_command_long_message(
        target_system, target_component, command, confirmation, *values
    )


def set_message_interval(
    target_system: int, target_component: int, message_id: int, interval_us: float
) -> MavMessage:
    """SET_MESSAGE_INTERVAL (511): stream ``message_id`` every ``interval_us`` [us]; -1 stops, 0 default."""
    return command_long(
        target_system, target_component, MAV_CMD_SET_MESSAGE_INTERVAL, message_id, interval_us
    )


def do_set_mode(target_system: int, target_component: int, custom_mode: int) -> MavMessage:
    """DO_SET_MODE (176): p1 = CUSTOM_MODE_ENABLED (1), p2 = the autopilot's custom mode number."""
    return command_long(
        target_system, target_component, MAV_CMD_DO_SET_MODE, _MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, custom_mode
    )


def arm_disarm(target_system: int, target_component: int, arm: bool, *, force: bool = False) -> MavMessage:
    """COMPONENT_ARM_DISARM (400): p1 1 arm / 0 disarm; ``force`` sets p2 to ArduPilot's value for
    either (2989: arm without the pre-arm checks; 21196: disarm, also in the air)."""
    magic = ARM_FORCE_MAGIC if arm else DISARM_FORCE_MAGIC
    return command_long(
        target_system,
        target_component,
        MAV_CMD_COMPONENT_ARM_DISARM,
        1.0 if arm else 0.0,
        float(magic) if force else 0.0,
    )


def set_attitude_target_rates(
    time_boot_ms: int,
    target_system: int,
    target_component: int,
    roll_rate_rad_s: float,
    pitch_rate_rad_s: float,
    yaw_rate_rad_s: float,
    thrust: float,
) -> MavMessage:
    """SET_ATTITUDE_TARGET (82) with body rates about FRD axes [rad/s] and ``thrust`` 0..1 (clipped).

    type_mask 128: the quaternion (sent as the unit quaternion) is ignored, rates and thrust are used.
    ``time_boot_ms`` [ms] is the companion's own time since start, wrapped to uint32.
    """
    _finite("SET_ATTITUDE_TARGET", roll_rate_rad_s, pitch_rate_rad_s, yaw_rate_rad_s, thrust)
    return mavlink2.MAVLink_set_attitude_target_message(
        int(time_boot_ms) % _UINT32,
        target_system,
        target_component,
        ATTITUDE_TARGET_BODY_RATES,
        [1.0, 0.0, 0.0, 0.0],
        float(roll_rate_rad_s),
        float(pitch_rate_rad_s),
        float(yaw_rate_rad_s),
        _clip(float(thrust), 0.0, 1.0),
    )


def set_actuator_control_target(
    time_usec: int,
    target_system: int,
    target_component: int,
    roll: float,
    pitch: float,
    yaw: float,
    thrust: float,
) -> MavMessage:
    """SET_ACTUATOR_CONTROL_TARGET (139), group 0: normalised torques roll, pitch, yaw in -1..1 and
    ``thrust`` 0..1, each clipped; controls 4..7 are 0. ``time_usec`` [us] is the companion's time."""
    _finite("SET_ACTUATOR_CONTROL_TARGET", roll, pitch, yaw, thrust)
    controls = [
        _clip(float(roll), -1.0, 1.0),
        _clip(float(pitch), -1.0, 1.0),
        _clip(float(yaw), -1.0, 1.0),
        _clip(float(thrust), 0.0, 1.0),
        0.0,
        0.0,
        0.0,
        0.0,
    ]
    return mavlink2.MAVLink_set_actuator_control_target_message(
        int(time_usec) % 2**64, 0, target_system, target_component, controls
    )


def statustext(severity: int, text: str, *, chunk_id: int = 1) -> list[MavMessage]:
    """STATUSTEXT (253) messages for ``text`` at MAV_SEVERITY ``severity`` (0 emergency .. 7 debug).

    Text is sent as ASCII (other characters become ``?``). Up to 50 characters fit one message (``id`` 0).
    Longer text is split into MAVLink 2 chunks of 50 sharing ``id`` = ``chunk_id`` (1..65535) with
    ``chunk_seq`` 0, 1, ...; the text ends at the first NUL, so when the last chunk is full an empty
    chunk follows. At most :data:`STATUSTEXT_MAX_CHUNKS` chunks are sent: text beyond 199 characters is
    cut to 199, ending in ``...``. Receivers that do not reassemble show each chunk as a line.
    """
    if not 0 <= severity <= 7:
        raise ProtocolError(f"STATUSTEXT severity must be 0..7, got {severity}")
    raw = text.encode("ascii", errors="replace")
    if len(raw) <= STATUSTEXT_LEN:
        return [mavlink2.MAVLink_statustext_message(severity, raw, 0, 0)]
    if not 1 <= chunk_id <= 65535:
        raise ProtocolError(f"STATUSTEXT chunk_id must be 1..65535, got {chunk_id}")
    limit = STATUSTEXT_LEN * STATUSTEXT_MAX_CHUNKS - 1  # leaves room for the NUL in the last chunk
    if len(raw) > limit:
        raw = raw[: limit - 3] + b"..."
    parts = [raw[i : i + STATUSTEXT_LEN] for i in range(0, len(raw), STATUSTEXT_LEN)]
    if len(parts[-1]) == STATUSTEXT_LEN:
        parts.append(b"")  # a full last chunk has no NUL: an empty chunk tells receivers the text ended
    return [mavlink2.MAVLink_statustext_message(severity, p, chunk_id, seq) for seq, p in enumerate(parts)]
