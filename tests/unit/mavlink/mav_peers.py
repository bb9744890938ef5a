"""In-memory peers for the MAVLink protocol tests: a tiny fake vehicle, a message "wire", a driver."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from a2cpid_mav.mavlink.codec import Codec, MavMessage
from a2cpid_mav.mavlink.exchange import Exchange

VEHICLE = (1, 1)
COMPANION = (1, 191)


def wire(msg: MavMessage, src: tuple[int, int] = VEHICLE) -> MavMessage:
    """``msg`` as the receiver sees it: encoded by a codec with ids ``src`` and decoded again."""
    frame = Codec(*src).encode(msg)
    (decoded,) = Codec(255, 190).decode(frame)
    return decoded


@dataclass
class FakeVehicle:
    """Answers PARAM_REQUEST_READ / PARAM_SET / PARAM_REQUEST_LIST and COMMAND_LONG like an autopilot.

    ``refuse`` names params whose PARAM_SET is answered with the unchanged value; ``ack_result`` is
    the COMMAND_ACK result; ``received`` records every message the vehicle got.
    """

    params: dict[str, float] = field(default_factory=lambda: {"ATC_RAT_RLL_P": 0.135, "ATC_RAT_RLL_I": 0.09})
    refuse: set[str] = field(default_factory=set)
    ack_result: int = 0
    received: list[MavMessage] = field(default_factory=list)

    def _value(self, name: str) -> MavMessage:
        names = list(self.params)
        return mavlink2.MAVLink_param_value_message(
            name.encode(), self.params[name], 9, len(names), names.index(name)
        )

    def handle(self, msg: MavMessage) -> list[MavMessage]:
        self.received.append(msg)
        kind = msg.get_type()
        if kind == "PARAM_SET":
            name = msg.param_id
            if name not in self.params:
                return []
            if name not in self.refuse:
                self.params[name] = float(msg.param_value)
            return [self._value(name)]
        if kind == "PARAM_REQUEST_READ":
            names = list(self.params)
            if msg.param_index >= 0:
                return [self._value(names[msg.param_index])] if msg.param_index < len(names) else []
            return [self._value(msg.param_id)] if msg.param_id in self.params else []
        if kind == "PARAM_REQUEST_LIST":
            return [self._value(n) for n in self.params]
        if kind == "COMMAND_LONG":
            return [mavlink2.MAVLink_command_ack_message(msg.command, self.ack_result, 0, 0, *COMPANION)]
        return []


DropFilter = Callable[[MavMessage], bool]


def drive(
    exchange: Exchange[object],
    vehicle: FakeVehicle,
    *,
    drop_reply: DropFilter | None = None,
    step_s: float = 0.05,
    max_time_s: float = 60.0,
) -> float:
    """Run ``exchange`` against ``vehicle`` through real encode/decode on a fake clock.

    ``drop_reply(msg)`` True loses that vehicle reply. Returns the fake time [s] it took.
    """
    now = 0.0
    outbox = list(exchange.start(now))
    while not exchange.done and now < max_time_s:
        replies: list[MavMessage] = []
        for msg in outbox:
            replies.extend(vehicle.handle(wire(msg, COMPANION)))
        outbox = []
        for reply in replies:
            received = wire(reply, VEHICLE)
            if drop_reply is not None and drop_reply(received):
                continue
            outbox.extend(exchange.on_message(received, now))
        now += step_s
        outbox.extend(exchange.on_tick(now))
    return now
