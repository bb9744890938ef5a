"""Helpers for the SITL tests: a small ground station on a real UDP socket and a SITL running in a thread."""

from __future__ import annotations

import socket
import threading
import time
from collections import deque
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from sitl.cli import build_sitl, run_parser
from sitl.clock import Sitl


class Gcs:
    """A ground station on a loopback UDP socket (ephemeral port); learns the SITL address from traffic."""

    def __init__(self, sysid: int = 255, compid: int = 190) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.port = int(self.sock.getsockname()[1])
        self.mav = mavlink.MAVLink(None, srcSystem=sysid, srcComponent=compid)
        self.mav.robust_parsing = True
        self.peer: tuple[str, int] | None = None
        self.pending: deque[Any] = deque()  # parsed, not yet consumed by `wait`

    def send(self, msg: Any) -> None:
        self.send_raw(bytes(msg.pack(self.mav)))
        self.mav.seq = (self.mav.seq + 1) % 256

    def send_raw(self, data: bytes) -> None:
        if self.peer is None:
            self.wait(lambda m: True, 5.0)
        assert self.peer is not None
        self.sock.sendto(data, self.peer)

    def poll(self, timeout: float) -> list[Any]:
        """Messages of the next datagram (a datagram may carry several frames)."""
        self.sock.settimeout(max(timeout, 1e-4))
        try:
            data, addr = self.sock.recvfrom(65535)
        except TimeoutError:
            return []
        self.peer = (addr[0], addr[1])
        return [m for m in (self.mav.parse_buffer(data) or []) if m.get_type() != "BAD_DATA"]

    def wait(self, pred: Callable[[Any], bool], timeout: float = 5.0) -> Any:
        """Next message satisfying pred (earlier ones are dropped); fails the test on timeout."""
        end = time.monotonic() + timeout
        while True:
            while self.pending:
                m = self.pending.popleft()
                if pred(m):
                    return m
            if time.monotonic() >= end:
                raise AssertionError(f"no matching message within {timeout} s")
            self.pending.extend(self.poll(end - time.monotonic()))

    def wait_type(self, mtype: str, timeout: float = 5.0, pred: Callable[[Any], bool] | None = None) -> Any:
        return self.wait(lambda m: m.get_type() == mtype and (pred is None or pred(m)), timeout)

    def command(self, cmd: int, *params: float, timeout: float = 5.0) -> Any:
        p = [*params, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0][:7]
        self.send(self.mav.command_long_encode(1, 1, cmd, 0, *p))
        return self.wait_type("COMMAND_ACK", timeout, lambda m: m.command == cmd)

    def close(self) -> None:
        self.sock.close()


@contextmanager
def run_sitl(gcs_port: int, params: Path, *extra: str) -> Iterator[Sitl]:
    args = run_parser().parse_args(
        ["--out", f"udpout:127.0.0.1:{gcs_port}", "--params", str(params), "--quiet", *extra]
    )
    sitl = build_sitl(args)
    stop = threading.Event()
    th = threading.Thread(target=sitl.serve, args=(stop.is_set,), daemon=True)
    th.start()
    try:
        yield sitl
    finally:
        stop.set()
        th.join(5.0)
        sitl.t.close()
        sitl.v.params.save()


@pytest.fixture
def gcs() -> Iterator[Gcs]:
    g = Gcs()
    yield g
    g.close()
