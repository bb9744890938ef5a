"""Apply reviewed parameter changes one by one, each confirmed by its echo; on any failure restore them all.

:func:`apply_changes` talks to a :class:`ParamLink` (read / set with confirmation), so it runs the same
against a vehicle (:class:`ConnectionParamLink`, the param exchanges of :mod:`a2cpid_mav.mavlink.params`
over a :class:`~a2cpid_mav.mavlink.connection.Connection`) and against an in-memory fake in tests.

A parameter counts as touched from the moment its PARAM_SET is first sent: an unconfirmed set may still
have been applied (the echo, not the set, may be what got lost), so the rollback restores it too.

A Ctrl-C (KeyboardInterrupt; SIGTERM and SIGHUP too, which the command line turns into one with
:func:`~a2cpid_mav.signals.stop_signals_as_interrupt`) in the middle of the sets is a failure like any
other: what was touched is restored and verified, and the usual typed error is raised. While
restoring, the stop signals only print a note: a second Ctrl-C must not cut the restore short and
leave half the gains applied.
"""

from __future__ import annotations

import signal
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field
from types import FrameType
from typing import Protocol

from a2cpid_mav.errors import (
    A2cpidError,
    LinkError,
    ParamError,
    ParamRefusedError,
    PushFailedError,
    RollbackFailedError,
)
from a2cpid_mav.gains.backup import revert_command
from a2cpid_mav.gains.plan import ParamChange
from a2cpid_mav.mavlink.codec import MavMessage
from a2cpid_mav.mavlink.connection import Connection
from a2cpid_mav.mavlink.exchange import RetryPolicy
from a2cpid_mav.mavlink.params import ParamReader, ParamSetTransaction, ParamValue, values_match
from a2cpid_mav.mavlink.telemetry import Heartbeat, from_mavlink
from a2cpid_mav.signals import STOP_SIGNALS, handled_by, interrupt_signal, silence_if_hung_up

__all__ = ["ApplyReport", "ConnectionParamLink", "ParamLink", "apply_changes"]


class ParamLink(Protocol):
    """Parameter access to one vehicle; failures are typed errors (ParamError, LinkError, ...)."""

    def read(self, name: str) -> ParamValue: ...

    def probe(self, name: str) -> ParamValue | None: ...

    def set(self, name: str, value: float, param_type: int) -> ParamValue: ...


@dataclass
class ApplyReport:
    """What :func:`apply_changes` did: params confirmed, and on failure what was restored."""

    applied: list[str] = field(default_factory=list)
    failed: str | None = None
    error: str | None = None
    restored: list[str] = field(default_factory=list)
    unrestored: list[tuple[str, str]] = field(default_factory=list)


def apply_changes(
    link: ParamLink,
    changes: Sequence[ParamChange],
    *,
    guard: Callable[[], str | None] = lambda: None,
    log: Callable[[str], None] = lambda _line: None,
    backup_path: str = "",
    url: str = "URL",
) -> ApplyReport:
    """Set every change in order; raise PushFailedError / RollbackFailedError after restoring on failure
    (the latter tells the command that restores ``backup_path`` over ``url``, the vehicle's link).

    ``guard()`` is asked before each set; a non-None answer (e.g. "vehicle armed") aborts like a failure.
    A KeyboardInterrupt during the sets aborts like a failure too (restore, verify, typed error).
    """
    report = ApplyReport()
    touched: list[ParamChange] = []
    current = changes[0] if changes else None
    try:
        for change in changes:
            current = change
            reason = guard()
            if reason is not None:
                report.failed, report.error = change.param, f"aborted before {change.param}: {reason}"
                break
            touched.append(change)
            try:
                link.set(change.param, change.new, change.param_type)
            except A2cpidError as err:
                report.failed, report.error = change.param, str(err)
                break
            report.applied.append(change.param)
            log(f"set {change.param} = {change.new:.6g} (was {change.old:.6g}), confirmed by its echo")
    except KeyboardInterrupt as interrupt:
        name = current.param if current is not None else "the first set"
        report.failed, report.error = name, f"interrupted by {_interrupt_name(interrupt)} at {name}"
    if report.failed is None:
        return report
    with _interrupts_deferred(log):
        log(f"push failed: {report.error}; restoring {len(touched)} param(s)")
        _rollback(link, touched, report, log)
    where = f" (backup: {backup_path})" if backup_path else ""
    summary = (
        f"{report.error}; applied before the failure: {', '.join(report.applied) or 'none'}; "
        f"restored and verified: {', '.join(report.restored) or 'none'}"
    )
    if report.unrestored:
        lost = "; ".join(f"{name}: {why}" for name, why in report.unrestored)
        raise RollbackFailedError(
            f"{summary}; NOT confirmed restored: {lost}. Check the vehicle's values and run "
            f"'{revert_command(backup_path or 'FILE', url)}'"
        )
    raise PushFailedError(summary + where)


def _interrupt_name(interrupt: KeyboardInterrupt) -> str:
    sig = interrupt_signal(interrupt)
    return "Ctrl-C (SIGINT)" if sig == signal.SIGINT else sig.name


@contextmanager
def _interrupts_deferred(log: Callable[[str], None]) -> Iterator[None]:
    """Inside the block the stop signals only log a note (main thread; elsewhere they cannot be
    caught anyway): the restore they would cut short is what puts the vehicle's gains back."""

    def note(signum: int, _frame: FrameType | None) -> None:
        silence_if_hung_up(signum)
        log(f"{signal.Signals(signum).name} ignored: restoring the changed parameters first")

    with handled_by(STOP_SIGNALS, note):
        yield


def _rollback(
    link: ParamLink, touched: list[ParamChange], report: ApplyReport, log: Callable[[str], None]
) -> None:
    for change in reversed(touched):
        # A refused set left the old value in place: then reading it back is the whole restore. If the
        # read fails, restore anyway: the set still reaches a vehicle whose answers are being lost.
        try:
            in_place = values_match(change.old, link.read(change.param).value)
        except A2cpidError:
            in_place = False
        try:
            if not in_place:
                link.set(change.param, change.old, change.param_type)
                back = link.read(change.param)
                if not values_match(change.old, back.value):
                    raise ParamError(f"read back {back.value!r}, expected {change.old!r}")
        except A2cpidError as err:
            report.unrestored.append((change.param, str(err)))
            log(f"restore of {change.param} to {change.old:.6g} NOT confirmed: {err}")
            continue
        report.restored.append(change.param)
        log(f"restored {change.param} = {change.old:.6g}, verified")


class ConnectionParamLink:
    """:class:`ParamLink` over a Connection whose target was found by ``wait_heartbeat``.

    Tracks the vehicle's heartbeats seen meanwhile (:attr:`last_heartbeat`) so a push can stop if the
    vehicle is armed in the middle of it. Every message it consumes (during an exchange or a drain) is
    also passed to ``forward``, if given: a caller that has its own message loop (tune mode) would
    otherwise never see what arrived while a parameter exchange was running (e.g. the pilot's abort).
    """

    def __init__(
        self,
        connection: Connection,
        policy: RetryPolicy,
        *,
        probe_timeout_s: float = 0.3,
        forward: Callable[[MavMessage], None] | None = None,
    ) -> None:
        if connection.target_system is None or connection.target_component is None:
            raise ParamError(f"{connection.url}: no vehicle yet (wait for its heartbeat first)")
        self.connection = connection
        self.policy = policy
        self.probe_policy = RetryPolicy(probe_timeout_s, 1)
        self.target = (connection.target_system, connection.target_component)
        self.last_heartbeat: Heartbeat | None = None
        self.forward = forward

    def _observe(self, msg: MavMessage) -> None:
        hb = from_mavlink(msg)
        if isinstance(hb, Heartbeat) and (hb.sysid, hb.compid) == self.target:
            self.last_heartbeat = hb
        if self.forward is not None:
            self.forward(msg)

    def _bound_s(self, policy: RetryPolicy) -> float:
        return policy.timeout_s * (policy.retries + 1) + 2.0

    def _drain(self) -> None:
        # Late answers to earlier requests (e.g. a read that was retried) would otherwise reach the next
        # exchange, and an old value of the same name reads as a refusal of our set.
        for _ in range(64):
            msgs = self.connection.poll(0.0)
            if not msgs:
                return
            for msg in msgs:
                self._observe(msg)

    def refresh(self) -> Heartbeat | None:
        """Consume what has arrived (heartbeats included) and return the newest heartbeat of the target.

        Between exchanges nothing reads the connection: without this, :attr:`last_heartbeat` is as old
        as the last exchange, e.g. from before a confirmation prompt that waited for the user."""
        self._drain()
        return self.last_heartbeat

    def fresh_heartbeat(self, timeout_s: float) -> Heartbeat:
        """The target's next heartbeat after everything already queued was consumed.

        What is queued may be old (a socket buffer that filled up while nobody read keeps its oldest
        datagrams), so only a heartbeat that arrives after the drain tells the vehicle's state now.
        Raises LinkError if none comes within ``timeout_s`` [s]."""
        self._drain()
        seen = self.last_heartbeat
        deadline = self.connection.clock() + timeout_s
        while (remaining := deadline - self.connection.clock()) > 0:
            for msg in self.connection.poll(remaining):
                self._observe(msg)
            if self.last_heartbeat is not None and self.last_heartbeat is not seen:
                return self.last_heartbeat
        raise LinkError(
            f"no heartbeat from system {self.target[0]} on {self.connection.url} within {timeout_s:g} s"
        )

    def read(self, name: str) -> ParamValue:
        self._drain()
        reader = ParamReader(*self.target, name, self.policy)
        return self.connection.run(reader, self._bound_s(self.policy), observer=self._observe)

    def probe(self, name: str) -> ParamValue | None:
        """Read ``name`` briefly; None if the vehicle does not answer (it does not have the param)."""
        try:
            reader = ParamReader(*self.target, name, self.probe_policy)
            return self.connection.run(reader, self._bound_s(self.probe_policy), observer=self._observe)
        except ParamError:
            return None

    def set(self, name: str, value: float, param_type: int) -> ParamValue:
        self._drain()
        txn = ParamSetTransaction(*self.target, name, value, param_type=param_type, policy=self.policy)
        try:
            return self.connection.run(txn, self._bound_s(self.policy), observer=self._observe)
        except ParamRefusedError as refused:
            # A stale PARAM_VALUE of this name looks like a refusal: believe it only if a fresh read agrees.
            now = self.read(name)
            if values_match(value, now.value):
                return now
            raise refused from None
