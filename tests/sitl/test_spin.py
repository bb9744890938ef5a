"""The SITL's busy-polling receive (``--spin-us``): the same datagrams, sooner; negative is refused."""

from __future__ import annotations

import socket
import threading
import time
from pathlib import Path

import pytest

from sitl.cli import build_sitl, run_parser
from sitl.errors import SitlError
from sitl.transport import OutputSpec, UdpTransport


def test_spinning_receive_gets_datagrams_during_and_after_the_spin() -> None:
    spin_s = 0.05
    transport = UdpTransport([OutputSpec("udpin", "127.0.0.1", 0)], spin_s=spin_s)
    try:
        address = transport.local_address(0)
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sender:
            sender.sendto(b"one", address)
            sender.sendto(b"two", address)
            got = transport.recv(1.0)
            assert [data for _, data, _ in got] == [b"one", b"two"]
            timer = threading.Timer(2 * spin_s, sender.sendto, args=(b"late", address))
            timer.start()
            assert [data for _, data, _ in transport.recv(2.0)] == [b"late"]
            timer.join()
        start = time.perf_counter()
        assert transport.recv(2 * spin_s) == []
        assert time.perf_counter() - start >= 2 * spin_s * 0.9
    finally:
        transport.close()


def test_negative_spin_is_refused(tmp_path: Path) -> None:
    args = run_parser().parse_args(["--spin-us", "-5", "--params", str(tmp_path / "p"), "--quiet"])
    with pytest.raises(SitlError, match="--spin-us -5"):
        build_sitl(args)
