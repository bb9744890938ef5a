"""Where the vehicle should point: the reference trajectory through the position outer loop.

Gives the four attitude/altitude references A2CPID tracks (desired roll and pitch from the position
loop, yaw taken the short way round from the continuous yaw, altitude) and their rates.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from a2cpid_mav.config import OuterLoopConfig, ReferenceConfig
from a2cpid_mav.control.outer_loop import PositionLoop
from a2cpid_mav.control.references import Trajectory
from a2cpid_mav.daemon.frames import VehicleState

__all__ = ["Guidance"]

FloatArray = NDArray[np.float64]


class Guidance:
    """The trajectory of ``reference`` and the position loop of ``outer_loop``."""

    def __init__(self, reference: ReferenceConfig, outer_loop: OuterLoopConfig) -> None:
        self.trajectory = Trajectory(**{k: getattr(reference, k) for k in Trajectory.__dataclass_fields__})
        o = outer_loop
        self.position_loop = PositionLoop((o.kp, o.ki, o.kd), (o.kp, o.ki, o.kd), o.tilt_limit_rad)

    def reset(self) -> None:
        self.position_loop.reset()

    def attitude_reference(
        self, state: VehicleState, t_s: float, dt_s: float
    ) -> tuple[FloatArray, FloatArray, tuple[float, float]]:
        """References (roll, pitch, yaw, z), their rates, and the x-y setpoint at ``t_s`` of the run."""
        sp = self.trajectory.at(t_s)
        phi_d, theta_d = self.position_loop.attitude(
            (sp.x_m, sp.y_m),
            (sp.vx_m_s, sp.vy_m_s),
            (state.x_m, state.y_m),
            (state.vx_m_s, state.vy_m_s),
            state.psi_rad,
            dt_s,
        )
        yaw_ref = state.psi_rad + math.remainder(sp.yaw_rad - state.psi_rad, 2.0 * math.pi)
        reference = np.array([phi_d, theta_d, yaw_ref, sp.z_m])
        return reference, np.array([0.0, 0.0, 0.0, sp.vz_m_s]), (sp.x_m, sp.y_m)
