"""Tune mode's one-line status, printed every ``logging.status_interval_s``: how fast it tunes, what it
wrote, and where the performance guard stands on each axis (why nothing is written, often)."""

from __future__ import annotations

from a2cpid_mav.tune_mode.guard import PerformanceGuard
from a2cpid_mav.tune_mode.rate_model import RATE_AXES

__all__ = ["tune_status_line"]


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
