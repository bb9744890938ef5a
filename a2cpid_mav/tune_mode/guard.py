"""The performance guard: an axis keeps its tuned gains only while it tracks better than the originals; pure.

The learner's update direction is not guaranteed (its gradient goes through the identifier's model of the
plant, which can be wrong), so what it proposes is checked against what matters, the rate-tracking error
on the vehicle. Per axis and per window of ``guard_window_s`` of vehicle time::

    J = sum (desired - achieved)^2 / sum desired^2        (rad/s)^2 / (rad/s)^2, dimensionless

the error energy per unit of reference energy: a linear loop's error grows with its reference, so J
compares windows in which the pilot asked for different rates fairly (a window whose RMS desired rate is
below ``guard_min_rate_rad_s`` is too quiet to compare, gust noise would dominate, and is skipped).

* The baseline of an axis is the mean J of its windows flown entirely with the original gains. Until it
  has one, the axis is held at its originals (nothing is written for it).
* Each window flown with changed gains is compared with the baseline: worse by more than
  ``guard_margin_pct`` halves the axis' trust t, better raises it by ``_RECOVER`` (at most 1).
* What is written is ``original + t (proposal - original)``: a distrusted axis steps back towards its
  originals through the writer's normal bounded steps, a trusted one follows the learner.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from a2cpid_mav.config.model import TuneConfig
from a2cpid_mav.tune_mode.rate_model import RATE_AXES

__all__ = ["PerformanceGuard"]

FloatArray = NDArray[np.float64]
_RECOVER = 0.25


class PerformanceGuard:
    """Per-axis windows of normalised tracking error, the originals' baseline and the trust (3,)."""

    def __init__(self, tune: TuneConfig) -> None:
        self.window_s = tune.guard_window_s
        self.min_rate_rad_s = tune.guard_min_rate_rad_s
        self.margin = tune.guard_margin_pct / 100.0
        self.trust = np.ones(3)
        self.baseline_sum = np.zeros(3)
        self.baseline_windows = np.zeros(3, dtype=np.int64)
        self.windows_worse = np.zeros(3, dtype=np.int64)
        self.windows_better = np.zeros(3, dtype=np.int64)
        self.windows_quiet = np.zeros(3, dtype=np.int64)  # too quiet to compare: skipped
        self._sum_e2 = np.zeros(3)
        self._sum_d2 = np.zeros(3)
        self._n = 0
        self._elapsed_s = 0.0
        self._all_original = np.ones(3, dtype=bool)

    @property
    def enabled(self) -> bool:
        return self.window_s > 0.0

    def baseline(self, axis: int) -> float | None:
        """Mean J of the axis' windows at the originals; None before the first one."""
        n = int(self.baseline_windows[axis])
        return float(self.baseline_sum[axis]) / n if n else None

    def update(
        self,
        errors_rad_s: FloatArray,
        desired_rad_s: FloatArray,
        dt_s: float,
        at_originals: NDArray[np.bool_],
    ) -> list[str]:
        """Add one frame (3,) flown with the gains ``at_originals`` (3,) says; the window's verdicts."""
        if not self.enabled:
            return []
        self._sum_e2 += np.square(errors_rad_s)
        self._sum_d2 += np.square(desired_rad_s)
        self._n += 1
        self._all_original &= at_originals
        self._elapsed_s += dt_s
        if self._elapsed_s < self.window_s:
            return []
        events = [e for axis in range(3) if (e := self._close(axis))]
        self._sum_e2[:] = 0.0
        self._sum_d2[:] = 0.0
        self._n = 0
        self._elapsed_s = 0.0
        self._all_original[:] = True
        return events

    def _close(self, axis: int) -> str:
        if self._sum_d2[axis] < self._n * self.min_rate_rad_s**2:
            self.windows_quiet[axis] += 1
            return ""  # too quiet to compare
        j = float(self._sum_e2[axis] / self._sum_d2[axis])
        name = RATE_AXES[axis]
        if self._all_original[axis]:
            self.baseline_sum[axis] += j
            self.baseline_windows[axis] += 1
            return ""
        base = self.baseline(axis)
        if base is None:
            return ""
        if j > base * (1.0 + self.margin):
            self.trust[axis] *= 0.5
            self.windows_worse[axis] += 1
            return (
                f"guard: {name} tracks worse than with the originals (J {j:.3g} vs {base:.3g}): "
                f"trust {self.trust[axis]:.2f}"
            )
        self.windows_better[axis] += 1
        self.trust[axis] = min(1.0, self.trust[axis] + _RECOVER)
        return ""

    def blend(self, proposals: FloatArray, originals: FloatArray) -> FloatArray:
        """The gains (3, 3) to write: per axis original + trust (proposal - original); originals until the
        axis has a baseline."""
        if not self.enabled:
            return proposals
        trust = np.where(self.baseline_windows > 0, self.trust, 0.0)[:, None]  # (3, 1)
        out: FloatArray = originals + trust * (proposals - originals)
        return out
