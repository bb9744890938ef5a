"""Tune mode's one-line status, printed every ``logging.status_interval_s``: how fast it tunes, what it
wrote, and where the performance guard stands on each axis (why nothing is written, often)."""

from __future__ import annotations

from a2cpid_mav.tune_mode.guard import PerformanceGuard
from a2cpid_mav.tune_mode.rate_model import RATE_AXES

__all__ = ["StatusClock", "tune_status_line"]


class StatusClock:
    """When a status line is due, every ``interval_s`` [s] (0: never), and the step rate since the last."""

    def __init__(self, interval_s: float, now_s: float, steps: int) -> None:
        self.interval_s = interval_s
        self._since = (now_s, steps)
        self._next_s = now_s + interval_s

    def due(self, now_s: float, steps: int) -> float | None:
        """The steps per second over the interval that just ended, or None if no line is due yet."""
        if self.interval_s <= 0.0 or now_s < self._next_s:
            return None
        then_s, then_steps = self._since
        self._since, self._next_s = (now_s, steps), now_s + self.interval_s
        return (steps - then_steps) / max(now_s - then_s, 1e-9)


def tune_status_line(rate_hz: float, steps: int, writes: int, guard: PerformanceGuard) -> str:
    """``rate_hz``: tuning steps per second over the interval; ``steps``, ``writes``: so far."""
    head = f"tuning {rate_hz:6.1f} Hz  steps {steps}  gain writes {writes}"
    if not guard.enabled:
        return f"{head}  guard off"
    return f"{head}  " + "  ".join(_axis(guard, axis, name) for axis, name in enumerate(RATE_AXES))


def _axis(guard: PerformanceGuard, axis: int, name: str) -> str:
    """The axis' trust, or that it is held at its originals until a window at them was loud enough to
    be its baseline; its windows so far (at the originals, better, worse, too quiet)."""
    windows = (
        f"windows: {guard.baseline_windows[axis]} originals, {guard.windows_better[axis]} better, "
        f"{guard.windows_worse[axis]} worse, {guard.windows_quiet[axis]} quiet"
    )
    if guard.baseline(axis) is None:
        return f"{name} held, no baseline ({windows})"
    return f"{name} trust {guard.trust[axis]:.2f} ({windows})"
