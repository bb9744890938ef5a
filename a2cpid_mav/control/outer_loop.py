"""The position outer loop of the paper: x, y PIDs with static gains give the desired pitch and roll.

In the paper's frame (z up), with the position error turned into the heading frame:
theta_d = PID_x(e_x), phi_d = -PID_y(e_y). Tilt is limited. Pure: dt comes in as ``dt_s``.
"""

from __future__ import annotations

import math

import numpy as np

from a2cpid_mav.control.pid import IncrementalPID, PidLimits

__all__ = ["PositionLoop"]


class PositionLoop:
    """Desired roll and pitch [rad] from the horizontal position error, static gains only."""

    def __init__(
        self, gains_x: tuple[float, float, float], gains_y: tuple[float, float, float], tilt_limit_rad: float
    ) -> None:
        limits = PidLimits(
            integral_limit=np.full(2, 1.0),
            output_limit=np.full(2, tilt_limit_rad),
            derivative_filter_s=np.zeros(2),
        )
        self.pid = IncrementalPID(np.array([gains_x, gains_y]), limits)
        self._no_dynamic_gains = np.zeros((2, 3))

    def reset(self) -> None:
        self.pid.reset()

    def attitude(
        self,
        target_xy_m: tuple[float, float],
        target_v_xy_m_s: tuple[float, float],
        xy_m: tuple[float, float],
        v_xy_m_s: tuple[float, float],
        yaw_rad: float,
        dt_s: float,
    ) -> tuple[float, float]:
        """(phi_d, theta_d) [rad] for the vehicle at ``xy_m``, moving at ``v_xy_m_s``, heading ``yaw_rad``."""
        c, s = math.cos(yaw_rad), math.sin(yaw_rad)

        def heading_frame(v: tuple[float, float]) -> tuple[float, float]:
            return (c * v[0] + s * v[1], -s * v[0] + c * v[1])

        reference = np.array(heading_frame(target_xy_m))
        measured = np.array(heading_frame(xy_m))
        errors = self.pid.errors(
            reference,
            measured,
            dt_s,
            measured_rate=np.array(heading_frame(v_xy_m_s)),
            reference_rate=np.array(heading_frame(target_v_xy_m_s)),
        )
        command = self.pid.output(errors, self._no_dynamic_gains).command
        return (-float(command[1]), float(command[0]))
