"""The vehicle's telemetry streams: which message ids, their default rates (SR_*_HZ params), the per-link
schedule on sim time, and how each message is built from the vehicle's state. Pure, no sockets."""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from typing import Any, Protocol, TypeVar

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from . import messages as M  # noqa: N812
from .params import ParamStore
from .vehicle import Vehicle

__all__ = ["DATA_STREAMS", "STREAM_GROUPS", "StreamLink", "StreamSchedule", "build_message"]

# msgid -> param giving its default rate [Hz]
STREAM_GROUPS: dict[int, str] = {
    mavlink.MAVLINK_MSG_ID_ATTITUDE: "SR_ATT_HZ",
    mavlink.MAVLINK_MSG_ID_ATTITUDE_QUATERNION: "SR_ATT_HZ",
    mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED: "SR_POS_HZ",
    mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: "SR_POS_HZ",
    mavlink.MAVLINK_MSG_ID_ATTITUDE_TARGET: "SR_EXT_HZ",
    mavlink.MAVLINK_MSG_ID_SERVO_OUTPUT_RAW: "SR_EXT_HZ",
    mavlink.MAVLINK_MSG_ID_PID_TUNING: "SR_EXT_HZ",  # only for the axes in GCS_PID_MASK
    mavlink.MAVLINK_MSG_ID_SYS_STATUS: "SR_STAT_HZ",
    mavlink.MAVLINK_MSG_ID_GPS_RAW_INT: "SR_STAT_HZ",
    mavlink.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: "SR_STAT_HZ",
    mavlink.MAVLINK_MSG_ID_RC_CHANNELS: "SR_RC_CHAN_HZ",
    mavlink.MAVLINK_MSG_ID_DEBUG_VECT: "SR_SIM_HZ",  # SIM_GUST: the gust on phi'', theta'', psi''
    mavlink.MAVLINK_MSG_ID_NAMED_VALUE_FLOAT: "SR_SIM_HZ",  # SIM_MASS: the current mass [kg]
}

# REQUEST_DATA_STREAM's MAV_DATA_STREAM_* groups -> the streams above that ArduPilot (GCS_MAVLink's
# STREAM_*_msgs tables) sends in that group; groups whose messages this SITL does not produce are empty.
# ATTITUDE_QUATERNION, ATTITUDE_TARGET, EXTENDED_SYS_STATE and the SIM_* truth are in no group there either.
DATA_STREAMS: dict[int, tuple[int, ...]] = {
    mavlink.MAV_DATA_STREAM_RAW_SENSORS: (),  # RAW_IMU, SCALED_PRESSURE ...
    mavlink.MAV_DATA_STREAM_EXTENDED_STATUS: (
        mavlink.MAVLINK_MSG_ID_SYS_STATUS,
        mavlink.MAVLINK_MSG_ID_GPS_RAW_INT,
    ),
    mavlink.MAV_DATA_STREAM_RC_CHANNELS: (
        mavlink.MAVLINK_MSG_ID_SERVO_OUTPUT_RAW,
        mavlink.MAVLINK_MSG_ID_RC_CHANNELS,
    ),
    mavlink.MAV_DATA_STREAM_RAW_CONTROLLER: (),  # SERVO_OUT (RC_CHANNELS_SCALED)
    mavlink.MAV_DATA_STREAM_POSITION: (
        mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT,
        mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED,
    ),
    mavlink.MAV_DATA_STREAM_EXTRA1: (mavlink.MAVLINK_MSG_ID_ATTITUDE, mavlink.MAVLINK_MSG_ID_PID_TUNING),
    mavlink.MAV_DATA_STREAM_EXTRA2: (),  # VFR_HUD
    mavlink.MAV_DATA_STREAM_EXTRA3: (),  # AHRS, SYSTEM_TIME, VIBRATION ...
}


class StreamLink(Protocol):
    """What the schedule keeps per output: SET_MESSAGE_INTERVAL overrides, REQUEST_DATA_STREAM rates and
    next due times [us]."""

    overrides: dict[int, int]  # msgid -> interval us, -1 = off (0 or absent: the stream default)
    stream_rates: dict[int, int]  # msgid -> interval us, -1 = off: its group's rate (absent: SR_*)
    next_due: dict[int, int]


L = TypeVar("L", bound=StreamLink)


class StreamSchedule:
    """Due streams per link on sim time; defaults follow the SR_*_HZ params as they change."""

    def __init__(self, params: ParamStore) -> None:
        self.params = params
        self._defaults: dict[int, int] = {}
        self._defaults_version = -1
        self._next_any = 0

    def reschedule(self) -> None:
        """An interval changed: look at every stream again on the next :meth:`due`."""
        self._next_any = 0

    def interval_us(self, link: StreamLink, msgid: int) -> int:
        """Current interval of a stream on a link [us]; -1 = off.

        SET_MESSAGE_INTERVAL's, else the link's REQUEST_DATA_STREAM rate of its group, else SR_*."""
        iv = link.overrides.get(msgid, 0)
        if iv != 0:
            return iv
        if link.stream_rates:
            iv = link.stream_rates.get(msgid, 0)
        return iv if iv != 0 else self._default_interval(msgid)

    def _default_interval(self, msgid: int) -> int:
        if self._defaults_version != self.params.version:
            self._defaults_version = self.params.version
            self._defaults = {}
            for mid, name in STREAM_GROUPS.items():
                hz = self.params[name]
                self._defaults[mid] = round(1e6 / hz) if hz > 0 else -1
            self._next_any = 0  # rates may have changed: re-evaluate at once
        return self._defaults[msgid]

    def due(self, links: Sequence[L], now_us: int) -> Iterator[tuple[L, int]]:
        """(link, msgid) of every stream due at ``now_us``, advancing its schedule (once per period: a
        stream that fell behind restarts from now instead of bursting)."""
        if now_us < self._next_any and self._defaults_version == self.params.version:
            return
        nxt = 1 << 62
        for link in links:
            due = link.next_due
            for msgid in STREAM_GROUPS:
                iv = self.interval_us(link, msgid)
                if iv < 0:
                    continue
                t = due.get(msgid, 0)
                if t - now_us > iv:  # scheduled at a slower rate than it has now (SR_* raised): due now
                    t = now_us
                if now_us >= t:
                    yield link, msgid
                    t += iv
                    if t <= now_us:
                        t = now_us + iv
                    due[msgid] = t
                nxt = min(nxt, t)
        self._next_any = nxt


def build_message(mav: Any, v: Vehicle, params: ParamStore, msgid: int) -> Any:
    """The message ``msgid`` with the vehicle's current state, encoded by ``mav``; None if not streamable."""
    if msgid == mavlink.MAVLINK_MSG_ID_ATTITUDE:
        return M.attitude(mav, v.snapshot())
    if msgid == mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED:
        return M.local_position_ned(mav, v.snapshot())
    if msgid == mavlink.MAVLINK_MSG_ID_ATTITUDE_QUATERNION:
        return M.attitude_quaternion(mav, v.snapshot())
    if msgid == mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT:
        return M.global_position_int(mav, v.snapshot())
    if msgid == mavlink.MAVLINK_MSG_ID_ATTITUDE_TARGET:
        return M.attitude_target(mav, v)
    if msgid == mavlink.MAVLINK_MSG_ID_SERVO_OUTPUT_RAW:
        return M.servo_output_raw(mav, v)
    if msgid == mavlink.MAVLINK_MSG_ID_PID_TUNING:
        return M.pid_tuning(mav, v, int(params["GCS_PID_MASK"]))
    if msgid == mavlink.MAVLINK_MSG_ID_SYS_STATUS:
        return M.sys_status(mav, v)
    if msgid == mavlink.MAVLINK_MSG_ID_GPS_RAW_INT:
        return M.gps_raw_int(mav, v.snapshot(), v.autopilot.position_ok())
    if msgid == mavlink.MAVLINK_MSG_ID_EXTENDED_SYS_STATE:
        return M.extended_sys_state(mav, v)
    if msgid == mavlink.MAVLINK_MSG_ID_RC_CHANNELS:
        return M.rc_channels(mav, v)
    if msgid == mavlink.MAVLINK_MSG_ID_HEARTBEAT:
        return M.heartbeat(mav, v.autopilot)
    if msgid == mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION:
        return M.autopilot_version(mav)
    if msgid == mavlink.MAVLINK_MSG_ID_HOME_POSITION:
        return M.home_position(mav, v.time_us)
    if msgid == mavlink.MAVLINK_MSG_ID_DEBUG_VECT:
        # Simulation truth in the paper's frame [rad/s^2]: what the gusts add to phi'', theta'', psi''.
        g = v.gust
        return mav.debug_vect_encode(b"SIM_GUST", v.time_us, g[0], g[1], g[2])
    if msgid == mavlink.MAVLINK_MSG_ID_NAMED_VALUE_FLOAT:
        return mav.named_value_float_encode((v.time_us // 1000) & 0xFFFFFFFF, b"SIM_MASS", v.mass_kg)
    return None
