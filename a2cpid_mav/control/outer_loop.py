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
        target, position = _heading_frame(target_xy_m, c, s), _heading_frame(xy_m, c, s)
        target_v, velocity = _heading_frame(target_v_xy_m_s, c, s), _heading_frame(v_xy_m_s, c, s)
        theta_d = self._command(0, target[0] - position[0], target_v[0] - velocity[0], dt_s)
        phi_d = -self._command(1, target[1] - position[1], target_v[1] - velocity[1], dt_s)
        return (phi_d, theta_d)

    def _command(self, axis: int, error: float, error_rate: float, dt_s: float) -> float:
        """One axis' PID output, clamped to the tilt limit, with IncrementalPID's anti-windup."""
        before = self._integral[axis]
        integral = min(max(before + error * dt_s, -INTEGRAL_LIMIT), INTEGRAL_LIMIT)
        kp, ki, kd = self.gains[axis]
        raw = kp * error + ki * integral + kd * error_rate
        command = min(max(raw, -self.tilt_limit_rad), self.tilt_limit_rad)
        if raw != command and _sign(error) == _sign(raw):
            integral = before  # saturated and pushing further: undo this period's integration
        self._integral[axis] = integral
        return command


def _heading_frame(v: tuple[float, float], c: float, s: float) -> tuple[float, float]:
    """``v`` turned into the heading frame (cos and sin of the heading given)."""
    return (c * v[0] + s * v[1], -s * v[0] + c * v[1])
