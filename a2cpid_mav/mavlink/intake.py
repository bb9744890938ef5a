"""One vehicle's incoming messages, checked: what the daemon and tune mode act on.

The :class:`~a2cpid_mav.mavlink.telemetry.TelemetryGate` decides what may be used, the
:class:`~a2cpid_mav.mavlink.link.LinkMonitor` hears every attitude or position sample of the vehicle's
own component (restart detection; only an attitude the gate passed keeps the link up: control runs on
attitude) and every heartbeat, and an
optional
:class:`~a2cpid_mav.mavlink.link.LinkQuality` follows the vehicle's sequence numbers (packet loss).
Pure: the caller passes the time.
"""

from __future__ import annotations

from a2cpid_mav.mavlink.codec import MavMessage
from a2cpid_mav.mavlink.link import LinkMonitor, LinkQuality
from a2cpid_mav.mavlink.telemetry import (
    Attitude,
    Heartbeat,
    LocalPositionNed,
    Telemetry,
    TelemetryGate,
    from_mavlink,
)

__all__ = ["TelemetryIntake"]


class TelemetryIntake:
    """Feeds every message to the monitor and the gate; :meth:`offer` returns what passed."""

    def __init__(self, monitor: LinkMonitor, quality: LinkQuality | None = None) -> None:
        self.monitor = monitor
        self.quality = quality
        self.gate: TelemetryGate | None = None  # set by start(): nothing passes before the vehicle is known

    def start(self, heartbeat: Heartbeat, now_s: float) -> None:
        """The vehicle is the sender of ``heartbeat``: accept its telemetry from now on."""
        self.gate = TelemetryGate(heartbeat.sysid, heartbeat.compid)
        self.monitor.on_heartbeat(now_s)

    def offer(self, msg: MavMessage, now_s: float) -> Telemetry | None:
        """The sample of ``msg`` if the gate passes it (a heartbeat only from the vehicle's own
        component), else None. The link monitor and the loss tracker see all of the messages of the
        vehicle's own component; a sample the gate refused (NaN, duplicate, out of order, absurd), or a
        position, does not keep the link up."""
        gate = self.gate
        if gate is None:
            return None
        sample = from_mavlink(msg)
        # Its own component only: another one of its system (a gimbal, a second board booted later)
        # has its own clock, which would look like a restart.
        from_vehicle = (
            msg.get_srcSystem() == gate.target_system and msg.get_srcComponent() == gate.target_component
        )
        if from_vehicle and self.quality is not None:
            self.quality.on_seq(msg.get_seq())
        accepted = gate.offer(msg, sample)
        if from_vehicle and isinstance(sample, Attitude | LocalPositionNed):
            # A position stream alone (its attitude NaN, or gone) is no flight: it keeps nothing up.
            self.monitor.on_telemetry(sample.time_boot_ms, now_s, usable=isinstance(accepted, Attitude))
        if isinstance(accepted, Heartbeat):
            if accepted.compid != gate.target_component:
                return None
            self.monitor.on_heartbeat(now_s)
        return accepted

    def restart(self) -> None:
        """The vehicle rebooted: forget the per-stream order and the sequence history."""
        if self.gate is not None:
            self.gate.reset()
        if self.quality is not None:
            self.quality.reset()
