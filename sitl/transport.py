"""UDP outputs: the only code of the SITL that touches sockets.

`udpout:HOST:PORT` sends to HOST:PORT from an ephemeral local port and takes replies arriving there.
`udpin:HOST:PORT` listens on HOST:PORT and replies to whoever sent last (nothing is sent before that).
Local sockets bind to loopback unless `bind_all` is set.
"""

from __future__ import annotations

import os
import select
import socket
import time
from dataclasses import dataclass
from typing import Protocol

from .errors import SitlError

__all__ = ["DEFAULT_OUTPUTS", "OutputSpec", "SitlTransport", "UdpTransport", "parse_output"]

DEFAULT_OUTPUTS = ("udpout:127.0.0.1:14550", "udpout:127.0.0.1:14540")


@dataclass(frozen=True)
class OutputSpec:
    kind: str  # "udpout" or "udpin"
    host: str
    port: int

    def __str__(self) -> str:
        return f"{self.kind}:{self.host}:{self.port}"


def parse_output(url: str) -> OutputSpec:
    parts = url.split(":")
    if len(parts) != 3 or parts[0] not in ("udpout", "udpin"):
        raise SitlError(f"--out {url!r}: expected udpout:HOST:PORT or udpin:HOST:PORT")
    kind, host, port_txt = parts
    try:
        port = int(port_txt)
    except ValueError:
        raise SitlError(f"--out {url!r}: port {port_txt!r} is not a number") from None
    if not 0 <= port <= 65535 or (kind == "udpout" and port == 0):
        raise SitlError(f"--out {url!r}: port out of range")
    return OutputSpec(kind, host or "127.0.0.1", port)


class SitlTransport(Protocol):
    """What the SITL's run loops need of a transport: UDP here, or an in-process link a host provides."""

    specs: list[OutputSpec]

    def local_address(self, i: int) -> tuple[str, int]: ...

    def send(self, i: int, data: bytes) -> None: ...

    def learn_peer(self, i: int, addr: tuple[str, int]) -> None: ...

    def recv(self, timeout_s: float) -> list[tuple[int, bytes, tuple[str, int]]]: ...

    def close(self) -> None: ...


class UdpTransport:
    def __init__(self, specs: list[OutputSpec], bind_all: bool = False, spin_s: float = 0.0) -> None:
        self.specs = specs
        self.spin_s = spin_s
        self.socks: list[socket.socket] = []
        self.peers: list[tuple[str, int] | None] = []
        self.tx_errors = 0
        local = "0.0.0.0" if bind_all else "127.0.0.1"
        try:
            for spec in specs:
                s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
                s.setblocking(False)
                self.socks.append(s)
                if spec.kind == "udpout":
                    s.bind((local, 0))
                    self.peers.append((socket.gethostbyname(spec.host), spec.port))
                else:
                    if spec.host in ("0.0.0.0", "") and not bind_all:
                        raise SitlError(f"{spec}: listening on all interfaces needs --bind-all")
                    s.bind((spec.host, spec.port))
                    self.peers.append(None)
        except OSError as exc:
            self.close()
            raise SitlError(f"cannot open {spec}: {exc.strerror or exc}") from exc
        except SitlError:
            self.close()
            raise

    def local_address(self, i: int) -> tuple[str, int]:
        addr = self.socks[i].getsockname()
        return (str(addr[0]), int(addr[1]))

    def send(self, i: int, data: bytes) -> None:
        peer = self.peers[i]
        if peer is None:
            return
        try:
            self.socks[i].sendto(data, peer)
        except OSError:  # peer not listening (ICMP refused) or buffer full: UDP is lossy anyway
            self.tx_errors += 1

    def learn_peer(self, i: int, addr: tuple[str, int]) -> None:
        """A udpin output replies to ``addr`` from now on (udpout outputs keep their fixed peer)."""
        if self.specs[i].kind == "udpin":
            self.peers[i] = addr

    def recv(self, timeout_s: float) -> list[tuple[int, bytes, tuple[str, int]]]:
        """Every datagram that arrives within timeout_s (returns as soon as something is readable), with
        its sender. The caller decides whether a udpin output learns that sender (:meth:`learn_peer`).

        With ``spin_s`` the sockets are polled without sleeping for up to that long first: in lock-step
        the reply comes within a fraction of a millisecond, sooner than an idle core wakes up."""
        got: list[tuple[int, bytes, tuple[str, int]]] = []
        if self.spin_s > 0.0:
            deadline = time.perf_counter() + min(self.spin_s, timeout_s)
            while True:
                self._drain(self.socks, got)
                if got or time.perf_counter() >= deadline:
                    break
                os.sched_yield()  # a companion sharing this core gets it at once
            if got:
                return got
            timeout_s -= self.spin_s
        try:
            ready, _, _ = select.select(self.socks, [], [], max(0.0, timeout_s))
        except (OSError, ValueError):
            return []
        self._drain(ready, got)
        return got

    def _drain(self, socks: list[socket.socket], got: list[tuple[int, bytes, tuple[str, int]]]) -> None:
        for s in socks:
            i = self.socks.index(s)
            while True:
                try:
                    data, addr = s.recvfrom(65535)
                except (BlockingIOError, InterruptedError):
                    break
                except OSError:  # e.g. ECONNREFUSED reported on a later recv
                    break
                got.append((i, data, (str(addr[0]), int(addr[1]))))

    def close(self) -> None:
        for s in self.socks:
            s.close()
        self.socks = []
