"""How old a telemetry sample is when it arrives, without a shared clock.

The vehicle stamps each sample with its own clock (time_boot_ms); the daemon notes when it arrives on
its monotonic clock. The smallest ``arrival - stamp`` of the samples of the last ``window_s`` is the
offset of a sample that travelled with (nearly) no delay, so ``arrival - stamp - offset`` is each
sample's age beyond the fastest one: a sample delayed in a buffer, a queue or a congested link shows up
as old, and so does every sample of a backlog that arrives at once after it. The window lets the
offset follow a vehicle clock that drifts against ours. A vehicle clock that runs faster than ours
(lock-step simulation) only lowers the offset: ages stay near zero. A vehicle clock that stood still
(a lock-step simulation waiting for its first command) looks like a delay, so the daemon resets the
estimate whenever it takes control.
"""

from __future__ import annotations

from collections import deque

__all__ = ["TelemetryAge"]


class TelemetryAge:
    """Age [s] of samples of one stream, from their stamps [ms] and arrival times [s]."""

    def __init__(self, window_s: float = 5.0) -> None:
        self.window_s = window_s
        # (arrival [s], offset [s]) with offsets rising from the front: the front is the window's minimum.
        self._offsets: deque[tuple[float, float]] = deque()

    def reset(self) -> None:
        """Forget the offset (after a vehicle restart, whose clock starts again at zero)."""
        self._offsets.clear()

    def age_s(self, stamp_ms: int, arrival_s: float) -> float:
        """The age of a sample stamped ``stamp_ms`` on the vehicle that arrived at ``arrival_s``."""
        offset = arrival_s - stamp_ms / 1000.0
        offsets = self._offsets
        while offsets and offsets[-1][1] >= offset:
            offsets.pop()
        offsets.append((arrival_s, offset))
        while offsets[0][0] < arrival_s - self.window_s:
            offsets.popleft()
        return offset - offsets[0][1]
