"""Position and heading references in the paper's frame (x north, y west, z up, yaw about z up).

Pure functions of time: ``Trajectory.at(t_s)`` gives the setpoint and its velocity. Shapes follow the
paper's scenarios: hover, a fixed waypoint, the square path at constant height (x and y square waves
a quarter period apart, yaw a square wave), a helix and a figure-eight.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal, NamedTuple

__all__ = ["REFERENCE_KINDS", "ReferenceKind", "Setpoint", "Trajectory"]

ReferenceKind = Literal["hover", "waypoint", "square", "helix", "figure_eight"]
REFERENCE_KINDS: tuple[ReferenceKind, ...] = ("hover", "waypoint", "square", "helix", "figure_eight")


class Setpoint(NamedTuple):
    """Where the vehicle should be [m, rad] and how fast that point moves [m/s]."""

    x_m: float
    y_m: float
    z_m: float
    yaw_rad: float
    vx_m_s: float = 0.0
    vy_m_s: float = 0.0
    vz_m_s: float = 0.0


def _square(t_s: float, period_s: float) -> float:
    """+1 for the first half of each period, -1 for the second."""
    return 1.0 if (t_s % period_s) < 0.5 * period_s else -1.0


@dataclass(frozen=True)
class Trajectory:
    """A reference of one ``kind``; the shape starts after ``start_delay_s`` of hover at the start point.

    center_*: the path's centre [m]; altitude_m: height above the take-off point [m]; amplitude_m:
    half-size of the square, radius of the helix, half-width of the figure-eight [m]; period_s: one
    lap [s]; yaw_amplitude_rad: the square path's yaw square wave [rad]; climb_rate_m_s: helix [m/s].
    """

    kind: ReferenceKind = "hover"
    center_x_m: float = 0.0
    center_y_m: float = 0.0
    altitude_m: float = 1.0
    amplitude_m: float = 1.0
    period_s: float = 20.0
    yaw_amplitude_rad: float = 0.0
    climb_rate_m_s: float = 0.0
    start_delay_s: float = 0.0

    def at(self, t_s: float) -> Setpoint:
        cx, cy, z = self.center_x_m, self.center_y_m, self.altitude_m
        if self.kind in {"hover", "waypoint"}:
            return Setpoint(cx, cy, z, self.yaw_amplitude_rad)
        tau = t_s - self.start_delay_s
        if tau < 0.0:
            return self._start()
        a, period = self.amplitude_m, self.period_s
        w = 2.0 * math.pi / period
        if self.kind == "square":
            return Setpoint(
                cx + a * _square(tau, period),
                cy + a * _square(tau - 0.25 * period, period),
                z,
                self.yaw_amplitude_rad * _square(tau, period),
            )
        if self.kind == "helix":
            return Setpoint(
                cx + a * math.cos(w * tau),
                cy + a * math.sin(w * tau),
                z + self.climb_rate_m_s * tau,
                0.0,
                -a * w * math.sin(w * tau),
                a * w * math.cos(w * tau),
                self.climb_rate_m_s,
            )
        # figure_eight: a Lissajous 1:2 curve through the centre.
        return Setpoint(
            cx + a * math.sin(w * tau),
            cy + 0.5 * a * math.sin(2.0 * w * tau),
            z,
            0.0,
            a * w * math.cos(w * tau),
            a * w * math.cos(2.0 * w * tau),
            0.0,
        )

    def _start(self) -> Setpoint:
        """The point where the shape begins (held during the start delay)."""
        start = Trajectory(**{**self.__dict__, "start_delay_s": 0.0}).at(0.0)
        return Setpoint(start.x_m, start.y_m, start.z_m, start.yaw_rad)
