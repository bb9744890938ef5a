"""A UDP fault proxy for tests: loss, duplication, reordering and delay between a vehicle and a companion.

The vehicle (a SITL ``udpout`` output) sends to :attr:`FaultProxy.port`; the proxy relays to the
companion's ``udpin`` port and sends the companion's datagrams back to wherever the vehicle sent from.
Faults apply per datagram, in both directions, from one seeded generator. Every control message the
companion sends that reaches the vehicle is counted (``controls_delivered``), with the wall time.
"""

from __future__ import annotations

import heapq
import itertools
import select
import socket
import threading
import time
from dataclasses import dataclass

import numpy as np
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

__all__ = ["FaultProxy", "Faults"]

_CONTROL_IDS = {
    mavlink2.MAVLINK_MSG_ID_SET_ATTITUDE_TARGET,
    mavlink2.MAVLINK_MSG_ID_SET_ACTUATOR_CONTROL_TARGET,
}


@dataclass(frozen=True)
class Faults:
    """Per-datagram fault probabilities [0..1] and delay [s]."""

    loss: float = 0.0
    duplicate: float = 0.0
    reorder: float = 0.0  # held back and sent after the next datagram in the same direction
    delay_s: float = 0.0
    jitter_s: float = 0.0  # uniform 0..jitter_s added to delay_s (also reorders)


class FaultProxy:
    def __init__(self, companion_port: int, faults: Faults, seed: int = 0) -> None:
        self.faults = faults
        self._rng = np.random.default_rng(seed)
        self._vehicle_side = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self._vehicle_side.bind(("127.0.0.1", 0))
        self.port: int = self._vehicle_side.getsockname()[1]
        self._companion_side = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self._companion_side.bind(("127.0.0.1", 0))
        self._companion = ("127.0.0.1", companion_port)
        self._vehicle: tuple[str, int] | None = None
        self._queue: list[tuple[float, int, bool, bytes]] = []  # (due, order, to_vehicle, data)
        self._order = itertools.count()
        self._held: dict[bool, bytes | None] = {True: None, False: None}
        self._uplink = mavlink2.MAVLink(None)
        self._uplink.robust_parsing = True
        self.controls_delivered: list[float] = []  # wall time of each control message let through
        self.datagrams = {"in": 0, "dropped": 0, "duplicated": 0, "reordered": 0}
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _schedule(self, to_vehicle: bool, data: bytes, now: float) -> None:
        f = self.faults
        self.datagrams["in"] += 1
        if self._rng.random() < f.loss:
            self.datagrams["dropped"] += 1
            return
        copies = 2 if self._rng.random() < f.duplicate else 1
        self.datagrams["duplicated"] += copies - 1
        held = self._held[to_vehicle]
        if held is None and self._rng.random() < f.reorder:
            self._held[to_vehicle] = data
            self.datagrams["reordered"] += 1
            return
        out = [data] * copies
        if held is not None:
            out.append(held)
            self._held[to_vehicle] = None
        for d in out:
            due = now + f.delay_s + (self._rng.random() * f.jitter_s if f.jitter_s > 0 else 0.0)
            heapq.heappush(self._queue, (due, next(self._order), to_vehicle, d))

    def _deliver(self, now: float) -> None:
        while self._queue and self._queue[0][0] <= now:
            _, _, to_vehicle, data = heapq.heappop(self._queue)
            try:
                if to_vehicle:
                    if self._vehicle is None:
                        continue
                    for msg in self._uplink.parse_buffer(data) or []:
                        if msg.get_msgId() in _CONTROL_IDS:
                            self.controls_delivered.append(time.monotonic())
                    self._vehicle_side.sendto(data, self._vehicle)
                else:
                    self._companion_side.sendto(data, self._companion)
            except OSError:
                continue  # nobody listening on the other side yet

    def _run(self) -> None:
        socks = [self._vehicle_side, self._companion_side]
        while not self._stop.is_set():
            now = time.monotonic()
            wait = 0.02 if not self._queue else max(0.0, min(0.02, self._queue[0][0] - now))
            ready, _, _ = select.select(socks, [], [], wait)
            now = time.monotonic()
            for sock in ready:
                try:
                    data, addr = sock.recvfrom(65535)
                except OSError:
                    continue
                if sock is self._vehicle_side:
                    self._vehicle = (str(addr[0]), int(addr[1]))
                self._schedule(sock is self._companion_side, data, now)
            self._deliver(time.monotonic())

    def close(self) -> None:
        self._stop.set()
        self._thread.join(2.0)
        self._vehicle_side.close()
        self._companion_side.close()
