"""A2CPID on the autopilot's rate loop, per axis: the learner proposes ATC_RAT_*_{P,I,D}, pure math.

The controller of :mod:`a2cpid_mav.control` is reused with one axis per rate loop (roll, pitch, yaw; the
fourth, z, is inert): state s = achieved body rate [rad/s], reference = desired rate, error = desired -
achieved, command unit the autopilot's normalised torque. The static gains K_s are the autopilot's
original ATC_RAT gains, the dynamic domain K_dom a fraction of them, so the effective gains
max(K_s + K_d, 0) are rate-PID gains in the autopilot's own units.

The learner's PID does not fly: the autopilot's does, with the gains last written. So after each step
the command the learner remembers for its identifier (what drove the plant) is replaced by the output u
the autopilot reported (FF + P + I + D of PID_TUNING), and the identifier learns the real plant.
"""

from __future__ import annotations

import dataclasses
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from a2cpid_mav.config import AxesConfig, AxisConfig, Config, LearnerConfig, PidGains
from a2cpid_mav.config.model import TuneConfig
from a2cpid_mav.control.controller import A2CPIDController
from a2cpid_mav.tune_mode.rate_model import RateSample

__all__ = ["RateLoopTuner", "TunerStep", "rate_loop_config"]

FloatArray = NDArray[np.float64]


class TunerStep(NamedTuple):
    """One step: effective gains (3, 3) [P, I, D per roll, pitch, yaw], finite learner state."""

    gains: FloatArray
    finite: bool


def _band_pct(tune: TuneConfig, axis: int) -> float:
    if not tune.axes_mask & (1 << axis):
        return 0.0
    return tune.yaw_domain_pct if axis == 2 else tune.domain_pct


def rate_loop_config(originals: FloatArray, tune: TuneConfig, seed: int = 0) -> Config:
    """A :class:`Config` whose axes are the three rate loops around ``originals`` (3, 3), z inert."""

    def axis(k: int) -> AxisConfig:
        band = _band_pct(tune, k) / 100.0
        static = PidGains(*(float(g) for g in originals[k]))
        return AxisConfig(
            static=static,
            dynamic_domain=PidGains(*(band * float(g) for g in originals[k])),
            integral_limit=tune.integral_limit_rad,
            output_limit=1.0,  # normalised torque
            derivative_filter_s=tune.derivative_filter_s,
            state_scale=tune.state_scale_rad_s,
            command_scale=tune.command_scale,
            learning_rate=tune.learning_rate if band > 0 else 0.0,
            sigma_domain=tune.sigma_domain_rad_s,
        )

    inert = AxisConfig(static=PidGains(), dynamic_domain=PidGains(), learning_rate=0.0)
    base = Config()
    return dataclasses.replace(
        base,
        axes=AxesConfig(roll=axis(0), pitch=axis(1), yaw=axis(2), z=inert),
        learner=LearnerConfig(seed=seed),
        control=dataclasses.replace(base.control, mode="torque"),  # axes as given, no rate_axes swap
    )


class RateLoopTuner:
    """Batched A2CPID over the three rate loops; :meth:`step` once per PID_TUNING frame."""

    def __init__(self, originals: FloatArray, tune: TuneConfig, seed: int = 0) -> None:
        self.originals = np.asarray(originals, dtype=np.float64).reshape(3, 3)
        self.controller = A2CPIDController(rate_loop_config(self.originals, tune, seed))
        self.steps = 0

    def reset_loop(self) -> None:
        """Forget the loop history (after a gap), keep what was learned."""
        self.controller.reset_loop()

    def step(self, samples: tuple[RateSample, RateSample, RateSample], dt_s: float) -> TunerStep:
        """Learn from this frame and return the gains proposed for the next period."""
        reference = np.array([s.desired_rad_s for s in samples] + [0.0])  # (4,)
        measured = np.array([s.achieved_rad_s for s in samples] + [0.0])  # (4,)
        applied = np.array([s.output for s in samples] + [0.0])  # (4,) what the autopilot commanded
        c = self.controller
        result = c.step(reference, measured, dt_s)
        # The autopilot, not this controller, drove the plant: the identifier learns from its output.
        c.record_applied_command(applied)
        self.steps += 1
        gains = np.maximum(result.static_gains + result.dynamic_gains, 0.0)[:3]  # (3, 3)
        finite = bool(np.isfinite(gains).all() and np.isfinite(c.learner.params).all())
        return TunerStep(gains, finite)
