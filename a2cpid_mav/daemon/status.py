"""The daemon's one-line status, printed every ``logging.status_interval_s``, and the clock of such lines
(tune mode's too)."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

__all__ = ["StatusClock", "StatusFigures", "status_line"]


@dataclass(frozen=True)
class StatusFigures:
    """What one status line reports (over the last interval where it says so)."""

    phase: str
    link_state: str
    rate_hz: float  # control steps per second over the interval
    latency_us: Sequence[float]  # telemetry-in to command-out over the interval
    dynamic_gains: NDArray[np.float64]  # (axes, 3), the last period's
    steps: int  # all control periods, over every session of the state file
    bad_frames: int
    rejected: int  # telemetry refused by the gate
    late: int  # attitude samples too late to act on
    loss_fraction: float


def status_line(f: StatusFigures) -> str:
    lat = np.asarray(f.latency_us) if len(f.latency_us) else np.zeros(1)
    kd = f.dynamic_gains
    return (
        f"{f.phase:11s} link {f.link_state:10s} {f.rate_hz:6.1f} Hz"
        f"  latency med {np.median(lat):6.0f} us p99 {np.percentile(lat, 99):6.0f} us"
        f"  Kd_p roll {kd[0, 0]:+.3f} pitch {kd[1, 0]:+.3f} yaw {kd[2, 0]:+.3f} z {kd[3, 0]:+.3f}"
        f"  control steps {f.steps}  bad frames {f.bad_frames}  rejected {f.rejected}"
        f"  late {f.late}  loss {f.loss_fraction:.0%}"
    )


class StatusClock:
    """When a status line is due, every ``interval_s`` [s] (0: never), and the step rate since the last."""

    def __init__(self, interval_s: float, now_s: float, steps: int) -> None:
        self.interval_s = interval_s
        self._since = (now_s, steps)
        self._next_s = now_s + interval_s if interval_s > 0.0 else math.inf

    @property
    def next_s(self) -> float:
        """When the next line is due (inf: never)."""
        return self._next_s

    def due(self, now_s: float, steps: int) -> float | None:
        """The steps per second over the interval that just ended, or None if no line is due yet."""
        if self.interval_s <= 0.0 or now_s < self._next_s:
            return None
        then_s, then_steps = self._since
        self._since, self._next_s = (now_s, steps), now_s + self.interval_s
        return (steps - then_steps) / max(now_s - then_s, 1e-9)
