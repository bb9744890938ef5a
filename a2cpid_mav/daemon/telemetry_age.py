"""How old a telemetry sample is when it arrives, without a shared clock.

The vehicle stamps each sample with its own clock (time_boot_ms); the daemon notes when it arrives on
its monotonic clock. The smallest ``arrival - stamp`` seen so far is the offset of a sample that
travelled with (nearly) no delay, so ``arrival - stamp - offset`` is each sample's age beyond the
fastest one: a sample delayed in a buffer, a queue or a congested link shows up as old. A vehicle
clock that runs faster than ours (lock-step simulation) only lowers the offset: ages stay near zero.
A vehicle clock that stood still (a lock-step simulation waiting for its first command) looks like a
delay, so the daemon resets the estimate whenever it takes control.
"""

from __future__ import annotations

__all__ = ["TelemetryAge"]


class TelemetryAge:
    """Age [s] of samples of one stream, from their stamps [ms] and arrival times [s]."""

    def __init__(self) -> None:
        self._offset_s: float | None = None

    def reset(self) -> None:
        """Forget the offset (after a vehicle restart, whose clock starts again at zero)."""
        self._offset_s = None

    def age_s(self, stamp_ms: int, arrival_s: float) -> float:
        """The age of a sample stamped ``stamp_ms`` on the vehicle that arrived at ``arrival_s``."""
        offset = arrival_s - stamp_ms / 1000.0
        if self._offset_s is None or offset < self._offset_s:
            self._offset_s = offset
        return offset - self._offset_s
