"""A scripted pilot: a ground station that flies the lock-step SITL with attitude references.

Composition-root code for tests and measurements (:mod:`.measure`): on the SITL's ground-station
output it arms in GUIDED_NOGPS, takes off, then flies hover and the square path as a pilot would with
the sticks, as SET_ATTITUDE_TARGET quaternion steps (thrust 0.5 = hold altitude, GUID_OPTIONS 0). In
lock-step each command advances the vehicle one period, so the pilot also drives simulated time,
paced at ``speed`` times real time. It records the rate-loop errors of every PID_TUNING it receives.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from a2cpid_mav.daemon.vehicle_setup import ARDUCOPTER_MODES
from a2cpid_mav.errors import LinkError
from a2cpid_mav.mavlink.codec import Codec, MavMessage
from a2cpid_mav.mavlink.connection import Connection
from a2cpid_mav.mavlink.exchange import RetryPolicy
from a2cpid_mav.mavlink.params import ParamReader, ParamSetTransaction
from a2cpid_mav.mavlink.telemetry import Heartbeat, from_mavlink
from a2cpid_mav.transport import open_transport
from a2cpid_mav.tune_mode.rate_model import rate_sample

__all__ = ["PilotRecord", "ScriptedPilot", "square_path"]

_TAKEOFF_S = 3.0
_STEP_RAD = math.radians(10.0)


def square_path(t_s: float, hover_s: float = 6.0) -> tuple[float, float, float, float]:
    """(roll, pitch, yaw offset [rad], thrust 0..1) of the script at flight time ``t_s``.

    Take-off (climb) for 3 s, hover until ``hover_s``, then the square path: each side a 10 degree tilt
    for 1.5 s (forward, right, back, left) followed by 1.5 s level, a 10 degree yaw step at each corner.
    """
    if t_s < _TAKEOFF_S:
        return 0.0, 0.0, 0.0, 0.7
    if t_s < hover_s:
        return 0.0, 0.0, 0.0, 0.5
    k, phase = divmod(t_s - hover_s, 3.0)
    side = int(k) % 4
    yaw = _STEP_RAD if side % 2 else 0.0
    if phase >= 1.5:
        return 0.0, 0.0, yaw, 0.5
    roll, pitch = ((0.0, -_STEP_RAD), (_STEP_RAD, 0.0), (0.0, _STEP_RAD), (-_STEP_RAD, 0.0))[side]
    return roll, pitch, yaw, 0.5


def _quaternion(roll: float, pitch: float, yaw: float) -> list[float]:
    cr, sr = math.cos(roll / 2), math.sin(roll / 2)
    cp, sp = math.cos(pitch / 2), math.sin(pitch / 2)
    cy, sy = math.cos(yaw / 2), math.sin(yaw / 2)
    return [
        cr * cp * cy + sr * sp * sy,
        sr * cp * cy - cr * sp * sy,
        cr * sp * cy + sr * cp * sy,
        cr * cp * sy - sr * sp * cy,
    ]


@dataclass
class PilotRecord:
    """Rate errors (desired - achieved, rad/s) per axis with their vehicle time [s]."""

    errors: list[list[tuple[float, float]]] = field(default_factory=lambda: [[], [], []])

    def rmse(self, from_s: float, to_s: float = math.inf) -> tuple[float, float, float]:
        out = []
        for series in self.errors:
            sel = [e for t, e in series if from_s <= t < to_s]
            out.append(math.sqrt(sum(e * e for e in sel) / len(sel)) if sel else math.nan)
        return out[0], out[1], out[2]


class ScriptedPilot:
    """The ground station on ``port`` (the SITL's ``--out udpin:127.0.0.1:PORT``)."""

    def __init__(self, port: int) -> None:
        self.conn = Connection(
            open_transport(f"udpout:127.0.0.1:{port}"), Codec(255, 190), adopt_vehicle_sysid=False
        )
        self.record = PilotRecord()
        self.heartbeat: Heartbeat | None = None
        self.time_ms = 0
        self.yaw0 = 0.0
        self._seen: set[tuple[int, int]] = set()

    def hello(self, timeout_s: float = 15.0) -> None:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            self.conn.send(mavlink2.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3))
            try:
                self.heartbeat = self.conn.wait_heartbeat(1.0)
                return
            except LinkError:
                continue
        raise LinkError("the SITL never answered the scripted pilot")

    def _target(self) -> tuple[int, int]:
        assert self.conn.target_system is not None and self.conn.target_component is not None
        return self.conn.target_system, self.conn.target_component

    def set_param(self, name: str, value: float, param_type: int) -> None:
        self.conn.run(ParamSetTransaction(*self._target(), name, value, param_type=param_type), 10.0)

    def read_param(self, name: str) -> float:
        while self.conn.poll(0.0):
            pass  # old echoes would answer the read
        return float(self.conn.run(ParamReader(*self._target(), name, RetryPolicy(0.3, 5)), 10.0).value)

    def prepare(self, rate_hz: float = 100.0) -> None:
        """PID_TUNING on all axes, streams at ``rate_hz`` on this link, GUIDED_NOGPS, armed."""
        self.set_param("GCS_PID_MASK", 7.0, mavlink2.MAV_PARAM_TYPE_INT32)
        for msg_id in (mavlink2.MAVLINK_MSG_ID_ATTITUDE, mavlink2.MAVLINK_MSG_ID_PID_TUNING):
            self.conn.command(mavlink2.MAV_CMD_SET_MESSAGE_INTERVAL, [float(msg_id), 1e6 / rate_hz])
        self.set_mode("GUIDED_NOGPS")
        self.conn.command(mavlink2.MAV_CMD_COMPONENT_ARM_DISARM, [1.0])

    def set_mode(self, name: str) -> None:
        self.conn.command(mavlink2.MAV_CMD_DO_SET_MODE, [1.0, float(ARDUCOPTER_MODES[name])])

    def fly(
        self,
        duration_s: float,
        *,
        speed: float = 3.0,
        script: Callable[[float], tuple[float, float, float, float]] = square_path,
        stop: Callable[[float], bool] = lambda _t: False,
    ) -> float:
        """Fly ``script`` for ``duration_s`` of vehicle time (or until ``stop(t)``); the time flown [s]."""
        wall0, t0_ms = time.monotonic(), None
        t_s = 0.0
        while t_s < duration_s and not stop(t_s):
            roll, pitch, yaw, thrust = script(t_s)
            msg = mavlink2.MAVLink_set_attitude_target_message(
                self.time_ms,
                *self._target(),
                0,
                _quaternion(roll, pitch, self.yaw0 + yaw),
                0.0,
                0.0,
                0.0,
                thrust,
            )
            before = self.time_ms
            self.conn.send(msg)
            deadline = time.monotonic() + 0.5
            while self.time_ms == before and time.monotonic() < deadline:
                for m in self.conn.poll(0.05):
                    self._observe(m, t0_ms)
            if t0_ms is None:
                t0_ms = self.time_ms
            t_s = (self.time_ms - t0_ms) / 1000.0
            ahead = wall0 + t_s / speed - time.monotonic()
            if ahead > 0:
                time.sleep(ahead)  # pacing, not synchronisation: the lock-step clock is the command stream
        return t_s

    def _observe(self, msg: MavMessage, t0_ms: int | None) -> None:
        sample = from_mavlink(msg)
        if isinstance(sample, Heartbeat) and sample.compid == 1:
            self.heartbeat = sample
        mid = msg.get_msgId()
        if mid == mavlink2.MAVLINK_MSG_ID_ATTITUDE:
            if self.time_ms == 0:
                self.yaw0 = float(msg.yaw)
            self.time_ms = max(self.time_ms, int(msg.time_boot_ms))
        rate = rate_sample(msg)
        if rate is not None and t0_ms is not None and (self.time_ms, rate.axis) not in self._seen:
            self._seen.add((self.time_ms, rate.axis))
            self.record.errors[rate.axis].append(((self.time_ms - t0_ms) / 1000.0, rate.error_rad_s))

    def close(self) -> None:
        self.conn.close()
