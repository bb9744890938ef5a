"""Typed telemetry converted from pymavlink messages once, at the edge, and a gate that filters it.

Frames: ATTITUDE angles are Euler roll/pitch/yaw [rad] of the body FRD frame relative to local NED, body
rates about FRD axes [rad/s]; LOCAL_POSITION_NED is position [m] and velocity [m/s] in the vehicle's local
NED frame (z down, so altitude is ``-z_m``).

:class:`TelemetryGate` is what stands between the wire and the controller: only finite, plausible,
strictly newer samples from the one vehicle we talk to pass, and every reject is counted by reason.
"""

from __future__ import annotations

import enum
import math
from collections import Counter
from collections.abc import Mapping
from dataclasses import dataclass

from a2cpid_mav.mavlink.codec import MavMessage

__all__ = [
    "MAV_AUTOPILOT_INVALID",
    "MAV_MODE_FLAG_SAFETY_ARMED",
    "MAV_TYPE_GCS",
    "MAV_TYPE_ONBOARD_CONTROLLER",
    "Attitude",
    "Heartbeat",
    "LocalPositionNed",
    "RejectReason",
    "Telemetry",
    "TelemetryGate",
    "TelemetryLimits",
    "autopilot_name",
    "from_mavlink",
    "is_autopilot_heartbeat",
    "is_finite_sample",
    "within_limits",
]

MAV_TYPE_GCS = 6
MAV_TYPE_ONBOARD_CONTROLLER = 18
MAV_AUTOPILOT_INVALID = 8
MAV_MODE_FLAG_SAFETY_ARMED = 128


@dataclass(frozen=True)
class Attitude:
    """ATTITUDE (30): Euler angles [rad] and body FRD rates [rad/s] at ``time_boot_ms`` [ms since boot]."""

    time_boot_ms: int
    roll_rad: float
    pitch_rad: float
    yaw_rad: float
    rollspeed_rad_s: float
    pitchspeed_rad_s: float
    yawspeed_rad_s: float


@dataclass(frozen=True)
class LocalPositionNed:
    """LOCAL_POSITION_NED (32): position [m] and velocity [m/s] in local NED at ``time_boot_ms`` [ms]."""

    time_boot_ms: int
    x_m: float
    y_m: float
    z_m: float
    vx_m_s: float
    vy_m_s: float
    vz_m_s: float


@dataclass(frozen=True)
class Heartbeat:
    """HEARTBEAT (0) with its source ids; ``armed`` is base_mode's SAFETY_ARMED bit."""

    sysid: int
    compid: int
    type: int
    autopilot: int
    base_mode: int
    custom_mode: int
    system_status: int
    armed: bool


Telemetry = Attitude | LocalPositionNed | Heartbeat


def from_mavlink(msg: MavMessage) -> Telemetry | None:
    """Convert a pymavlink ATTITUDE, LOCAL_POSITION_NED or HEARTBEAT; ``None`` for any other type."""
    kind = msg.get_type()
    if kind == "ATTITUDE":
        return Attitude(
            int(msg.time_boot_ms),
            float(msg.roll),
            float(msg.pitch),
            float(msg.yaw),
            float(msg.rollspeed),
            float(msg.pitchspeed),
            float(msg.yawspeed),
        )
    if kind == "LOCAL_POSITION_NED":
        return LocalPositionNed(
            int(msg.time_boot_ms),
            float(msg.x),
            float(msg.y),
            float(msg.z),
            float(msg.vx),
            float(msg.vy),
            float(msg.vz),
        )
    if kind == "HEARTBEAT":
        base_mode = int(msg.base_mode)
        return Heartbeat(
            sysid=int(msg.get_srcSystem()),
            compid=int(msg.get_srcComponent()),
            type=int(msg.type),
            autopilot=int(msg.autopilot),
            base_mode=base_mode,
            custom_mode=int(msg.custom_mode),
            system_status=int(msg.system_status),
            armed=bool(base_mode & MAV_MODE_FLAG_SAFETY_ARMED),
        )
    return None


def is_autopilot_heartbeat(hb: Heartbeat) -> bool:
    """True for a flight controller's heartbeat: not a GCS, not an onboard computer, autopilot not INVALID."""
    return hb.autopilot != MAV_AUTOPILOT_INVALID and hb.type not in (
        MAV_TYPE_GCS,
        MAV_TYPE_ONBOARD_CONTROLLER,
    )


def autopilot_name(autopilot: int) -> str:
    """A heartbeat's autopilot type as MAVLink names it, with its number: ``MAV_AUTOPILOT_PX4 (12)``."""
    from pymavlink.dialects.v20 import ardupilotmega as mavlink2

    entry = mavlink2.enums["MAV_AUTOPILOT"].get(autopilot)
    return f"{entry.name} ({autopilot})" if entry is not None else f"autopilot type {autopilot}"


@dataclass(frozen=True)
class TelemetryLimits:
    """Plausibility limits; a sample beyond any of them is rejected as absurd.

    Attributes
    ----------
    max_angle_rad: bound on |roll|, |pitch|, |yaw| [rad] (pi plus float slack).
    max_rate_rad_s: bound on |body rate| [rad/s].
    max_position_m: bound on |x|, |y|, |z| [m].
    max_velocity_m_s: bound on |vx|, |vy|, |vz| [m/s].
    """

    max_angle_rad: float = math.pi + 1e-3
    max_rate_rad_s: float = 50.0
    max_position_m: float = 1e5
    max_velocity_m_s: float = 300.0


def is_finite_sample(sample: Attitude | LocalPositionNed) -> bool:
    """True when every float field of ``sample`` is finite (no NaN, no inf)."""
    return all(map(math.isfinite, _float_fields(sample)))


def _float_fields(sample: Attitude | LocalPositionNed) -> tuple[float, ...]:
    if isinstance(sample, Attitude):
        s = sample
        return (s.roll_rad, s.pitch_rad, s.yaw_rad, s.rollspeed_rad_s, s.pitchspeed_rad_s, s.yawspeed_rad_s)
    p = sample
    return (p.x_m, p.y_m, p.z_m, p.vx_m_s, p.vy_m_s, p.vz_m_s)


def within_limits(sample: Attitude | LocalPositionNed, limits: TelemetryLimits) -> bool:
    """True when ``sample`` is inside ``limits`` (assumes finite values)."""
    first, second = (
        (limits.max_angle_rad, limits.max_rate_rad_s)
        if isinstance(sample, Attitude)
        else (limits.max_position_m, limits.max_velocity_m_s)
    )
    values = _float_fields(sample)  # three of the first kind (angles, positions), three rates
    return max(map(abs, values[:3])) <= first and max(map(abs, values[3:])) <= second


class RejectReason(enum.Enum):
    """Why :class:`TelemetryGate` dropped a message."""

    WRONG_SOURCE = "wrong_source"
    NON_FINITE = "non_finite"
    ABSURD = "absurd"
    OUT_OF_ORDER = "out_of_order"


class TelemetryGate:
    """Pass only telemetry the controller may act on.

    A sample passes when it comes from ``target_system`` / ``target_component`` (component 0 accepts any
    component of that system), every value is finite, it is within ``limits``, and its ``time_boot_ms``
    is strictly newer than the last accepted sample of the same stream (duplicates and reordered UDP
    datagrams are dropped). Heartbeats from the target always pass (they carry no timestamp). Messages
    of other types return ``None`` without being counted.

    After a vehicle restart (see :class:`a2cpid_mav.mavlink.link.LinkMonitor`) call :meth:`reset`, or every
    sample of the new boot would be rejected as out of order.
    """

    def __init__(self, target_system: int, target_component: int, limits: TelemetryLimits | None = None):
        self.target_system = target_system
        self.target_component = target_component
        self.limits = limits if limits is not None else TelemetryLimits()
        self._last_ms: dict[type, int] = {}
        self._rejects: Counter[RejectReason] = Counter()
        self._accepted = 0

    def offer(self, msg: MavMessage, sample: Telemetry | None = None) -> Telemetry | None:
        """Check one message (converted here unless ``sample`` is its conversion already); the typed
        sample if it may be used, else ``None``."""
        if sample is None:
            sample = from_mavlink(msg)
        if sample is None:
            return None
        src_ok = msg.get_srcSystem() == self.target_system and self.target_component in (
            0,
            msg.get_srcComponent(),
        )
        if not src_ok:
            if not isinstance(sample, Heartbeat):  # a ground station's heartbeat is no telemetry refused
                self._reject(RejectReason.WRONG_SOURCE)
            return None
        if isinstance(sample, Heartbeat):
            self._accepted += 1
            return sample
        if not is_finite_sample(sample):
            self._reject(RejectReason.NON_FINITE)
            return None
        if not within_limits(sample, self.limits):
            self._reject(RejectReason.ABSURD)
            return None
        last = self._last_ms.get(type(sample))
        if last is not None and sample.time_boot_ms <= last:
            self._reject(RejectReason.OUT_OF_ORDER)
            return None
        self._last_ms[type(sample)] = sample.time_boot_ms
        self._accepted += 1
        return sample

    def reset(self) -> None:
        """Forget the per-stream timestamps (after a detected vehicle restart); counters are kept."""
        self._last_ms.clear()

    @property
    def accepted(self) -> int:
        """Number of samples passed so far."""
        return self._accepted

    @property
    def rejects(self) -> Mapping[RejectReason, int]:
        """Rejected samples by reason (a copy; reasons never seen are absent)."""
        return dict(self._rejects)

    def _reject(self, reason: RejectReason) -> None:
        self._rejects[reason] += 1
