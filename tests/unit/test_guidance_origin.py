"""Where the reference is flown from: the take-over point and heading (default) or the local origin."""

from __future__ import annotations

import math

import pytest

from a2cpid_mav.config import OuterLoopConfig, ReferenceConfig
from a2cpid_mav.daemon.frames import VehicleState
from a2cpid_mav.daemon.guidance import Guidance

# Hovering 4 m north, 1 m east, 15 m up, heading 1.5 rad (paper frame: y west, yaw about z up).
IN_THE_AIR = VehicleState(0, 0.0, 0.0, 1.5, 0.0, 0.0, 0.0, 4.0, -1.0, 15.0, 0.0, 0.0, 0.0)


def _setpoint(reference: ReferenceConfig, state: VehicleState, t_s: float = 0.0) -> tuple[float, ...]:
    guidance = Guidance(reference, OuterLoopConfig())
    guidance.anchor(state)
    attitude, _, (x_ref_m, y_ref_m) = guidance.attitude_reference(state, t_s, 0.01)
    return x_ref_m, y_ref_m, float(attitude[3]), float(attitude[2])


def test_by_default_the_shape_is_flown_from_where_control_was_taken() -> None:
    hover = ReferenceConfig(kind="hover", altitude_m=1.0, center_x_m=0.5, yaw_amplitude_rad=0.25)
    assert _setpoint(hover, IN_THE_AIR) == pytest.approx((4.5, -1.0, 16.0, 1.75))


def test_the_square_path_turns_around_the_takeover_point() -> None:
    square = ReferenceConfig(kind="square", amplitude_m=1.0, period_s=40.0, start_delay_s=0.0)
    x, y, z, _ = _setpoint(square, IN_THE_AIR, t_s=1.0)
    assert (x, y, z) == pytest.approx((5.0, -2.0, 16.0))


def test_home_flies_the_shape_in_the_local_frame() -> None:
    hover = ReferenceConfig(kind="hover", origin="home", altitude_m=1.0, yaw_amplitude_rad=0.25)
    x, y, z, yaw = _setpoint(hover, IN_THE_AIR)
    assert (x, y, z) == (0.0, 0.0, 1.0)
    assert yaw == pytest.approx(0.25)


def test_each_takeover_anchors_afresh() -> None:
    guidance = Guidance(ReferenceConfig(kind="hover", altitude_m=1.0), OuterLoopConfig())
    guidance.anchor(IN_THE_AIR)
    later = IN_THE_AIR._replace(x_m=-2.0, z_m=3.0, psi_rad=-math.pi / 2)
    guidance.anchor(later)
    attitude, _, xy = guidance.attitude_reference(later, 0.0, 0.01)
    assert xy == (-2.0, -1.0) and attitude[3] == 4.0 and attitude[2] == pytest.approx(-math.pi / 2)
