"""Real sockets on loopback with ephemeral ports; a tiny fake vehicle thread answers over UDP."""

from __future__ import annotations

import errno
import importlib.util
import math
import os
import socket
import sys
import threading
import time
import types
from collections.abc import Iterator
from typing import ClassVar

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from a2cpid_mav.errors import CommandError, ConfigError, LinkError, TransportError
from a2cpid_mav.mavlink.codec import Codec
from a2cpid_mav.mavlink.connection import Connection
from a2cpid_mav.mavlink.exchange import RetryPolicy
from a2cpid_mav.mavlink.params import ParamSetTransaction
from a2cpid_mav.transport import (
    TcpTransport,
    UdpInTransport,
    UdpOutTransport,
    open_transport,
)

RECV_S = 2.0  # generous: only the failure path ever waits this long


def _udpin() -> UdpInTransport:
    t = open_transport("udpin:127.0.0.1:0")
    assert isinstance(t, UdpInTransport)
    return t


def test_udpin_udpout_round_trip() -> None:
    with _udpin() as server:
        port = server.local_address[1]
        with open_transport(f"udpout:127.0.0.1:{port}") as client:
            server.send(b"before any peer")  # dropped: nobody to answer yet
            assert server.dropped_no_peer == 1
            client.send(b"ping")
            assert server.recv(RECV_S) == b"ping"
            assert server.peer is None, "a datagram alone does not choose where replies go"
            server.learn_sender()
            assert server.peer is not None
            server.send(b"pong")
            assert client.recv(RECV_S) == b"pong"
            assert client.recv(0.0) is None


def test_a_stray_datagram_cannot_redirect_the_command_stream() -> None:
    # A listener replies to the sender of the last valid MAVLink from the vehicle's own component, not
    # to whoever sent last: here junk and others' frames arrive after the vehicle's.
    with _udpin() as server:
        conn = Connection(server, Codec(1, 191))
        port = server.local_address[1]
        with (
            socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as vehicle,
            socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as stranger,
        ):
            for sock in (vehicle, stranger):
                sock.bind(("127.0.0.1", 0))
                sock.settimeout(0.3)
            mav = mavlink2.MAVLink(None, srcSystem=1, srcComponent=1)
            vehicle.sendto(mav.heartbeat_encode(2, 3, 0, 0, 3).pack(mav), ("127.0.0.1", port))
            assert conn.wait_heartbeat(RECV_S).sysid == 1
            stranger.sendto(b"\x00 garbage, not MAVLink", ("127.0.0.1", port))
            other = mavlink2.MAVLink(None, srcSystem=7, srcComponent=1)  # valid, but not the vehicle
            stranger.sendto(other.heartbeat_encode(6, 8, 0, 0, 4).pack(other), ("127.0.0.1", port))
            # Valid and of the vehicle's system, but another component (a camera, or anyone unsigned).
            camera = mavlink2.MAVLink(None, srcSystem=1, srcComponent=100)
            stranger.sendto(camera.heartbeat_encode(30, 8, 0, 0, 4).pack(camera), ("127.0.0.1", port))
            deadline = time.monotonic() + RECV_S
            while conn.messages_in < 3:  # the junk, then the valid heartbeats of another system and component
                assert time.monotonic() < deadline, "the stranger's datagrams never arrived"
                conn.poll(0.05)
            conn.send(mavlink2.MAVLink_heartbeat_message(18, 8, 0, 0, 4, 3))
            assert vehicle.recvfrom(1024)[0], "the command goes to the vehicle"
            with pytest.raises(TimeoutError):
                stranger.recvfrom(1024)


def test_spinning_transports_deliver_and_time_out() -> None:
    # Busy-polling changes how the wait is spent, not what arrives: a datagram sent during the spin,
    # one sent after it (caught by the sleeping select) and a timeout with nothing sent.
    spin_s = 0.05
    server = open_transport("udpin:127.0.0.1:0", spin_s=spin_s)
    with server:
        assert isinstance(server, UdpInTransport) and server.spin_s == spin_s
        port = server.local_address[1]
        with open_transport(f"udpout:127.0.0.1:{port}", spin_s=spin_s) as client:
            client.send(b"during the spin")
            assert server.recv(RECV_S) == b"during the spin"
            timer = threading.Timer(2 * spin_s, client.send, args=(b"after the spin",))
            timer.start()
            assert server.recv(RECV_S) == b"after the spin"
            timer.join()
            start = time.perf_counter()
            assert server.recv(2 * spin_s) is None
            assert time.perf_counter() - start >= 2 * spin_s * 0.9
            assert server.recv(0.0) is None


def test_udp_alias_and_localhost_are_loopback() -> None:
    for url in ("udp:127.0.0.1:0", "udpin:localhost:0", "udpin://127.0.0.1:0"):
        with open_transport(url) as t:
            assert isinstance(t, UdpInTransport)
            assert t.local_address[0] == "127.0.0.1"


def test_non_loopback_listener_needs_allow_remote() -> None:
    with pytest.raises(TransportError, match=r"udpin:0\.0\.0\.0:0: .*non-loopback.*--allow-remote"):
        open_transport("udpin:0.0.0.0:0")
    with open_transport("udpin:0.0.0.0:0", allow_remote=True) as t:
        assert isinstance(t, UdpInTransport)
        assert t.local_address[0] == "0.0.0.0"


@pytest.mark.parametrize(
    ("url", "what"),
    [
        ("nonsense", "unknown connection string"),
        ("ftp:host:21", "unknown scheme 'ftp'"),
        ("udpin:127.0.0.1", "expected HOST:PORT"),
        ("udpin:127.0.0.1:99999", "port must be a number"),
        ("udpout:127.0.0.1:abc", "port must be a number"),
        ("udpout::14550", "needs a host"),
        ("tcp:127.0.0.1:0", "needs a host and a port"),
        ("udpin:[::1:14550", r"expected \[IPV6\]:PORT"),
        ("/dev/ttyS0,fast", "baud rate must be a positive integer"),
    ],
)
def test_url_errors_name_the_url(url: str, what: str) -> None:
    with pytest.raises(ConfigError, match=what) as info:  # the configuration's error (exit 2)
        open_transport(url)
    assert url in str(info.value) and str(info.value).startswith("--connect ")


def test_bind_failures_are_transport_errors() -> None:
    with _udpin() as first:
        port = first.local_address[1]
        with pytest.raises(TransportError, match=f"udpin:127.0.0.1:{port}: cannot bind"):
            open_transport(f"udpin:127.0.0.1:{port}")  # in use: no silent port sharing
    with pytest.raises(TransportError, match="cannot bind"):
        open_transport("udpin:192.0.2.1:0", allow_remote=True)  # not an address of this host


def test_udpout_without_listener_does_not_raise() -> None:
    probe = _udpin()
    port = probe.local_address[1]
    probe.close()  # nobody listens there now
    with open_transport(f"udpout:127.0.0.1:{port}") as client:
        assert isinstance(client, UdpOutTransport)
        client.send(b"x")
        assert client.recv(0.05) is None
        client.send(b"y")  # the ICMP refusal of the first send is swallowed


def _refused_by_the_kernel(server: UdpInTransport) -> tuple[str, int]:
    """Point ``server``'s replies at the broadcast address, which a socket without SO_BROADCAST may
    not send to (EACCES): a real send error from the kernel. Returns the real peer."""
    assert server.peer is not None
    real_peer = server.peer
    server.peer = ("255.255.255.255", real_peer[1])
    return real_peer


def test_a_datagram_the_network_refuses_is_dropped_counted_and_said_why() -> None:
    with _udpin() as server:
        with open_transport(f"udpout:127.0.0.1:{server.local_address[1]}") as client:
            client.send(b"ping")
            assert server.recv(RECV_S) == b"ping"
            server.learn_sender()
            real_peer = _refused_by_the_kernel(server)
            server.send(b"lost")
            server.send(b"lost too")
            assert server.send_failures == 2
            assert server.send_error == "[Errno 13] Permission denied"
            server.peer = real_peer  # the network is back
            server.send(b"pong")
            assert server.send_error is None and server.send_failures == 2
            assert client.recv(RECV_S) == b"pong" and client.recv(0.0) is None
        server.close()
        with pytest.raises(TransportError, match="send on a closed socket"):
            server.send(b"after close")  # our own mistake, not the network's


def test_an_exchange_or_a_wait_whose_sends_failed_says_so() -> None:
    with _udpin() as server, open_transport(f"udpout:127.0.0.1:{server.local_address[1]}") as client:
        client.send(b"ping")
        server.recv(RECV_S)
        server.learn_sender()
        _refused_by_the_kernel(server)
        conn = Connection(server, Codec(1, 191))
        conn.target_system, conn.target_component = 1, 1
        with pytest.raises(CommandError) as refused:
            conn.command(mavlink2.MAV_CMD_DO_SET_MODE, [1.0, 4.0], policy=RetryPolicy(0.05, 2))
        assert str(refused.value).endswith(
            "; 3 of our sends failed, the last with [Errno 13] Permission denied"
        )
        assert conn.messages_out == 0, "what never went out is not counted as sent"
        hello = mavlink2.MAVLink_heartbeat_message(18, 8, 0, 0, 0, 3)
        with pytest.raises(LinkError, match=r"received\); 1 of our sends failed, the last with \[Errno 13"):
            conn.wait_heartbeat(0.3, hello=hello)


class _NetworkReports:
    """A connected socket's stand-in whose receive reports an earlier send's ICMP error."""

    def __init__(self, readable: socket.socket, errno_code: int) -> None:
        self._readable, self._errno = readable, errno_code

    def fileno(self) -> int:
        return self._readable.fileno()

    def recv(self, size: int) -> bytes:
        raise OSError(self._errno, os.strerror(self._errno))


@pytest.mark.parametrize("errno_code", [errno.EHOSTUNREACH, errno.ENETUNREACH])
def test_udpout_takes_an_unreachable_report_as_nothing_to_read(errno_code: int) -> None:
    with _udpin() as server, open_transport(f"udpout:127.0.0.1:{server.local_address[1]}") as client:
        assert isinstance(client, UdpOutTransport)
        readable = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        readable.bind(("127.0.0.1", 0))
        readable.sendto(b"wake", readable.getsockname())
        real = client._sock
        client._sock = _NetworkReports(readable, errno_code)  # type: ignore[assignment]
        try:
            assert client.recv(RECV_S) is None
        finally:
            client._sock = real
            readable.close()


def test_serial_without_pyserial_is_a_clear_error(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setitem(sys.modules, "serial", None)  # makes `import serial` fail
    for url in ("/dev/ttyAMA0,921600", "serial:/dev/ttyAMA0:921600"):
        with pytest.raises(TransportError, match="pyserial"):
            open_transport(url)


@pytest.mark.skipif(importlib.util.find_spec("serial") is None, reason="pyserial is not installed")
def test_serial_missing_port_is_a_clear_error() -> None:
    with pytest.raises(TransportError, match="cannot open serial port"):
        open_transport("/dev/does-not-exist,57600")


def test_tcp_round_trip_and_peer_close() -> None:
    listener = socket.create_server(("127.0.0.1", 0))
    port = listener.getsockname()[1]
    with open_transport(f"tcp:127.0.0.1:{port}") as client:
        assert isinstance(client, TcpTransport)
        peer, _ = listener.accept()
        client.send(b"hello")
        assert peer.recv(16) == b"hello"
        peer.sendall(b"world")
        assert client.recv(RECV_S) == b"world"
        peer.close()
        with pytest.raises(TransportError, match="closed by the peer"):
            client.recv(RECV_S)
    listener.close()
    with pytest.raises(TransportError, match="cannot connect"):
        open_transport(f"tcp:127.0.0.1:{port}")


class UdpVehicle:
    """Speaks first (heartbeat at 20 Hz) to the companion's udpin port and echoes PARAM_SET."""

    def __init__(self, port: int, drop_first_echo: bool) -> None:
        self.transport = UdpOutTransport("127.0.0.1", port)
        self.codec = Codec(1, 1)
        self.params = {"ATC_RAT_RLL_P": 0.135}
        self.drop_next_echo = drop_first_echo
        self.sets = 0
        self.stop = threading.Event()
        self.thread = threading.Thread(target=self._run, daemon=True)

    def _run(self) -> None:
        hb = mavlink2.MAVLink_heartbeat_message(2, 3, 1, 0, 3, 3)
        while not self.stop.is_set():
            self.transport.send(self.codec.encode(hb))
            data = self.transport.recv(0.05)
            for msg in self.codec.decode(data or b""):
                if msg.get_type() == "PARAM_SET" and msg.param_id in self.params:
                    self.sets += 1
                    self.params[msg.param_id] = msg.param_value
                    echo = mavlink2.MAVLink_param_value_message(
                        msg.param_id.encode(), msg.param_value, 9, 1, 0
                    )
                    if self.drop_next_echo:
                        self.drop_next_echo = False
                        continue
                    self.transport.send(self.codec.encode(echo))


@pytest.fixture
def udp_vehicle() -> Iterator[tuple[Connection, UdpVehicle]]:
    server = _udpin()
    vehicle = UdpVehicle(server.local_address[1], drop_first_echo=True)
    vehicle.thread.start()
    conn = Connection(server, Codec(255, 191))
    yield conn, vehicle
    vehicle.stop.set()
    vehicle.thread.join(5.0)
    vehicle.transport.close()
    conn.close()


def test_param_set_over_real_udp_with_a_lost_echo(udp_vehicle: tuple[Connection, UdpVehicle]) -> None:
    conn, vehicle = udp_vehicle
    hb = conn.wait_heartbeat(5.0)
    assert (hb.sysid, hb.compid) == (1, 1)
    txn = ParamSetTransaction(1, 1, "ATC_RAT_RLL_P", 0.2, policy=RetryPolicy(timeout_s=0.2, retries=5))
    pv = conn.run(txn, timeout_s=10.0)
    assert math.isclose(pv.value, 0.2, rel_tol=1e-6)
    assert txn.attempts >= 2 and vehicle.sets >= 2
    assert conn.stats.bad_frames == 0


class _FakeSerialPort:
    opened: ClassVar[list[tuple[str, int]]] = []

    def __init__(self, device: str, baud: int, timeout: float, write_timeout: float, exclusive: bool) -> None:
        assert exclusive, "always locked"
        self.opened.append((device, baud))
        self.timeout = timeout
        self.buffer = b""
        self.in_waiting = 0

    def write(self, data: bytes) -> None:
        self.buffer += data
        self.in_waiting = len(self.buffer)

    def read(self, n: int) -> bytes:
        out, self.buffer = self.buffer[:n], self.buffer[n:]
        self.in_waiting = len(self.buffer)
        return out

    def close(self) -> None:
        pass


def test_serial_urls_and_loopback_read_with_a_fake_pyserial(monkeypatch: pytest.MonkeyPatch) -> None:
    fake = types.SimpleNamespace(Serial=_FakeSerialPort, SerialException=OSError)
    monkeypatch.setitem(sys.modules, "serial", fake)
    _FakeSerialPort.opened.clear()
    for url in ("/dev/ttyAMA0,921600", "serial:/dev/ttyAMA0:921600", "/dev/ttyUSB0"):
        open_transport(url).close()
    assert _FakeSerialPort.opened == [
        ("/dev/ttyAMA0", 921600),
        ("/dev/ttyAMA0", 921600),
        ("/dev/ttyUSB0", 115200),
    ]
    port = open_transport("/dev/ttyS1,57600")
    assert port.recv(0.0) is None
    port.send(b"abc")  # the fake port loops writes back
    assert port.recv(0.0) == b"abc"


@pytest.mark.skipif(importlib.util.find_spec("serial") is None, reason="pyserial is not installed")
def test_a_serial_link_on_a_real_tty_carries_mavlink_and_a_second_run_is_refused() -> None:
    # A pseudo-terminal stands for the flight controller's UART: the vehicle writes on its master side.
    master, slave = os.openpty()
    device = os.ttyname(slave)
    try:
        in_use = f"{device},57600: serial port in use: another program"
        with open_transport(f"{device},921600"), pytest.raises(TransportError, match=in_use):
            open_transport(f"{device},57600")
        with open_transport(f"serial:{device}:921600") as port:  # free again once closed
            conn = Connection(port, Codec(1, 191))
            heartbeat = Codec(1, 1).encode(mavlink2.MAVLink_heartbeat_message(2, 3, 1, 0, 3, 3))
            os.write(master, heartbeat[:7])  # a frame may arrive in pieces on a stream
            os.write(master, heartbeat[7:])
            hb = conn.wait_heartbeat(RECV_S)
            assert (hb.sysid, hb.compid) == (1, 1)
            conn.send(mavlink2.MAVLink_heartbeat_message(18, 8, 0, 0, 4, 3))
            (echoed,) = Codec(1, 1).decode(os.read(master, 280))
            assert echoed.get_type() == "HEARTBEAT" and echoed.get_srcComponent() == 191
    finally:
        os.close(master)
        os.close(slave)


def test_two_vehicles_with_the_same_ids_each_reached_when_in_the_mode_asked_for() -> None:
    # Two vehicles with the same ids take turns as the listener's peer; a hand-back meant for the one in
    # the companion's mode went to whichever was heard last. Real sockets: one vehicle in GUIDED_NOGPS
    # (20), the other in LOITER (5), both sending to one listener.
    with _udpin() as server:
        port = server.local_address[1]
        conn = Connection(server, Codec(1, 191))
        flown, other = (socket.socket(socket.AF_INET, socket.SOCK_DGRAM) for _ in range(2))
        try:
            for sock, mode in ((flown, 20), (other, 5)):
                sock.bind(("127.0.0.1", 0))
                sock.settimeout(RECV_S)
                mav = mavlink2.MAVLink(None, srcSystem=1, srcComponent=1)
                heartbeat = mav.heartbeat_encode(2, 3, 129, mode, 4).pack(mav)
                if mode == 20:  # the first heartbeat names the vehicle, the next is kept with its address
                    sock.sendto(bytes(heartbeat), ("127.0.0.1", port))
                    conn.wait_heartbeat(RECV_S)
                sock.sendto(bytes(heartbeat), ("127.0.0.1", port))
                deadline = time.monotonic() + RECV_S
                while not conn.poll(0.1) and time.monotonic() < deadline:
                    pass
            last_heard = server.peer
            assert last_heard == other.getsockname()
            switch = mavlink2.MAVLink_command_long_message(1, 1, 176, 0, 1.0, 2.0, 0, 0, 0, 0, 0)
            assert conn.send_to_vehicles_in_mode(switch, 20) == 1
            parser = mavlink2.MAVLink(None)
            (got,) = parser.parse_buffer(flown.recv(512)) or []
            assert got.get_type() == "COMMAND_LONG" and got.param2 == 2.0
            other.settimeout(0.2)
            with pytest.raises(TimeoutError):
                other.recv(512)  # the vehicle in LOITER is left alone
            assert server.peer == last_heard, "the listener's peer is as it was"
            assert conn.send_to_vehicles_in_mode(switch, 4) == 0  # no vehicle in GUIDED
        finally:
            flown.close()
            other.close()
