"""MAVLink message builders: the only place where the paper frame meets NED/FRD.

Paper frame: x north, y west, z up; phi, theta, psi. On the wire::

    LOCAL_POSITION_NED  x = x,  y = -y,  z = -z   (velocities likewise)
    ATTITUDE            roll = phi, pitch = -theta, yaw = -psi   (principal ranges, see attitude_rpy)
    GLOBAL_POSITION_INT hdg = ATTITUDE's yaw in centidegrees 0..35999
    rates               rollspeed = phi', pitchspeed = -theta', yawspeed = -psi'
"""

from __future__ import annotations

import math
from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from .autopilot import Autopilot
from .vehicle import Snapshot, Vehicle
from .wire import pack, pack_fields

__all__ = [
    "CAPABILITIES",
    "HOME_ALT_M",
    "HOME_LAT_DEG",
    "HOME_LON_DEG",
    "attitude",
    "attitude_quaternion",
    "attitude_rpy",
    "attitude_target",
    "autopilot_version",
    "euler_to_quat",
    "extended_sys_state",
    "global_position_int",
    "heartbeat",
    "home_position",
    "local_position_ned",
    "pid_tuning",
    "rc_channels",
    "servo_output_raw",
    "sys_status",
    "wrap_pi",
]

_ATT = mavlink.MAVLink_attitude_message
_LPOS = mavlink.MAVLink_local_position_ned_message
_AQ = mavlink.MAVLink_attitude_quaternion_message
_GPI = mavlink.MAVLink_global_position_int_message

HOME_LAT_DEG = -35.363262  # ArduPilot's default SITL home (CMAC), for ground stations' maps
HOME_LON_DEG = 149.165237
HOME_ALT_M = 584.0
_EARTH_R_M = 6_378_137.0

CAPABILITIES = (
    mavlink.MAV_PROTOCOL_CAPABILITY_MAVLINK2
    | mavlink.MAV_PROTOCOL_CAPABILITY_SET_ATTITUDE_TARGET
    | mavlink.MAV_PROTOCOL_CAPABILITY_MISSION_INT
    | mavlink.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
    | mavlink.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST
)
_SENSORS = (
    mavlink.MAV_SYS_STATUS_SENSOR_3D_GYRO
    | mavlink.MAV_SYS_STATUS_SENSOR_3D_ACCEL
    | mavlink.MAV_SYS_STATUS_SENSOR_3D_MAG
    | mavlink.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE
    | mavlink.MAV_SYS_STATUS_SENSOR_ANGULAR_RATE_CONTROL
    | mavlink.MAV_SYS_STATUS_SENSOR_ATTITUDE_STABILIZATION
    | mavlink.MAV_SYS_STATUS_SENSOR_YAW_POSITION
    | mavlink.MAV_SYS_STATUS_SENSOR_Z_ALTITUDE_CONTROL
    | mavlink.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS
    | mavlink.MAV_SYS_STATUS_SENSOR_GPS  # it reports a global position (GLOBAL_POSITION_INT)
    | mavlink.MAV_SYS_STATUS_PREARM_CHECK
)
# No fence is present or enabled, but its health bit is set, as ArduPilot sets it whenever no fence is
# breached: a ground station reads a clear bit as a breach (MAVProxy says "fence breach" on connect).
# The pre-arm bit is healthy while the pre-arm checks pass (MAVSDK's is_armable reads it).
_SENSORS_HEALTHY = _SENSORS | mavlink.MAV_SYS_STATUS_GEOFENCE


def wrap_pi(a: float) -> float:
    return (a + math.pi) % (2.0 * math.pi) - math.pi


_PI = math.pi
_HALF_PI = 0.5 * math.pi


def attitude_rpy(phi: float, theta: float, psi: float) -> tuple[float, float, float]:
    """FRD (roll, pitch, yaw) of the paper-frame Euler angles in MAVLink's principal ranges.

    Roll and yaw -pi..pi, pitch -pi/2..pi/2 (as ArduPilot's and as the ZYX angles of ATTITUDE_QUATERNION):
    the plant integrates Euler angles, which after a flip read 2 pi (or theta beyond 90 deg) for the same
    rotation.
    """
    if -_PI <= phi <= _PI and -_HALF_PI <= theta <= _HALF_PI:
        return phi, -theta, wrap_pi(-psi)
    if math.cos(theta) < 0.0:  # the same rotation as (phi + pi, pi - theta, psi + pi)
        phi, theta, psi = phi + _PI, _PI - theta, psi + _PI
    return wrap_pi(phi), -wrap_pi(theta), wrap_pi(-psi)


def euler_to_quat(roll: float, pitch: float, yaw: float) -> tuple[float, float, float, float]:
    """ZYX Euler angles -> unit quaternion (w, x, y, z), the MAVLink convention."""
    cr, sr = math.cos(roll / 2), math.sin(roll / 2)
    cp, sp = math.cos(pitch / 2), math.sin(pitch / 2)
    cy, sy = math.cos(yaw / 2), math.sin(yaw / 2)
    return (
        cr * cp * cy + sr * sp * sy,
        sr * cp * cy - cr * sp * sy,
        cr * sp * cy + sr * cp * sy,
        cr * cp * sy - sr * sp * cy,
    )


def heartbeat(mav: Any, ap: Autopilot) -> bytes:
    base = mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | (mavlink.MAV_MODE_FLAG_SAFETY_ARMED if ap.armed else 0)
    status = mavlink.MAV_STATE_ACTIVE if ap.armed else mavlink.MAV_STATE_STANDBY
    return pack(
        mav,
        mav.heartbeat_encode(
            mavlink.MAV_TYPE_QUADROTOR, mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA, base, int(ap.mode), status
        ),
    )


def attitude(mav: Any, s: Snapshot) -> bytes:
    roll, pitch, yaw = attitude_rpy(s.phi, s.theta, s.psi)
    return pack_fields(
        mav, _ATT, (s.time_us // 1000) & 0xFFFFFFFF, roll, pitch, yaw, s.dphi, -s.dtheta, -s.dpsi
    )


def attitude_quaternion(mav: Any, s: Snapshot) -> bytes:
    q = euler_to_quat(s.phi, -s.theta, -s.psi)
    return pack_fields(
        mav, _AQ, (s.time_us // 1000) & 0xFFFFFFFF, *q, s.dphi, -s.dtheta, -s.dpsi, 0.0, 0.0, 0.0, 0.0
    )


def local_position_ned(mav: Any, s: Snapshot) -> bytes:
    return pack_fields(mav, _LPOS, (s.time_us // 1000) & 0xFFFFFFFF, s.x, -s.y, -s.z, s.vx, -s.vy, -s.vz)


def _lat_lon_e7(s: Snapshot) -> tuple[int, int]:
    """The vehicle's latitude and longitude [degE7] around home (x north, y west [m])."""
    lat = HOME_LAT_DEG + math.degrees(s.x / _EARTH_R_M)
    lon = HOME_LON_DEG + math.degrees(-s.y / (_EARTH_R_M * math.cos(math.radians(HOME_LAT_DEG))))
    return round(lat * 1e7), round(lon * 1e7)


def global_position_int(mav: Any, s: Snapshot) -> bytes:
    _, _, yaw = attitude_rpy(s.phi, s.theta, s.psi)
    return pack_fields(
        mav,
        _GPI,
        (s.time_us // 1000) & 0xFFFFFFFF,
        *_lat_lon_e7(s),
        round((HOME_ALT_M + s.z) * 1000.0),
        round(s.z * 1000.0),
        _i16(s.vx * 100.0),
        _i16(-s.vy * 100.0),
        _i16(-s.vz * 100.0),
        _heading_cdeg(yaw),
    )


def gps_raw_int(mav: Any, s: Snapshot, fix: bool = True) -> bytes:
    """GPS_RAW_INT (24): a 3D fix of 10 satellites at the vehicle's position (what ground stations and
    MAVSDK's gps_info show as GPS lock), ground speed and course over ground; without ``fix``
    (SIM_GPS_DISABLE), no fix and no satellites."""
    if not fix:
        return pack(mav, mav.gps_raw_int_encode(
            s.time_us, mavlink.GPS_FIX_TYPE_NO_FIX, 0, 0, 0, 65535, 65535, 0, 65535, 0,
        ))  # fmt: skip
    north, east = s.vx, -s.vy
    course = _heading_cdeg(math.atan2(east, north)) if math.hypot(north, east) > 0.2 else 65535  # unknown
    return pack(mav, mav.gps_raw_int_encode(
        s.time_us, mavlink.GPS_FIX_TYPE_3D_FIX, *_lat_lon_e7(s),
        round((HOME_ALT_M + s.z) * 1000.0), 80, 120, min(round(math.hypot(north, east) * 100.0), 65534),
        course, 10,
    ))  # fmt: skip


def _heading_cdeg(yaw_rad: float) -> int:
    """MAVLink heading [cdeg, 0..35999, north 0, east 9000] of an FRD yaw [rad]."""
    return round(math.degrees(yaw_rad) % 360.0 * 100.0) % 36000


def _i16(v: float) -> int:
    return max(-32768, min(32767, round(v)))


def home_position(mav: Any, time_us: int) -> bytes:
    return pack(mav, mav.home_position_encode(
        round(HOME_LAT_DEG * 1e7), round(HOME_LON_DEG * 1e7), round(HOME_ALT_M * 1000.0),
        0.0, 0.0, 0.0, (1.0, 0.0, 0.0, 0.0), 0.0, 0.0, 0.0, time_us,
    ))  # fmt: skip


def sys_status(mav: Any, v: Vehicle) -> bytes:
    healthy = _SENSORS_HEALTHY
    if v.autopilot.prearm_failure():
        healthy &= ~mavlink.MAV_SYS_STATUS_PREARM_CHECK
    if not v.autopilot.position_ok():
        healthy &= ~mavlink.MAV_SYS_STATUS_SENSOR_GPS
    sensors = (_SENSORS, _SENSORS, healthy)  # present, enabled, healthy
    return pack(mav, mav.sys_status_encode(*sensors, 0, 12600, -1, 100, 0, 0, 0, 0, 0, 0))


def extended_sys_state(mav: Any, v: Vehicle) -> bytes:
    if v.autopilot.takeoff_z is not None and v.autopilot.armed:
        landed = mavlink.MAV_LANDED_STATE_TAKEOFF  # climbing to a NAV_TAKEOFF altitude
    elif v.landed:
        landed = mavlink.MAV_LANDED_STATE_ON_GROUND
    elif v.autopilot.landing():
        landed = mavlink.MAV_LANDED_STATE_LANDING
    else:
        landed = mavlink.MAV_LANDED_STATE_IN_AIR
    return pack(mav, mav.extended_sys_state_encode(mavlink.MAV_VTOL_STATE_UNDEFINED, landed))


def attitude_target(mav: Any, v: Vehicle) -> bytes:
    ap = v.autopilot
    phi, theta, psi = ap.target_angles
    p, q, r = ap.target_rates
    quat = euler_to_quat(phi, -theta, -psi)
    return pack(
        mav, mav.attitude_target_encode((v.time_us // 1000) & 0xFFFFFFFF, 0, quat, p, -q, -r, ap.last.thrust)
    )


def servo_output_raw(mav: Any, v: Vehicle) -> bytes:
    """PWM 1000..2000 proportional to rotor thrust (Omega^2 / Omega_max^2); motors in paper order 1..4."""
    m = v.motors
    pwm = [1000 + round(1000.0 * min(o * o / m.w2_max, 1.0)) for o in m.omega]
    return pack(mav, mav.servo_output_raw_encode(v.time_us & 0xFFFFFFFF, 0, *pwm, 0, 0, 0, 0))


def pid_tuning(mav: Any, v: Vehicle, mask: int) -> list[bytes]:
    """ArduPilot-style PID_TUNING per axis in `mask` (1 roll, 2 pitch, 4 yaw).

    Rates in deg/s, terms normalised, FRD signs (pitch and yaw negated from the paper's).
    """
    out = []
    for k, sign in enumerate((1.0, -1.0, -1.0)):
        if mask & (1 << k):
            pid = v.autopilot.pids[k]
            msg = mav.pid_tuning_encode(
                k + 1, sign * math.degrees(pid.target), sign * math.degrees(pid.actual), 0.0,
                sign * pid.p_term, sign * pid.integ, sign * pid.d_term,
            )  # fmt: skip
            out.append(pack(mav, msg))
    return out


def rc_channels(mav: Any, v: Vehicle) -> bytes:
    """RC_CHANNELS (65): the 16 channels the vehicle sees (radio or override) [us], rssi SIM_RC_RSSI."""
    chans = v.rc.channels(v.time_us)
    return pack(mav, mav.rc_channels_encode(
        (v.time_us // 1000) & 0xFFFFFFFF, len(chans), *chans, 0xFFFF, 0xFFFF, int(v.params["SIM_RC_RSSI"]),
    ))  # fmt: skip


def autopilot_version(mav: Any) -> bytes:
    # flight_sw_version 4.5.0 official (major << 24 | minor << 16 | patch << 8 | type 255)
    msg = mav.autopilot_version_encode(
        CAPABILITIES, (4 << 24) | (5 << 16) | 255, 0, 0, 0, [0] * 8, [0] * 8, [0] * 8, 0, 0, 0x5A2C_01D0
    )
    return pack(mav, msg)
