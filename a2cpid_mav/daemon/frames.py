"""MAVLink's NED / FRD telemetry in the paper's frame (x north, y west, z up; phi, theta, psi).

The paper's equations are written with z up: roll phi is the FRD roll, pitch theta and yaw psi are the
FRD pitch and yaw with their signs flipped, and y is west. Conversions happen here, once, at the edge.
"""

from __future__ import annotations

import math
from typing import NamedTuple

from a2cpid_mav.mavlink.telemetry import Attitude, LocalPositionNed

__all__ = ["VehicleState", "YawUnwrapper", "vehicle_state"]


class VehicleState(NamedTuple):
    """Attitude [rad], Euler-rate approximations [rad/s], position [m] and velocity [m/s], paper frame."""

    time_boot_ms: int
    phi_rad: float
    theta_rad: float
    psi_rad: float  # continuous (unwrapped)
    phi_rate_rad_s: float
    theta_rate_rad_s: float
    psi_rate_rad_s: float
    x_m: float
    y_m: float
    z_m: float
    vx_m_s: float
    vy_m_s: float
    vz_m_s: float


class YawUnwrapper:
    """Turns the wrapped yaw of telemetry into a continuous angle, so a PID never sees a 2 pi jump."""

    def __init__(self) -> None:
        self._last: float | None = None
        self._turns = 0

    def reset(self) -> None:
        self._last = None
        self._turns = 0

    def __call__(self, wrapped_rad: float) -> float:
        if self._last is not None:
            jump = wrapped_rad - self._last
            if jump > math.pi:
                self._turns -= 1
            elif jump < -math.pi:
                self._turns += 1
        self._last = wrapped_rad
        return wrapped_rad + 2.0 * math.pi * self._turns


def vehicle_state(attitude: Attitude, position: LocalPositionNed, unwrap_yaw: YawUnwrapper) -> VehicleState:
    """Combine one ATTITUDE and one LOCAL_POSITION_NED sample into the paper's frame."""
    return VehicleState(
        time_boot_ms=attitude.time_boot_ms,
        phi_rad=attitude.roll_rad,
        theta_rad=-attitude.pitch_rad,
        psi_rad=unwrap_yaw(-attitude.yaw_rad),
        phi_rate_rad_s=attitude.rollspeed_rad_s,
        theta_rate_rad_s=-attitude.pitchspeed_rad_s,
        psi_rate_rad_s=-attitude.yawspeed_rad_s,
        x_m=position.x_m,
        y_m=-position.y_m,
        z_m=-position.z_m,
        vx_m_s=position.vx_m_s,
        vy_m_s=-position.vy_m_s,
        vz_m_s=-position.vz_m_s,
    )
