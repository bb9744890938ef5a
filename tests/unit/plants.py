"""A small plant for learner tests: the paper's roll channel, phi'' = (l / Jx) u + bias, sub-stepped."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

import numpy as np

from a2cpid_mav.config import Config
from a2cpid_mav.control.controller import A2CPIDController, ControlStep
from a2cpid_mav.control.learner import LearnStats

ROLL_GAIN = 0.23 / 7.5e-3  # l / Jx of the paper airframe, rad/s^2 per N


@dataclass
class RollRun:
    errors_rad: list[float] = field(default_factory=list)
    estimate_errors_rad: list[float] = field(default_factory=list)
    steps: list[ControlStep] = field(default_factory=list)
    learned: list[LearnStats | None] = field(default_factory=list)

    def rmse(self, start: int, stop: int | None = None) -> float:
        e = np.asarray(self.errors_rad[start:stop])
        return float(np.sqrt(np.mean(e**2)))

    def mean_estimate_error(self, start: int, stop: int | None = None) -> float:
        return float(np.mean(np.abs(self.estimate_errors_rad[start:stop])))


def roll_config(*, dynamic: bool = True, learn: bool = True, seed: int = 0) -> Config:
    """Defaults, but roll learns at the yaw default 1e-3: at the roll default 1e-4 the identifier needs
    far longer than a unit test's few thousand steps to fit."""
    base = Config()
    roll = dataclasses.replace(base.axes.roll, learning_rate=1e-3)
    return dataclasses.replace(
        base,
        axes=dataclasses.replace(base.axes, roll=roll),
        learner=dataclasses.replace(base.learner, dynamic_gains=dynamic, learn=learn, seed=seed),
    )


def fly_roll(config: Config, steps: int, *, bias_rad_s2: float = 1.0, dt_s: float = 0.01) -> RollRun:
    """Square-wave roll reference of ±0.1 rad (4 s period) against a constant disturbance torque."""
    controller = A2CPIDController(config)
    phi = rate = 0.0
    run = RollRun()
    for k in range(steps):
        reference = 0.1 if (k * dt_s) % 4.0 < 2.0 else -0.1
        step = controller.step(
            np.array([reference, 0.0, 0.0, 0.0]),
            np.array([phi, 0.0, 0.0, 0.0]),
            dt_s,
            np.array([rate, 0.0, 0.0, 0.0]),
        )
        learned = controller.learn_pending()  # as the daemon does, once the command is out
        if learned is not None:
            run.estimate_errors_rad.append(float(learned.estimate[0] - phi))
        for _ in range(10):
            rate += (ROLL_GAIN * step.command[0] + bias_rad_s2) * dt_s / 10
            phi += rate * dt_s / 10
        run.errors_rad.append(reference - phi)
        run.steps.append(step)
        run.learned.append(learned)
    return run
