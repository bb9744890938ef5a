"""A small synchronous MAVLink connection: one transport, one codec, one clock.

:class:`Connection` is the glue the CLI and the daemon use: ``send(msg)``, ``poll(timeout_s)``,
``wait_heartbeat(timeout_s)`` and ``run(exchange, timeout_s)``, optionally recording both directions to
a .tlog. All timing uses the injected ``clock`` (monotonic seconds); tlog stamps and signing
timestamps use ``wall_clock`` (Unix seconds).
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from typing import Any, TypeVar

from a2cpid_mav.errors import A2cpidError, LinkError
from a2cpid_mav.mavlink.codec import Codec, DecodeStats, MavMessage
from a2cpid_mav.mavlink.commands import CommandAck, CommandTransaction
from a2cpid_mav.mavlink.exchange import Exchange, RetryPolicy
from a2cpid_mav.mavlink.messages import statustext
from a2cpid_mav.mavlink.telemetry import Heartbeat, from_mavlink, is_autopilot_heartbeat
from a2cpid_mav.mavlink.tlog import TlogWriter
from a2cpid_mav.transport import Transport

__all__ = ["Connection", "StopRequestedError"]

T = TypeVar("T")

# Bound on datagrams drained per poll, so a flood cannot starve the caller's loop.
_MAX_CHUNKS_PER_POLL = 256
_HELLO_INTERVAL_S = 1.0  # our heartbeat while waiting for the vehicle's
_STOP_CHECK_S = 0.1  # a wait that may be stopped asks its ``stop`` at least this often [s]


class StopRequestedError(Exception):
    """A wait was abandoned because the caller's ``stop`` said so (e.g. Ctrl-C): not an error."""


_MAX_VEHICLE_ADDRESSES = 8  # a listener's vehicle addresses kept with their modes


class Connection:
    """Send and receive MAVLink messages over one :class:`~a2cpid_mav.transport.Transport`.

    Parameters
    ----------
    transport:
        The byte link; the connection closes it in :meth:`close`.
    codec:
        Encoder / decoder holding our source ids and signing.
    clock:
        Monotonic time [s] for timeouts.
    wall_clock:
        Unix time [s] for tlog records and the signing timestamp.
    tlog:
        Optional writer that records every frame sent and every valid message received.
    adopt_vehicle_sysid:
        After :meth:`wait_heartbeat`, send with the vehicle's system id (a companion computer is part of
        the vehicle's system), keeping our component id.
    """

    def __init__(
        self,
        transport: Transport,
        codec: Codec,
        *,
        clock: Callable[[], float] = time.monotonic,
        wall_clock: Callable[[], float] = time.time,
        tlog: TlogWriter | None = None,
        adopt_vehicle_sysid: bool = True,
    ) -> None:
        self.transport = transport
        self.codec = codec
        self.clock = clock
        self.wall_clock = wall_clock
        self.tlog = tlog
        self.adopt_vehicle_sysid = adopt_vehicle_sysid
        self.target_system: int | None = None
        self.target_component: int | None = None
        self.messages_in = 0
        self.messages_out = 0  # sent: a datagram the network refused is neither counted nor in the tlog
        self.last_send_error: str | None = None  # why the latest failed send failed, kept after it
        # Messages received in the same poll as the one a wait stopped at: the next poll returns them
        # first, so nothing that arrived with a heartbeat or an acknowledgement is lost (an exchange
        # started meanwhile shows them to its observer, never takes one as its reply).
        self._unread: list[MavMessage] = []
        self._next_text_id = 1  # STATUSTEXT chunk id of the next text too long for one message
        # A listener (udpin) replies to a sender only once a datagram of it held valid (with signing:
        # verified) MAVLink from the vehicle: junk or a forged frame cannot redirect the command stream.
        self._learn_sender: Callable[[], None] | None = getattr(transport, "learn_sender", None)
        # A listener's vehicle addresses, each with the custom mode of its last heartbeat: two vehicles
        # that share the ids are two addresses (see send_to_vehicles_in_mode).
        self._modes_by_address: dict[Any, int] = {}
        # Each datagram is parsed on its own: a torn frame in one cannot swallow the next (a stream's
        # frames may span reads, so there the parser keeps what it has).
        self._datagrams = transport.datagrams

    @property
    def url(self) -> str:
        """The transport's connection string, for messages."""
        return self.transport.url

    @property
    def stats(self) -> DecodeStats:
        """The codec's decode counters."""
        return self.codec.stats

    def send(self, msg: MavMessage) -> None:
        """Encode and send one message (recorded to the tlog if any); one the network refused is lost
        as on the wire (see :class:`~a2cpid_mav.transport.Transport`)."""
        if self.codec.signing is not None:
            self.codec.advance_signing_time(self.wall_clock())
        frame = self.codec.encode(msg)
        transport = self.transport
        transport.send(frame)
        if transport.send_error is not None:
            self.last_send_error = transport.send_error
            return
        self.messages_out += 1
        if self.tlog is not None:
            self.tlog.write_frame(frame, self._time_us())

    def send_all(self, msgs: list[MavMessage]) -> None:
        """Send each message in order."""
        for msg in msgs:
            self.send(msg)

    def send_text(self, severity: int, text: str) -> None:
        """Send ``text`` as STATUSTEXT at MAV_SEVERITY ``severity``: one message, or chunks whose id no
        other long text of this connection had in its last 65535 (receivers reassemble by that id)."""
        messages = statustext(severity, text, chunk_id=self._next_text_id)
        if len(messages) > 1:
            self._next_text_id = self._next_text_id % 65535 + 1
        self.send_all(messages)

    def poll(self, timeout_s: float) -> list[MavMessage]:
        """Wait up to ``timeout_s`` [s] for data, then drain what else is ready; the decoded messages.

        Messages a wait left unread (see :meth:`wait_heartbeat`, :meth:`run`) come first, at once.
        """
        if self._unread:
            out, self._unread = self._unread, []
            return out
        out = []
        data = self.transport.recv(timeout_s)
        chunks = 0
        while data is not None:
            decoded = self.codec.decode_datagram(data) if self._datagrams else self.codec.decode(data)
            if decoded and self._learn_sender is not None and self._from_vehicle(decoded):
                self._learn_sender()
                self._note_mode_of_sender(decoded)
            out.extend(decoded)
            chunks += 1
            if chunks >= _MAX_CHUNKS_PER_POLL:
                break
            data = self.transport.recv(0.0)
        if out:
            self.messages_in += len(out)
            if self.tlog is not None:
                stamp = self._time_us()
                for msg in out:
                    self.tlog.write(msg, stamp)
        return out

    def _note_mode_of_sender(self, msgs: list[MavMessage]) -> None:
        """The custom mode of the vehicle's heartbeat among ``msgs``, kept for the address they came
        from (the eight most recent addresses)."""
        vehicle = (self.target_system, self.target_component)
        for msg in msgs:
            if msg.get_type() == "HEARTBEAT" and (msg.get_srcSystem(), msg.get_srcComponent()) == vehicle:
                address = getattr(self.transport, "last_sender", None)  # a listener's (udpin)
                self._modes_by_address.pop(address, None)
                self._modes_by_address[address] = int(msg.custom_mode)
                while len(self._modes_by_address) > _MAX_VEHICLE_ADDRESSES:
                    del self._modes_by_address[next(iter(self._modes_by_address))]

    def send_to_vehicles_in_mode(self, msg: MavMessage, custom_mode: int) -> int:
        """Send ``msg`` to every address of a listener (udpin) whose vehicle heartbeat last showed
        ``custom_mode``; the number of addresses. Two vehicles with the same ids take turns as the
        listener's peer, so a command meant for the one in that mode may reach the other: this reaches
        each. 0 on other transports (one peer only)."""
        transport = self.transport
        addresses = [a for a, mode in self._modes_by_address.items() if mode == custom_mode]
        if not addresses or not hasattr(transport, "peer"):
            return 0
        current = transport.peer
        try:
            for address in addresses:
                transport.peer = address
                self.send(msg)
        finally:
            transport.peer = current
        return len(addresses)

    def _from_vehicle(self, msgs: list[MavMessage]) -> bool:
        """Any of ``msgs`` from the vehicle's own component (from anyone before the vehicle is known):
        another component of its system, or anyone using its system id, is not where commands go."""
        system, component = self.target_system, self.target_component
        if system is None:
            return True
        return any(m.get_srcSystem() == system and m.get_srcComponent() == component for m in msgs)

    def wait_heartbeat(
        self,
        timeout_s: float,
        *,
        observer: Callable[[MavMessage], None] | None = None,
        stop: Callable[[], bool] | None = None,
        hello: MavMessage | None = None,
    ) -> Heartbeat:
        """Wait for an autopilot's HEARTBEAT and take the target ids from its source.

        Heartbeats of ground stations, onboard computers (ours included) and autopilot INVALID are skipped.
        ``hello``, if given, is sent at once and every second meanwhile, as MAVProxy and pymavlink do: a
        ``udpout`` to an endpoint that listens (MAVProxy's ``--out udpin:``) is only answered once it
        has heard from us. ``observer`` sees every received message. Raises :class:`LinkError` naming
        the URL and timeout, and :class:`StopRequestedError` as soon as ``stop`` (asked at least every
        0.1 s) returns True. What arrived after the heartbeat in the same poll is left for the next
        :meth:`poll`.
        """
        deadline = self.clock() + timeout_s
        next_hello_s = self.clock()
        failures_before = self.transport.send_failures
        while True:
            if stop is not None and stop():
                raise StopRequestedError(f"stopped while waiting for a heartbeat on {self.url}")
            if hello is not None and self.clock() >= next_hello_s:
                self.send(hello)
                next_hello_s = self.clock() + _HELLO_INTERVAL_S
            remaining = deadline - self.clock()
            if remaining <= 0:
                s = self.codec.stats
                raise LinkError(
                    f"no autopilot heartbeat on {self.url} within {timeout_s:g} s "
                    f"({s.bytes_in} bytes, {s.frames_ok} valid frames, {s.bad_frames} bad frames received)"
                    + self._failed_sends_since(failures_before)
                    + self._signature_refusals(s.signature_errors)
                )
            wait_s = remaining if stop is None else min(remaining, _STOP_CHECK_S)
            if hello is not None:
                wait_s = max(0.0, min(wait_s, next_hello_s - self.clock()))
            msgs = self.poll(wait_s)
            for i, msg in enumerate(msgs):
                if observer is not None:
                    observer(msg)
                hb = from_mavlink(msg)
                if isinstance(hb, Heartbeat) and is_autopilot_heartbeat(hb):
                    self.target_system, self.target_component = hb.sysid, hb.compid
                    if self.adopt_vehicle_sysid:
                        self.codec.set_source(hb.sysid, self.codec.source_component)
                    self._unread = msgs[i + 1 :]
                    return hb

    def run(
        self,
        exchange: Exchange[T],
        timeout_s: float,
        *,
        observer: Callable[[MavMessage], None] | None = None,
    ) -> T:
        """Drive ``exchange`` to completion over this connection and return its result.

        The exchange's own retries and timeouts decide success or its typed error; ``timeout_s`` [s] is
        a safety bound on the whole run, past which :class:`LinkError` is raised. ``observer`` sees every
        message received meanwhile (telemetry is otherwise not delivered anywhere); what arrived after
        the exchange's last message in the same poll is left for the next :meth:`poll`. Messages left
        unread when the exchange starts go to ``observer`` only: they came before its request.
        """
        start = self.clock()
        failures_before = self.transport.send_failures
        if self._unread:  # they arrived before this exchange began, so none is a reply to it
            early, self._unread = self._unread, []
            if observer is not None:
                for msg in early:
                    observer(msg)
        self.send_all(exchange.start(start))
        while not exchange.done:
            now = self.clock()
            if now - start >= timeout_s:
                raise LinkError(
                    f"{type(exchange).__name__} on {self.url} did not finish within {timeout_s:g} s"
                )
            deadline = exchange.deadline_s
            wait = start + timeout_s - now
            if deadline is not None:
                wait = min(wait, deadline - now)
            msgs = self.poll(max(0.0, wait))
            for i, msg in enumerate(msgs):
                if observer is not None:
                    observer(msg)
                self.send_all(exchange.on_message(msg, self.clock()))
                if exchange.done:
                    self._unread = msgs[i + 1 :]
                    break
            self.send_all(exchange.on_tick(self.clock()))
        try:
            return exchange.result()
        except A2cpidError as error:
            if exchange.unanswered:  # the same error (type, fields), saying why nothing was answered
                error.args = (f"{error}{self._why_unanswered(failures_before)}",)
            raise

    def _why_unanswered(self, failures_before: int) -> str:
        """What may explain the silence of the vehicle: our sends failed, or it ignores unsigned frames."""
        why = self._failed_sends_since(failures_before)
        if signed := self.codec.signed_frames_unchecked:
            why += (
                f"; the vehicle signs its messages ({signed} signed frames heard) and ignores unsigned "
                "ones: give its key (--signing-key FILE, link.signing_key_file)"
            )
        return why

    @staticmethod
    def _signature_refusals(count: int) -> str:
        """Frames our key refused (only a codec with a key checks signatures): a vehicle that signs with
        another key, or not at all."""
        if count == 0:
            return ""
        return (
            f"; {count} of them failed our signature check: the vehicle signs with another key or not "
            "at all (check --signing-key FILE, link.signing_key_file)"
        )

    def _failed_sends_since(self, failures_before: int) -> str:
        failed = self.transport.send_failures - failures_before
        if failed == 0:
            return ""
        return f"; {failed} of our sends failed, the last with {self.last_send_error}"

    def command(
        self,
        command: int,
        params: Sequence[float] = (),
        *,
        policy: RetryPolicy | None = None,
        timeout_s: float = 30.0,
        observer: Callable[[MavMessage], None] | None = None,
    ) -> CommandAck:
        """Send COMMAND_LONG ``command`` to the target found by :meth:`wait_heartbeat` and wait for the ack.

        Raises :class:`~a2cpid_mav.errors.CommandError` (refused / unanswered) or :class:`LinkError`
        (no target yet, or ``timeout_s`` [s] passed). ``observer`` sees every message received meanwhile.
        """
        if self.target_system is None or self.target_component is None:
            raise LinkError(f"{self.url}: no vehicle yet; wait_heartbeat() before sending commands")
        txn = CommandTransaction(
            self.target_system,
            self.target_component,
            command,
            params,
            own_system=self.codec.source_system,
            own_component=self.codec.source_component,
            policy=policy,
        )
        return self.run(txn, timeout_s, observer=observer)

    def close(self) -> None:
        """Close the transport and the tlog; a tlog of a connection that never received a valid frame
        is discarded (it would hold nothing but what was said to nobody, e.g. unanswered hellos)."""
        self.transport.close()
        if self.tlog is None:
            return
        if self.codec.stats.frames_ok == 0:
            self.tlog.discard()
        else:
            self.tlog.close()

    def _time_us(self) -> int:
        return int(self.wall_clock() * 1e6)
