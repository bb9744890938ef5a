"""From the four A2CPID outputs to the MAVLink command the autopilot understands.

``torque`` mode: u2, u3 [N], u4 [N m] and the vertical acceleration [m/s^2] become a normalised
SET_ACTUATOR_CONTROL_TARGET (roll, pitch, yaw in -1..1 in FRD, thrust 0..1). ``rates`` mode: the
attitude outputs are body-rate requests [rad/s] (paper frame, turned to FRD) and go out with the same
thrust in SET_ATTITUDE_TARGET (type_mask 128). Collective thrust is the nominal mass times gravity plus
the requested vertical acceleration, divided by the tilt: u1 = m (g + a_z) / (cos phi cos theta).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import NDArray

from a2cpid_mav.config import VehicleConfig
from a2cpid_mav.mavlink.codec import MavMessage
from a2cpid_mav.mavlink.messages import set_actuator_control_target, set_attitude_target_rates

__all__ = ["Actuation", "FullScales"]

# Below this tilt factor the thrust is not increased further (about 60 deg of combined tilt).
_MIN_TILT_FACTOR = 0.5


@dataclass(frozen=True)
class FullScales:
    """Physical value of a normalised 1.0 on each actuator input."""

    thrust_n: float
    roll_n: float
    pitch_n: float
    yaw_nm: float

    @classmethod
    def from_config(cls, vehicle: VehicleConfig) -> FullScales:
        return cls(
            vehicle.thrust_full_scale_n,
            vehicle.roll_torque_full_scale_n,
            vehicle.pitch_torque_full_scale_n,
            vehicle.yaw_torque_full_scale_nm,
        )


class Actuation:
    """Builds the command message of one control period."""

    def __init__(self, mode: Literal["rates", "torque"], vehicle: VehicleConfig, scales: FullScales) -> None:
        self.mode = mode
        self.mass_kg = vehicle.mass_kg
        self.gravity_m_s2 = vehicle.gravity_m_s2
        self.scales = scales

    def thrust(self, vertical_accel_m_s2: float, phi_rad: float, theta_rad: float) -> float:
        """Normalised collective thrust (0..1) for the requested vertical acceleration at this tilt."""
        tilt = max(math.cos(phi_rad) * math.cos(theta_rad), _MIN_TILT_FACTOR)
        thrust_n = self.mass_kg * (self.gravity_m_s2 + vertical_accel_m_s2) / tilt
        return float(min(max(thrust_n / self.scales.thrust_n, 0.0), 1.0))

    def message(
        self,
        command: NDArray[np.float64],
        phi_rad: float,
        theta_rad: float,
        target_system: int,
        target_component: int,
        time_boot_ms: int,
    ) -> MavMessage:
        """``command`` is the A2CPID output (roll, pitch, yaw, z) in the paper's frame."""
        roll, pitch, yaw, accel = command.tolist()  # Python floats, the same values
        thrust = self.thrust(accel, phi_rad, theta_rad)
        if self.mode == "torque":
            s = self.scales
            return set_actuator_control_target(
                time_boot_ms * 1000,
                target_system,
                target_component,
                roll=roll / s.roll_n,
                pitch=-pitch / s.pitch_n,
                yaw=-yaw / s.yaw_nm,
                thrust=thrust,
            )
        return set_attitude_target_rates(
            time_boot_ms,
            target_system,
            target_component,
            roll_rate_rad_s=roll,
            pitch_rate_rad_s=-pitch,
            yaw_rate_rad_s=-yaw,
            thrust=thrust,
        )
