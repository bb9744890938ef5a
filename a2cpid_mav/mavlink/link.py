"""Link health from heartbeat and telemetry freshness, with transition events; no I/O, no clock.

States: ``CONNECTING`` (nothing fresh yet), ``UP`` (a heartbeat within ``heartbeat_timeout_s`` *and*
telemetry within ``telemetry_timeout_s``, and our sends not failing for longer than
``telemetry_timeout_s``), ``LOST`` (was up, now one of them is not). Events:

* ``UP`` / ``LOST`` on the transitions;
* ``HEARTBEAT_RESUMED`` when a heartbeat arrives while ``LOST``: the vehicle is back (or restarted) and
  may have forgotten our stream requests, so re-request them, or telemetry may never return;
* ``RESTART`` when the vehicle's ``time_boot_ms`` jumps backwards by more than ``restart_backjump_ms``,
  or ``restart_run`` samples in a row are each more than ``reorder_ms`` behind the newest (a vehicle
  that rebooted less than ``restart_backjump_ms`` after its previous boot): it rebooted; reset the
  :class:`~a2cpid_mav.mavlink.telemetry.TelemetryGate` and re-request streams.

Feed it only messages already checked to be from the target vehicle.

:class:`SequenceTracker` estimates packet loss from the MAVLink sequence numbers of one sender, for a
"degraded link" report; :class:`LinkQuality` turns it into degraded / restored transitions.
"""

from __future__ import annotations

import enum
from collections import deque
from dataclasses import dataclass

__all__ = ["LinkEvent", "LinkEventKind", "LinkMonitor", "LinkQuality", "LinkState", "SequenceTracker"]


class LinkState(enum.Enum):
    """Health of the link to the vehicle."""

    CONNECTING = "connecting"
    UP = "up"
    LOST = "lost"


class LinkEventKind(enum.Enum):
    """What :class:`LinkMonitor` reports."""

    UP = "up"
    LOST = "lost"
    HEARTBEAT_RESUMED = "heartbeat_resumed"
    RESTART = "restart"


@dataclass(frozen=True)
class LinkEvent:
    """One transition at ``now_s`` [s], with a human-readable ``detail`` for logs and STATUSTEXT that
    does not repeat the kind (a LOST event's says what went stale: "no usable telemetry for 0.53 s")."""

    kind: LinkEventKind
    now_s: float
    detail: str


class LinkMonitor:
    """Track heartbeat and telemetry freshness.

    Parameters
    ----------
    heartbeat_timeout_s:
        A heartbeat older than this [s] means the link is lost (vehicles send 1 Hz).
    telemetry_timeout_s:
        Telemetry (e.g. ATTITUDE) older than this [s] means the link is lost for control purposes.
    restart_backjump_ms:
        A ``time_boot_ms`` this much [ms] below the newest seen means the vehicle rebooted; smaller
        steps backwards are reordered datagrams, unless ``restart_run`` samples in a row are more than
        ``reorder_ms`` [ms] behind: a reordered datagram is alone, a rebooted vehicle's samples keep coming.
    """

    def __init__(
        self,
        heartbeat_timeout_s: float = 1.5,
        telemetry_timeout_s: float = 0.5,
        restart_backjump_ms: int = 2000,
        reorder_ms: int = 100,
        restart_run: int = 5,
    ) -> None:
        if min(heartbeat_timeout_s, telemetry_timeout_s, restart_backjump_ms, reorder_ms, restart_run) <= 0:
            raise ValueError("LinkMonitor: timeouts, backjump, reorder_ms and restart_run must be > 0")
        self.heartbeat_timeout_s = heartbeat_timeout_s
        self.telemetry_timeout_s = telemetry_timeout_s
        self.restart_backjump_ms = restart_backjump_ms
        self.reorder_ms = reorder_ms
        self.restart_run = restart_run
        self._behind_run = 0  # samples in a row more than reorder_ms behind the newest
        self._state = LinkState.CONNECTING
        self._last_hb_s: float | None = None
        self._last_tel_s: float | None = None
        self._max_boot_ms: int | None = None
        self._sends_failing_since_s: float | None = None
        self._lost_by_sends = False  # the last loss was (also) our sends failing
        self._pending: list[LinkEvent] = []
        self.restarts = 0
        self.losses = 0

    @property
    def state(self) -> LinkState:
        """Current state (as of the last :meth:`update`)."""
        return self._state

    def heartbeat_age_s(self, now_s: float) -> float:
        """Seconds since the last heartbeat (inf if none)."""
        return float("inf") if self._last_hb_s is None else now_s - self._last_hb_s

    def telemetry_age_s(self, now_s: float) -> float:
        """Seconds since the last telemetry sample (inf if none)."""
        return float("inf") if self._last_tel_s is None else now_s - self._last_tel_s

    def on_heartbeat(self, now_s: float) -> None:
        """Record a heartbeat from the vehicle received at ``now_s`` [s]."""
        if self._state is LinkState.LOST and self.heartbeat_age_s(now_s) > self.heartbeat_timeout_s:
            self._pending.append(
                LinkEvent(
                    LinkEventKind.HEARTBEAT_RESUMED,
                    now_s,
                    f"heartbeat again after {self.heartbeat_age_s(now_s):.1f} s",
                )
            )
        self._last_hb_s = now_s

    def on_telemetry(self, time_boot_ms: int, now_s: float, *, usable: bool = True) -> None:
        """Record a telemetry sample stamped ``time_boot_ms`` [ms since vehicle boot] received at ``now_s``.

        Pass every sample from the target, also those the gate rejected as out of order: a reboot shows
        up exactly as samples that are far too old. Only a ``usable`` sample (one the gate passed)
        counts as fresh telemetry: a vehicle that sends nothing but NaN or stale samples is a lost link.
        """
        newest = self._max_boot_ms
        behind = newest is not None and time_boot_ms < newest - self.reorder_ms
        self._behind_run = self._behind_run + 1 if behind else 0
        if newest is not None and (
            time_boot_ms < newest - self.restart_backjump_ms or self._behind_run >= self.restart_run
        ):
            self.restarts += 1
            self._behind_run = 0
            self._pending.append(
                LinkEvent(
                    LinkEventKind.RESTART,
                    now_s,
                    f"vehicle restarted: time_boot_ms went from {newest} to {time_boot_ms}",
                )
            )
            self._max_boot_ms = time_boot_ms
        elif newest is None or time_boot_ms > newest:
            self._max_boot_ms = time_boot_ms
        if usable:
            self._last_tel_s = now_s

    def update(self, now_s: float, send_error: str | None = None) -> list[LinkEvent]:
        """Re-evaluate at ``now_s`` [s]; returns the events since the last call, oldest first.

        ``send_error`` is why our latest send to the vehicle failed (``None``: it went out): the vehicle
        hears nothing of a link whose sends keep failing, however well we hear it.
        """
        if send_error is None:
            self._sends_failing_since_s = None
        elif self._sends_failing_since_s is None:
            self._sends_failing_since_s = now_s
        hb_fresh = self.heartbeat_age_s(now_s) <= self.heartbeat_timeout_s
        tel_fresh = self.telemetry_age_s(now_s) <= self.telemetry_timeout_s
        failing_s = 0.0 if self._sends_failing_since_s is None else now_s - self._sends_failing_since_s
        sends_ok = failing_s <= self.telemetry_timeout_s
        events, self._pending = self._pending, []
        if hb_fresh and tel_fresh and sends_ok:
            if self._state is not LinkState.UP:
                self._state = LinkState.UP
                detail = "heartbeat and telemetry fresh"
                if self._lost_by_sends:
                    detail += ", our sends going out"
                events.append(LinkEvent(LinkEventKind.UP, now_s, detail))
        elif self._state is LinkState.UP:
            self._state = LinkState.LOST
            self.losses += 1
            stale = []
            if not hb_fresh:
                stale.append(f"no heartbeat for {self.heartbeat_age_s(now_s):.2f} s")
            if not tel_fresh:
                stale.append(f"no usable telemetry for {self.telemetry_age_s(now_s):.2f} s")
            self._lost_by_sends = not sends_ok
            if not sends_ok:
                stale.append(f"our sends failing for {failing_s:.2f} s: {send_error}")
            events.append(LinkEvent(LinkEventKind.LOST, now_s, ", ".join(stale)))
        return events


class SequenceTracker:
    """Packet loss of one sender (one system/component) from the 8-bit MAVLink sequence numbers.

    ``loss_fraction`` is over the last ``window`` expected packets. A sequence number at most 128 behind
    the newest counts as a duplicate or reordered packet (``out_of_order``), not as a gap; a larger jump
    forward is a gap of lost packets.
    """

    def __init__(self, window: int = 200) -> None:
        if window < 1:
            raise ValueError(f"window must be >= 1, got {window}")
        self._last: int | None = None
        self._window: deque[bool] = deque(maxlen=window)  # True = received
        self._window_lost = 0  # False entries in _window, kept as they come and go
        self.received = 0
        self.lost = 0
        self.out_of_order = 0

    def on_seq(self, seq: int) -> None:
        """Record a received packet with sequence number ``seq`` (0..255)."""
        if self._last is not None:
            gap = (seq - self._last) % 256
            if gap == 0 or gap > 128:
                self.out_of_order += 1
                return
            missing = gap - 1
            self.lost += missing
            for _ in range(missing):
                self._push(False)
        self._last = seq
        self.received += 1
        self._push(True)

    def _push(self, received: bool) -> None:
        window = self._window
        if len(window) == window.maxlen and not window[0]:
            self._window_lost -= 1  # about to fall out of the window
        window.append(received)
        if not received:
            self._window_lost += 1

    @property
    def loss_fraction(self) -> float:
        """Fraction 0..1 of the recent expected packets that never arrived."""
        if not self._window:
            return 0.0
        return self._window_lost / len(self._window)


class LinkQuality:
    """Degraded-link detection from the vehicle's sequence numbers, with hysteresis.

    Degraded when the loss over the last ``window`` expected frames exceeds ``max_loss`` (once at least
    ``min_expected`` frames were expected); restored when it is back below ``max_loss / 2``.

    Parameters
    ----------
    max_loss:
        Loss fraction 0..1 above which the link is degraded.
    window, min_expected:
        Frames [count] the estimate is taken over, and needed before it is trusted.
    """

    def __init__(self, max_loss: float, window: int = 1000, min_expected: int = 400) -> None:
        if not 0.0 < max_loss <= 1.0:
            raise ValueError(f"max_loss must be in (0, 1], got {max_loss}")
        self.max_loss = max_loss
        self.window = window
        self.min_expected = min(min_expected, window)
        self.tracker = SequenceTracker(window)
        self.degraded = False
        self.degradations = 0

    def on_seq(self, seq: int) -> None:
        """Record a valid frame from the vehicle with sequence number ``seq``."""
        self.tracker.on_seq(seq)

    def reset(self) -> None:
        """Forget the history (the vehicle restarted: its sequence numbers start again)."""
        self.tracker = SequenceTracker(self.window)
        self.degraded = False

    def update(self) -> str | None:
        """Re-evaluate; a text on a transition (starting "degraded" or "restored"), else None."""
        t = self.tracker
        if t.received + t.lost < self.min_expected:
            return None
        loss = t.loss_fraction
        if not self.degraded and loss > self.max_loss:
            self.degraded = True
            self.degradations += 1
            return (
                f"degraded: packet loss {loss:.0%} over the last {self.window} frames "
                f"(limit {self.max_loss:.0%})"
            )
        if self.degraded and loss < self.max_loss / 2.0:
            self.degraded = False
            return f"restored: packet loss {loss:.0%}"
        return None
