"""An in-memory vehicle parameter store speaking the ParamLink interface, with injectable faults; and an
in-memory MAVLink vehicle (real framing) for the code paths that own a Connection."""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from a2cpid_mav.errors import ParamError, ParamRefusedError
from a2cpid_mav.mavlink.codec import MavMessage
from a2cpid_mav.mavlink.params import ParamValue, to_float32


@dataclass
class FakeLink:
    values: dict[str, float]
    fail_sets: set[str] = field(default_factory=set)  # the next set of these is applied, its echo lost
    refuse: set[str] = field(default_factory=set)  # sets of these names are refused (old value echoed)
    dead_after: int | None = None  # after this many sets, nothing is confirmed any more (link gone)
    stuck: set[str] = field(default_factory=set)  # sets of these are echoed as applied, change nothing
    sets: list[tuple[str, float]] = field(default_factory=list)
    set_types: list[int] = field(default_factory=list)  # the MAV_PARAM_TYPE of each set
    on_set: object = None

    def read(self, name: str) -> ParamValue:
        if name not in self.values:
            raise ParamError(f"parameter {name}: no PARAM_VALUE")
        return ParamValue(name, self.values[name], 9, 0, len(self.values))

    def probe(self, name: str) -> ParamValue | None:
        return self.read(name) if name in self.values else None

    def set(self, name: str, value: float, param_type: int) -> ParamValue:
        if callable(self.on_set):
            self.on_set(name, value)
        self.sets.append((name, value))
        self.set_types.append(param_type)
        if name in self.refuse:
            raise ParamRefusedError(name, value, self.values[name])
        if name in self.stuck:  # a lying vehicle: the echo confirms, a fresh read tells the truth
            return ParamValue(name, to_float32(value), param_type, 0, len(self.values))
        self.values[name] = to_float32(value)
        if name in self.fail_sets or (self.dead_after is not None and len(self.sets) > self.dead_after):
            self.fail_sets.discard(name)
            raise ParamError(f"parameter {name}: set not confirmed, no PARAM_VALUE echo")
        return ParamValue(name, self.values[name], param_type, 0, len(self.values))


class MemoryVehicle:
    """A vehicle thread at the far end of an in-memory link, real MAVLink 2 framing both ways.

    Heartbeats every 0.1 s (armed while :attr:`armed`, in mode :attr:`custom_mode`), answers
    PARAM_REQUEST_READ / PARAM_SET / COMMAND_LONG like :class:`~tests.unit.mavlink.mav_peers.FakeVehicle`
    (whose ``received`` records every message). ``on_set(self, name, value)`` runs before each PARAM_SET
    is applied; False loses the set and its echo. ``stream(self, time_boot_ms)`` gives the messages to
    stream, 50 times a second. :meth:`send_from_gcs` injects a ground station's message (system 255).
    """

    def __init__(
        self,
        params: dict[str, float],
        on_set: Callable[..., bool] | None = None,
        stream: Callable[..., list[MavMessage]] | None = None,
    ) -> None:
        from a2cpid_mav.mavlink.codec import Codec
        from a2cpid_mav.transport import memory_pair

        from ..mavlink.mav_peers import FakeVehicle

        self.near, self._far = memory_pair()  # near: give it to the code under test
        self.vehicle = FakeVehicle(params=dict(params))
        self.armed = False
        self.custom_mode = 0  # the flight mode its heartbeats report (ArduCopter numbering)
        self.on_set = on_set
        self.stream = stream
        self._codec, self._gcs, self._decoder = Codec(1, 1), Codec(255, 190), Codec(1, 1)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)

    def __enter__(self) -> MemoryVehicle:
        self._thread.start()
        return self

    def __exit__(self, *_exc: object) -> None:
        self._stop.set()
        self._thread.join(2.0)

    @property
    def sets(self) -> list[tuple[str, float]]:
        received = self.vehicle.received
        return [(m.param_id, float(m.param_value)) for m in received if m.get_type() == "PARAM_SET"]

    def send_from_gcs(self, msg: MavMessage) -> None:
        self._far.send(self._gcs.encode(msg))

    def _send(self, msg: MavMessage) -> None:
        self._far.send(self._codec.encode(msg))

    def _run(self) -> None:
        next_heartbeat = next_stream = 0.0
        booted = time.monotonic() - 10.0  # time_boot_ms starts at 10 s
        while not self._stop.is_set():
            now = time.monotonic()
            if now >= next_heartbeat:
                base_mode = 1 | (mavlink2.MAV_MODE_FLAG_SAFETY_ARMED if self.armed else 0)
                self._send(mavlink2.MAVLink_heartbeat_message(2, 3, base_mode, self.custom_mode, 4, 3))
                next_heartbeat = now + 0.1
            if self.stream is not None and now >= next_stream:
                for msg in self.stream(self, int((now - booted) * 1000)):
                    self._send(msg)
                next_stream = now + 0.02
            data = self._far.recv(0.01)
            for msg in self._decoder.decode(data) if data is not None else []:
                hook = self.on_set if msg.get_type() == "PARAM_SET" else None
                if hook is not None and not hook(self, msg.param_id, float(msg.param_value)):
                    self.vehicle.received.append(msg)  # lost: neither applied nor echoed
                    continue
                for reply in self.vehicle.handle(msg):
                    self._send(reply)
