"""COMMAND_LONG -> COMMAND_ACK exchange, no I/O.

An ack counts when it comes from the target system (and component, unless that is 0), names our
command, and, when its optional ``target_system`` / ``target_component`` fields are set (non-zero), they
are our own ids; acks addressed to another client (a ground station sending the same command) are
ignored. Resends increment the ``confirmation`` field, as the MAVLink command protocol asks.
``MAV_RESULT_IN_PROGRESS`` keeps waiting without resending.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from a2cpid_mav.errors import A2cpidError, CommandError, CommandRefusedError
from a2cpid_mav.mavlink.codec import MavMessage
from a2cpid_mav.mavlink.exchange import RetryingExchange, RetryPolicy

__all__ = [
    "MAV_RESULT_ACCEPTED",
    "MAV_RESULT_IN_PROGRESS",
    "CommandAck",
    "CommandTransaction",
    "command_name",
    "result_name",
]

MAV_RESULT_ACCEPTED = 0
MAV_RESULT_IN_PROGRESS = 5


def command_name(command: int) -> str:
    """``MAV_CMD_...`` name of a command id, or ``command <id>`` when the dialect does not know it."""
    entry = mavlink2.enums["MAV_CMD"].get(command)
    return str(entry.name) if entry is not None else f"command {command}"


def result_name(result: int) -> str:
    """``MAV_RESULT_...`` name of a result code, or ``result <code>``."""
    entry = mavlink2.enums["MAV_RESULT"].get(result)
    return str(entry.name) if entry is not None else f"result {result}"


@dataclass(frozen=True)
class CommandAck:
    """The accepting COMMAND_ACK: ``result`` is MAV_RESULT, ``progress`` 0..100 or 255, ``result_param2``."""

    command: int
    result: int
    progress: int
    result_param2: int


class CommandTransaction(RetryingExchange[CommandAck]):
    """Send one COMMAND_LONG and wait for its COMMAND_ACK, resending on timeout.

    Parameters
    ----------
    target_system, target_component:
        The vehicle (component 0 = any component of that system).
    command:
        MAV_CMD id.
    params:
        Up to 7 floats (param1..param7), missing ones are 0; all must be finite.
    own_system, own_component:
        Our ids, to recognise acks addressed to us.
    policy:
        Timeout per try [s] and number of resends.

    Result: :class:`CommandAck` with ``MAV_RESULT_ACCEPTED``. Failure: :class:`CommandError` naming the
    command and the result (any other result), or saying no ack arrived after every try.
    """

    def __init__(
        self,
        target_system: int,
        target_component: int,
        command: int,
        params: Sequence[float] = (),
        *,
        own_system: int,
        own_component: int,
        policy: RetryPolicy | None = None,
    ) -> None:
        super().__init__(policy)
        if len(params) > 7:
            raise CommandError(f"{command_name(command)}: at most 7 params, got {len(params)}")
        values = [float(p) for p in params] + [0.0] * (7 - len(params))
        if not all(math.isfinite(v) for v in values):
            raise CommandError(f"{command_name(command)}: refusing to send non-finite params {values}")
        self.target_system = target_system
        self.target_component = target_component
        self.command = command
        self.params = tuple(values)
        self.own_system = own_system
        self.own_component = own_component

    def _request(self, attempt: int) -> list[MavMessage]:
        confirmation = min(attempt - 1, 255)
        return [
            mavlink2.MAVLink_command_long_message(
                self.target_system, self.target_component, self.command, confirmation, *self.params
            )
        ]

    def _is_our_ack(self, msg: MavMessage) -> bool:
        if msg.get_type() != "COMMAND_ACK" or int(msg.command) != self.command:
            return False
        if msg.get_srcSystem() != self.target_system:
            return False
        if self.target_component not in (0, msg.get_srcComponent()):
            return False
        to_sys = int(getattr(msg, "target_system", 0))
        to_comp = int(getattr(msg, "target_component", 0))
        return to_sys in (0, self.own_system) and to_comp in (0, self.own_component)

    def _handle(self, msg: MavMessage, now_s: float) -> list[MavMessage]:
        if not self._is_our_ack(msg):
            return []
        result = int(msg.result)
        if result == MAV_RESULT_IN_PROGRESS:
            self._in_progress(now_s)
        elif result == MAV_RESULT_ACCEPTED:
            self._finish(CommandAck(self.command, result, int(msg.progress), int(msg.result_param2)))
        else:
            self._fail(
                CommandRefusedError(
                    f"{command_name(self.command)} ({self.command}) refused by "
                    f"{self.target_system}/{msg.get_srcComponent()}: {result_name(result)} ({result})",
                    result,
                )
            )
        return []

    def _timeout_error(self, waited_s: float) -> A2cpidError:
        name = f"{command_name(self.command)} ({self.command})"
        peer = f"{self.target_system}/{self.target_component}"
        if self._working:
            return CommandError(
                f"{name}: {peer} answered IN_PROGRESS, then no final COMMAND_ACK within "
                f"{self.in_progress_timeout_s:g} s ({waited_s:.1f} s in all)"
            )
        return CommandError(
            f"{name}: no COMMAND_ACK from {peer} after {self.attempts} sends over {waited_s:.1f} s"
        )
