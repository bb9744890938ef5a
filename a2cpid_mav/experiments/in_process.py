"""The SITL in this process, joined to the daemon by an in-memory link (``--transport memory``).

Composition-root glue like :mod:`a2cpid_mav.sitl_process`: the SITL still meets the daemon only through
MAVLink bytes, here carried by an in-memory pair instead of UDP sockets, with the SITL's loop in a
thread. No ports, no second process: for quick runs and machines where sockets are unwelcome.
"""

from __future__ import annotations

import threading
from collections.abc import Iterator, Sequence
from contextlib import contextmanager

from a2cpid_mav.errors import ConfigError
from a2cpid_mav.transport import MemoryTransport, memory_pair
from sitl.cli import build_sitl, run_parser
from sitl.transport import OutputSpec

__all__ = ["in_process_sitl"]

_NOWHERE = ("in-process", 0)


class _SitlEnd:
    """The vehicle's end of the pair, shaped as the SITL's transport (one output)."""

    def __init__(self, end: MemoryTransport) -> None:
        self._end = end
        self.specs = [OutputSpec("memory", "in-process", 0)]

    def local_address(self, i: int) -> tuple[str, int]:
        return _NOWHERE

    def send(self, i: int, data: bytes) -> None:
        self._end.send(data)

    def learn_peer(self, i: int, addr: tuple[str, int]) -> None:
        """One fixed peer: nothing to learn."""

    def recv(self, timeout_s: float) -> list[tuple[int, bytes, tuple[str, int]]]:
        data = self._end.recv(timeout_s)
        return [] if data is None else [(0, data, _NOWHERE)]

    def close(self) -> None:
        self._end.close()


@contextmanager
def in_process_sitl(sitl_args: Sequence[str]) -> Iterator[MemoryTransport]:
    """Run ``a2cpid-sitl SITL_ARGS`` in a thread; yield the companion's end of the link."""
    from sitl.errors import SitlError

    companion, vehicle = memory_pair()
    try:
        sitl = build_sitl(run_parser().parse_args([*sitl_args, "--quiet"]), transport=_SitlEnd(vehicle))
    except SitlError as err:
        raise ConfigError(str(err)) from None
    stop = threading.Event()
    thread = threading.Thread(target=sitl.serve, args=(stop.is_set,), name="a2cpid-sitl", daemon=True)
    thread.start()
    try:
        yield companion
    finally:
        stop.set()
        thread.join(5.0)
        sitl.t.close()
        companion.close()
