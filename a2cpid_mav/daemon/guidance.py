"""Where the vehicle should point: the reference trajectory through the position outer loop.

Gives the four attitude/altitude references A2CPID tracks (desired roll and pitch from the position
loop, yaw taken the short way round from the continuous yaw, altitude) and their rates. The trajectory
is flown from an origin: with ``reference.origin: takeover`` the vehicle's position and heading when
control (re)starts, so a vehicle handed over in the air flies its shape from there instead of heading
for the shape's place in the local frame; with ``home`` the local frame's origin.
"""

from __future__ import annotations

import math
from typing import NamedTuple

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
        self._from_takeover = reference.origin == "takeover"
        self.origin = _Origin()

    def reset(self) -> None:
        self.position_loop.reset()

    def anchor(self, state: VehicleState) -> None:
        """Control (re)starts at ``state``: with ``reference.origin: takeover`` the trajectory is flown
        from its position and heading from now on."""
        if self._from_takeover:
            self.origin = _Origin(state.x_m, state.y_m, state.z_m, state.psi_rad)

    def attitude_reference(
        self, state: VehicleState, t_s: float, dt_s: float
    ) -> tuple[FloatArray, FloatArray, tuple[float, float]]:
        """References (roll, pitch, yaw, z), their rates, and the x-y setpoint at ``t_s`` of the run."""
        sp = self.trajectory.at(t_s)
        o = self.origin
        x_ref_m, y_ref_m = o.x_m + sp.x_m, o.y_m + sp.y_m
        phi_d, theta_d = self.position_loop.attitude(
            (x_ref_m, y_ref_m),
            (sp.vx_m_s, sp.vy_m_s),
            (state.x_m, state.y_m),
            (state.vx_m_s, state.vy_m_s),
            state.psi_rad,
            dt_s,
        )
        yaw_ref = state.psi_rad + math.remainder(o.psi_rad + sp.yaw_rad - state.psi_rad, 2.0 * math.pi)
        reference = np.array([phi_d, theta_d, yaw_ref, o.z_m + sp.z_m])
        return reference, np.array([0.0, 0.0, 0.0, sp.vz_m_s]), (x_ref_m, y_ref_m)


class _Origin(NamedTuple):
    """Where the trajectory is flown from, in the local frame [m, rad]."""

    x_m: float = 0.0
    y_m: float = 0.0
    z_m: float = 0.0
    psi_rad: float = 0.0
