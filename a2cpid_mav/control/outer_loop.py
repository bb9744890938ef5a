"""The position outer loop of the paper: x, y PIDs with static gains give the desired pitch and roll.

In the paper's frame (z up), with the position error turned into the heading frame:
theta_d = PID_x(e_x), phi_d = -PID_y(e_y). Tilt is limited. Pure: dt comes in as ``dt_s``.

The two axes run on Python floats: they have no dynamic gains, and numpy's per-call cost on
two-element arrays was a tenth of a lock-step control period. The law is :class:`IncrementalPID`'s
(measured-rate derivative, integral clamp, output clamp, the same anti-windup) and gives its results
to the last bit; ``tests/unit/test_outer_loop.py`` checks that against it.
"""

from __future__ import annotations

import math

__all__ = ["INTEGRAL_LIMIT", "PositionLoop"]

INTEGRAL_LIMIT = 1.0  # clamp on |integral of the position error| [m s]


def _sign(x: float) -> int:
    return (x > 0.0) - (x < 0.0)


class PositionLoop:
    """Desired roll and pitch [rad] from the horizontal position error, static gains only."""

    def __init__(
        self, gains_x: tuple[float, float, float], gains_y: tuple[float, float, float], tilt_limit_rad: float
    ) -> None:
        # Effective gains are never negative, as in IncrementalPID.
        self.gains = (tuple(max(g, 0.0) for g in gains_x), tuple(max(g, 0.0) for g in gains_y))
        self.tilt_limit_rad = tilt_limit_rad
        self._integral = [0.0, 0.0]

    def reset(self) -> None:
        self._integral = [0.0, 0.0]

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
        limit = self.tilt_limit_rad
        commands = []
        for axis in (0, 1):
            # Component ``axis`` of each vector turned into the heading frame.
            if axis == 0:
                reference = c * target_xy_m[0] + s * target_xy_m[1]
                measured = c * xy_m[0] + s * xy_m[1]
                reference_rate = c * target_v_xy_m_s[0] + s * target_v_xy_m_s[1]
                measured_rate = c * v_xy_m_s[0] + s * v_xy_m_s[1]
            else:
                reference = -s * target_xy_m[0] + c * target_xy_m[1]
                measured = -s * xy_m[0] + c * xy_m[1]
                reference_rate = -s * target_v_xy_m_s[0] + c * target_v_xy_m_s[1]
                measured_rate = -s * v_xy_m_s[0] + c * v_xy_m_s[1]
            error = reference - measured
            before = self._integral[axis]
            integral = min(max(before + error * dt_s, -INTEGRAL_LIMIT), INTEGRAL_LIMIT)
            kp, ki, kd = self.gains[axis]
            raw = kp * error + ki * integral + kd * (reference_rate - measured_rate)
            command = min(max(raw, -limit), limit)
            if raw != command and _sign(error) == _sign(raw):
                integral = before  # anti-windup: undo this period's integration
            self._integral[axis] = integral
            commands.append(command)
        return (-commands[1], commands[0])
