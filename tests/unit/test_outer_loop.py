"""The position loop's float implementation is IncrementalPID's law with static gains, to the last bit."""

from __future__ import annotations

import math

import numpy as np

from a2cpid_mav.control.outer_loop import INTEGRAL_LIMIT, PositionLoop
from a2cpid_mav.control.pid import IncrementalPID, PidLimits


def _reference_loop(gains: tuple[float, float, float], tilt: float) -> IncrementalPID:
    limits = PidLimits(np.full(2, INTEGRAL_LIMIT), np.full(2, tilt), np.zeros(2))
    return IncrementalPID(np.array([gains, gains]), limits)


def test_matches_incremental_pid_bit_for_bit_through_saturation_and_windup() -> None:
    rng = np.random.default_rng(3)
    gains, tilt, dt_s = (0.9, 0.4, 1.1), 0.35, 0.01
    loop, oracle = PositionLoop(gains, gains, tilt), _reference_loop(gains, tilt)
    saturated = 0
    for k in range(3000):
        # Slow wander plus jumps of several metres: the output saturates and the integral winds.
        target = (2.0 * math.sin(k / 300.0) + (3.0 if k % 700 < 50 else 0.0), float(rng.normal()))
        target_v = (float(rng.normal(0.0, 0.5)), float(rng.normal(0.0, 0.5)))
        xy = (float(rng.normal(0.0, 0.3)), float(rng.normal(0.0, 0.3)))
        v = (float(rng.normal(0.0, 0.5)), float(rng.normal(0.0, 0.5)))
        yaw = float(rng.uniform(-math.pi, math.pi))
        phi_d, theta_d = loop.attitude(target, target_v, xy, v, yaw, dt_s)

        c, s = math.cos(yaw), math.sin(yaw)

        def heading(p: tuple[float, float], c: float = c, s: float = s) -> np.ndarray:
            return np.array((c * p[0] + s * p[1], -s * p[0] + c * p[1]))

        errors = oracle.errors(
            heading(target), heading(xy), dt_s, measured_rate=heading(v), reference_rate=heading(target_v)
        )
        out = oracle.output(errors, np.zeros((2, 3)))
        saturated += int(not out.unsaturated.all())
        assert (phi_d, theta_d) == (-float(out.command[1]), float(out.command[0])), k
    assert saturated > 100  # the clamp and the anti-windup were exercised


def test_reset_forgets_the_integral() -> None:
    loop = PositionLoop((0.0, 1.0, 0.0), (0.0, 1.0, 0.0), 1.0)
    first = loop.attitude((1.0, 0.0), (0.0, 0.0), (0.0, 0.0), (0.0, 0.0), 0.0, 0.1)
    loop.attitude((1.0, 0.0), (0.0, 0.0), (0.0, 0.0), (0.0, 0.0), 0.0, 0.1)
    loop.reset()
    assert loop.attitude((1.0, 0.0), (0.0, 0.0), (0.0, 0.0), (0.0, 0.0), 0.0, 0.1) == first
