"""The run loops: real time / speed-up, and lockstep. Wires vehicle, endpoint and transport together.

Lockstep protocol: sim time advances only when a control message (SET_ATTITUDE_TARGET or
SET_ACTUATOR_CONTROL_TARGET) arrives, by exactly one control period; the streams due at the new sim time are
then sent at once. Everything else is answered immediately. With no control message for 100 ms of wall time
the current telemetry is sent again (time does not move); HEARTBEAT goes out at 1 Hz of wall time.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import TextIO

from .autopilot import Mode
from .endpoint import Endpoint
from .signing import Signer
from .transport import SitlTransport
from .vehicle import Vehicle

__all__ = ["IDLE_RESEND_S", "ClockConfig", "Sitl"]

IDLE_RESEND_S = 0.1
MAX_DATAGRAM = 1200  # bytes: below any path MTU


@dataclass(frozen=True)
class ClockConfig:
    lockstep: bool = False
    speedup: float = 1.0
    period_us: int = 10_000  # lockstep control period


class Sitl:
    """A running vehicle on UDP. `serve(should_stop)` loops until should_stop() is true."""

    def __init__(
        self,
        vehicle: Vehicle,
        transport: SitlTransport,
        clock: ClockConfig,
        status: TextIO | None = None,
        signer: Signer | None = None,
    ) -> None:
        self.v = vehicle
        self.t = transport
        self.clock = clock
        self.status = status
        self.ep = Endpoint(vehicle, [str(s) for s in transport.specs], signer=signer)
        self._controls = 0
        self._last_status = (0.0, 0, 0)

    def _flush(self) -> None:
        """Send queued frames, several per datagram (as ArduPilot does): fewer syscalls on both sides."""
        for i, link in enumerate(self.ep.links):
            if not link.out:
                continue
            chunk = b""
            for frame in link.out:
                if chunk and len(chunk) + len(frame) > MAX_DATAGRAM:
                    self.t.send(i, chunk)
                    chunk = b""
                chunk += frame
            self.t.send(i, chunk)
            link.out.clear()

    def _receive(self, timeout_s: float) -> None:
        for i, data, sender in self.t.recv(timeout_s):
            # With signing, only a verified frame may redirect a udpin output's replies: an unsigned
            # datagram from anywhere would otherwise steal the ground station's telemetry.
            if self.ep.receive(i, data) or self.ep.signer is None:
                self.t.learn_peer(i, sender)
        self._flush()

    def _status(self, now: float) -> None:
        t0, rx0, tx0 = self._last_status
        if now - t0 < 1.0:
            return
        c = self.ep.count
        dt = now - t0 if t0 else 1.0
        self._last_status = (now, c.rx_msgs, c.tx_msgs)
        if self.status is None or t0 == 0.0:
            return
        ap, s = self.v.autopilot, self.v.plant.s
        try:
            mode = Mode(ap.mode).name
        except ValueError:
            mode = str(int(ap.mode))
        line = (
            f"t={self.v.time_us / 1e6:9.2f}s mode={mode:<12} armed={int(ap.armed)} alt={s[2]:7.2f}m "
            f"rx={(c.rx_msgs - rx0) / dt:6.0f}/s tx={(c.tx_msgs - tx0) / dt:6.0f}/s "
            f"bad={c.rx_bad} unknown={c.rx_unknown} other_sys={c.rx_other_target} "
            f"refused={c.rx_control_refused} unsigned={c.rx_unsigned} badsig={c.rx_bad_signature} "
            f"replayed={c.rx_replayed}\n"
        )
        try:
            self.status.write(line)
            self.status.flush()
        except OSError:  # the reader went away (`| head`, a closed terminal): the vehicle flies on
            self.status = None

    def serve(self, should_stop: Callable[[], bool]) -> None:
        if self.clock.lockstep:
            self._serve_lockstep(should_stop)
        else:
            self._serve_realtime(should_stop)

    def _serve_realtime(self, should_stop: Callable[[], bool]) -> None:
        v, ep = self.v, self.ep
        speed = self.clock.speedup
        wall0 = time.monotonic()
        sim0 = v.time_us
        next_hb = v.time_us
        while not should_stop():
            now = time.monotonic()
            target = sim0 + int((now - wall0) * speed * 1e6)
            if target - v.time_us > 200_000:  # far behind (machine too slow): drop the backlog
                wall0, sim0 = now, v.time_us
                target = sim0
            while v.time_us + v.step_us <= target:
                v.step()
                ep.poll()
                if v.time_us >= next_hb:
                    ep.heartbeat()
                    next_hb += 1_000_000
            self._flush()
            wait = (v.time_us + v.step_us - target) / speed / 1e6
            self._receive(min(wait, 0.01))
            self._status(now)

    def _serve_lockstep(self, should_stop: Callable[[], bool]) -> None:
        v, ep = self.v, self.ep
        period = self.clock.period_us

        def advance() -> None:
            v.advance(period)
            ep.poll()
            self._controls += 1

        ep.on_control = advance
        ep.heartbeat()
        ep.poll()
        self._flush()
        now = time.monotonic()
        last_input = now
        next_hb = now + 1.0
        while not should_stop():
            now = time.monotonic()
            timeout = min(last_input + IDLE_RESEND_S, next_hb) - now
            before = self._controls
            self._receive(timeout)
            now = time.monotonic()
            if self._controls != before:
                last_input = now
            elif now - last_input >= IDLE_RESEND_S:
                ep.resend()
                last_input = now
            if now >= next_hb:
                ep.heartbeat()
                next_hb = max(next_hb + 1.0, now)
            self._flush()
            self._status(now)
