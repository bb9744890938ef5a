"""Byte transports to a vehicle: the only module that touches sockets or serial ports.

:func:`open_transport` takes the pymavlink / MAVProxy connection strings:

=========================================  =====================================================
``udpin:HOST:PORT`` (``udp:`` is an alias)  bind and listen; replies go to the last valid sender
``udpout:HOST:PORT``                        send to HOST:PORT, receive its replies
``tcp:HOST:PORT``                           TCP client
``/dev/ttyACM0,921600`` or ``serial:/dev/ttyACM0:921600``  serial port (pyserial), default 115200 baud
=========================================  =====================================================

MAVSDK-style ``udpin://HOST:PORT`` is accepted too; IPv6 hosts go in brackets (``udpin:[::1]:14540``).
A ``udpin`` listener binds to a loopback address unless the caller passes ``allow_remote=True``: a
listener reachable from other machines accepts commands from them, so it must be asked for explicitly.
A malformed string is a configuration error (exit 2); one that cannot be opened a transport error (4).

:func:`memory_pair` gives two connected in-memory ends for tests.
"""

from __future__ import annotations

import collections
import errno
import ipaddress
import os
import select
import socket
import threading
import time
from types import TracebackType
from typing import Any, Protocol, Self, TypeVar, runtime_checkable

from a2cpid_mav.connection_string import DEFAULT_BAUD, Endpoint, parse_connection_string
from a2cpid_mav.errors import ConfigError, TransportError

__all__ = [
    "DEFAULT_BAUD",
    "MemoryTransport",
    "SerialTransport",
    "TcpTransport",
    "Transport",
    "UdpInTransport",
    "UdpOutTransport",
    "check_connection_string",
    "memory_pair",
    "open_transport",
]

_MAX_DATAGRAM = 65535
_TCP_CHUNK = 4096
# What a connected datagram socket's receive may report of an earlier send (ICMP), or of no data.
_REPORTED_BY_THE_NETWORK = frozenset(
    {
        errno.EAGAIN,
        errno.ECONNREFUSED,
        errno.EHOSTUNREACH,
        errno.ENETUNREACH,
        errno.EHOSTDOWN,
        errno.ENETDOWN,
    }
)


@runtime_checkable
class Transport(Protocol):
    """A bidirectional byte link. ``recv`` returns one datagram or stream chunk, ``None`` on timeout.

    ``url`` names the link in error messages; ``datagrams`` is True when each ``recv`` is one whole
    datagram (UDP, in-memory), False for a byte stream (TCP, serial). A transport is a context manager
    that closes it.

    A datagram the network refuses to send (no route, the interface down, a firewall) is lost as one
    lost on the wire, not an error: ``send_failures`` counts them and ``send_error`` says why the latest
    send failed (``None`` once one went out). A stream that fails (TCP, serial) raises
    :class:`~a2cpid_mav.errors.TransportError`: what was sent of it is unknown.
    """

    url: str
    datagrams: bool
    send_failures: int
    send_error: str | None

    def send(self, data: bytes) -> None: ...

    def recv(self, timeout_s: float) -> bytes | None: ...

    def close(self) -> None: ...

    def __enter__(self) -> Self: ...

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None: ...


class _TransportBase:
    """Context manager support, and the record of failed sends every transport has."""

    send_failures = 0
    send_error: str | None = None

    def close(self) -> None:
        raise NotImplementedError

    def __enter__(self) -> Self:
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        self.close()


def _wait_readable(sock: socket.socket, timeout_s: float, spin_s: float = 0.0) -> bool:
    """Readable within ``timeout_s``? Polled without sleeping for the first ``spin_s`` of it (yielding
    the core between polls, so a peer that shares it still runs)."""
    if spin_s > 0.0 and timeout_s > 0.0:
        deadline = time.perf_counter() + min(spin_s, timeout_s)
        while True:
            if select.select([sock], [], [], 0.0)[0]:
                return True
            if time.perf_counter() >= deadline:
                break
            os.sched_yield()
        timeout_s -= spin_s
    ready, _, _ = select.select([sock], [], [], max(0.0, timeout_s))
    return bool(ready)


class _SocketTransport(_TransportBase):
    """A transport over one socket: the descriptor, the local address and closing are the same for all."""

    url: str
    _sock: socket.socket
    # Busy-poll for up to this long before sleeping in select [s]: a lock-step simulator replies sooner
    # than a sleeping core wakes up. 0 (sleep at once) on a vehicle, where it would only burn CPU.
    spin_s: float = 0.0

    @property
    def local_address(self) -> tuple[str, int]:
        """Our ``(host, port)``: where the peer's datagrams or replies arrive."""
        host, port = self._sock.getsockname()[:2]
        return str(host), int(port)

    def fileno(self) -> int:
        """Socket descriptor, for select()."""
        return self._sock.fileno()

    def close(self) -> None:
        """Close the socket (idempotent)."""
        self._sock.close()

    def _drop_failed_send(self, err: OSError) -> None:
        """Count a datagram the network refused and keep why; a closed socket is an error."""
        if err.errno == errno.EBADF:
            raise TransportError(f"{self.url}: send on a closed socket") from err
        self.send_failures += 1
        self.send_error = str(err)


class UdpInTransport(_SocketTransport):
    """UDP listener on ``(host, port)``; :meth:`send` goes to the peer the caller last accepted.

    :meth:`recv` notes each datagram's sender; the caller makes it the peer with :meth:`learn_sender`
    once the datagram proved valid (a Connection does so for valid MAVLink from the vehicle), so a
    stray or forged datagram cannot redirect what we send. Before any peer is known, sends are dropped
    and counted in ``dropped_no_peer`` (a vehicle speaks first). Port 0 picks a free port, see
    :attr:`local_address`. No SO_REUSEADDR: a second listener on the same port fails instead of
    silently sharing the vehicle's datagrams.
    """

    datagrams = True

    def __init__(self, host: str, port: int, *, url: str | None = None) -> None:
        self.url = url or f"udpin:{host}:{port}"
        family = socket.AF_INET6 if ":" in host else socket.AF_INET
        self._sock = socket.socket(family, socket.SOCK_DGRAM)
        try:
            self._sock.bind((host, port))
        except OSError as err:
            self._sock.close()
            raise TransportError(f"{self.url}: cannot bind: {err.strerror or err}") from err
        self.peer: tuple[Any, ...] | None = None
        self.last_sender: tuple[Any, ...] | None = None
        self.dropped_no_peer = 0

    def learn_sender(self) -> None:
        """Reply to the sender of the last datagram received from now on."""
        if self.last_sender is not None:
            self.peer = self.last_sender

    def send(self, data: bytes) -> None:
        """Send one datagram to the last peer (dropped if none yet, or if the network refuses it)."""
        if self.peer is None:
            self.dropped_no_peer += 1
            return
        try:
            self._sock.sendto(data, self.peer)
        except OSError as err:
            self._drop_failed_send(err)
        else:
            self.send_error = None

    def recv(self, timeout_s: float) -> bytes | None:
        """One datagram, or ``None`` after ``timeout_s`` [s]."""
        if not _wait_readable(self._sock, timeout_s, self.spin_s):
            return None
        try:
            data, addr = self._sock.recvfrom(_MAX_DATAGRAM)
        except (BlockingIOError, ConnectionRefusedError):
            return None
        self.last_sender = addr
        return data


class UdpOutTransport(_SocketTransport):
    """UDP socket connected to ``(host, port)``: sends there, receives only that peer's replies.

    "Connection refused" (nobody listening yet) is not an error on a datagram link: such sends are
    dropped and counted in ``refused``, and recv returns ``None``. Other errors the network reports
    back to a connected socket (host or network unreachable) make recv return ``None`` too.
    """

    datagrams = True

    def __init__(self, host: str, port: int, *, url: str | None = None) -> None:
        self.url = url or f"udpout:{host}:{port}"
        try:
            infos = socket.getaddrinfo(host, port, type=socket.SOCK_DGRAM)
            family, kind, proto, _, addr = infos[0]
            self._sock = socket.socket(family, kind, proto)
        except OSError as err:
            raise TransportError(f"{self.url}: cannot resolve {host!r}: {err}") from err
        try:
            self._sock.connect(addr)
        except OSError as err:
            self._sock.close()
            raise TransportError(f"{self.url}: cannot connect: {err.strerror or err}") from err
        self.refused = 0

    def send(self, data: bytes) -> None:
        """Send one datagram to the peer."""
        try:
            self._sock.send(data)
        except ConnectionRefusedError:  # nobody listens there (yet): the network itself works
            self.refused += 1
            self.send_error = None
        except OSError as err:
            self._drop_failed_send(err)
        else:
            self.send_error = None

    def recv(self, timeout_s: float) -> bytes | None:
        """One datagram from the peer, or ``None`` after ``timeout_s`` [s]."""
        if not _wait_readable(self._sock, timeout_s, self.spin_s):
            return None
        try:
            return self._sock.recv(_MAX_DATAGRAM)
        except OSError as err:
            if err.errno in _REPORTED_BY_THE_NETWORK:  # about an earlier send: nothing to read
                return None
            raise TransportError(f"{self.url}: receive failed: {err}") from err


class TcpTransport(_SocketTransport):
    """TCP client connected to ``(host, port)`` within ``connect_timeout_s`` [s]."""

    datagrams = False

    def __init__(
        self, host: str, port: int, *, url: str | None = None, connect_timeout_s: float = 5.0
    ) -> None:
        self.url = url or f"tcp:{host}:{port}"
        try:
            self._sock = socket.create_connection((host, port), timeout=connect_timeout_s)
        except OSError as err:
            raise TransportError(f"{self.url}: cannot connect: {err.strerror or err}") from err
        self._sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        self._sock.settimeout(None)

    def send(self, data: bytes) -> None:
        """Send all of ``data``."""
        try:
            self._sock.sendall(data)
        except OSError as err:
            raise TransportError(f"{self.url}: send failed: {err}") from err

    def recv(self, timeout_s: float) -> bytes | None:
        """Up to 4 KiB, or ``None`` after ``timeout_s`` [s]; TransportError when the peer closed."""
        if not _wait_readable(self._sock, timeout_s, self.spin_s):
            return None
        try:
            data = self._sock.recv(_TCP_CHUNK)
        except OSError as err:
            raise TransportError(f"{self.url}: receive failed: {err}") from err
        if not data:
            raise TransportError(f"{self.url}: connection closed by the peer")
        return data


class SerialTransport(_TransportBase):
    """Serial port ``device`` at ``baud`` [bit/s] through pyserial (imported only here).

    The port is locked while open (``flock``, as pyserial's ``exclusive``): a second run on the same port
    would read every other chunk of the stream and send commands of its own, so it is refused.
    """

    datagrams = False

    def __init__(self, device: str, baud: int, *, url: str | None = None) -> None:
        self.url = url or f"{device},{baud}"
        try:
            import serial  # optional dependency, only needed for serial links
        except ImportError as err:
            raise TransportError(f"{self.url}: serial links need pyserial (pip install pyserial)") from err
        try:
            self._port: Any = serial.Serial(device, baud, timeout=0, write_timeout=1.0, exclusive=True)
        except (OSError, ValueError, serial.SerialException) as err:
            if getattr(err, "errno", None) == errno.EAGAIN:  # the lock is held
                raise TransportError(
                    f"{self.url}: serial port in use: another program has it open and locked (another "
                    "a2cpid-mav run or gains command?)"
                ) from err
            raise TransportError(f"{self.url}: cannot open serial port: {err}") from err

    def fileno(self) -> int:
        """Port descriptor, for select() (POSIX)."""
        return int(self._port.fileno())

    def send(self, data: bytes) -> None:
        """Write all of ``data``."""
        try:
            self._port.write(data)
        except Exception as err:  # pyserial raises its own SerialException / SerialTimeoutException
            raise TransportError(f"{self.url}: write failed: {err}") from err

    def recv(self, timeout_s: float) -> bytes | None:
        """Whatever arrived within ``timeout_s`` [s] (at least 1 byte), or ``None``."""
        try:
            self._port.timeout = max(0.0, timeout_s)
            first = self._port.read(1)
            if not first:
                return None
            waiting = int(self._port.in_waiting)
            return bytes(first) + (bytes(self._port.read(waiting)) if waiting else b"")
        except Exception as err:  # pyserial raises its own SerialException
            raise TransportError(f"{self.url}: read failed: {err}") from err

    def close(self) -> None:
        """Close the port."""
        self._port.close()


class MemoryTransport(_TransportBase):
    """One end of an in-memory link; every :meth:`send` is one datagram at the other end. Thread safe."""

    datagrams = True

    def __init__(self, url: str) -> None:
        self.url = url
        self._inbox: collections.deque[bytes] = collections.deque()
        self._cond = threading.Condition()
        self._peer: MemoryTransport | None = None
        self._closed = False

    def send(self, data: bytes) -> None:
        """Deliver ``data`` to the other end (dropped if that end is closed)."""
        if self._closed:
            raise TransportError(f"{self.url}: send on a closed transport")
        peer = self._peer
        if peer is None or peer._closed:
            return
        with peer._cond:
            peer._inbox.append(bytes(data))
            peer._cond.notify()

    def recv(self, timeout_s: float) -> bytes | None:
        """The oldest undelivered datagram, waiting up to ``timeout_s`` [s]."""
        with self._cond:
            if not self._inbox:
                self._cond.wait(max(0.0, timeout_s))
            return self._inbox.popleft() if self._inbox else None

    def close(self) -> None:
        """Close this end."""
        self._closed = True


def memory_pair() -> tuple[MemoryTransport, MemoryTransport]:
    """Two connected in-memory transports ``(a, b)``: what ``a`` sends, ``b`` receives, and back."""
    a, b = MemoryTransport("memory:a"), MemoryTransport("memory:b")
    a._peer, b._peer = b, a
    return a, b


def _is_loopback(host: str) -> bool:
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        pass
    try:
        infos = socket.getaddrinfo(host, None)
    except OSError:
        return False
    return bool(infos) and all(ipaddress.ip_address(str(i[4][0]).split("%")[0]).is_loopback for i in infos)


def check_connection_string(url: str, source: str = "--connect") -> Endpoint:
    """What connection string ``url`` names, without opening anything; a malformed one is a
    :class:`ConfigError` naming ``source`` (the option or config key it came from) and the URL."""
    try:
        return parse_connection_string(url)
    except ValueError as err:
        raise ConfigError(f"{source} {url!r}: {err}") from None


def open_transport(
    url: str, *, allow_remote: bool = False, spin_s: float = 0.0, source: str = "--connect"
) -> Transport:
    """Open the transport a connection string names (see the module docstring); a socket transport
    busy-polls for up to ``spin_s`` [s] before it sleeps (serial ports ignore it).

    Raises
    ------
    ConfigError
        The URL is malformed: the message names ``source`` (the option or config key it came from) and
        the URL, and says what is wrong.
    TransportError
        A udpin listener would bind a non-loopback address without ``allow_remote``, or the socket /
        port cannot be opened.
    """
    scheme, host, port = check_connection_string(url, source)
    if scheme == "serial":
        return SerialTransport(host, port, url=url)
    if scheme == "udpin":
        if not allow_remote and not _is_loopback(host):
            raise TransportError(
                f"{url}: refusing to listen on non-loopback address {host!r}; pass --allow-remote "
                "(in a run's config, link.allow_remote) to accept vehicles on other interfaces, or listen "
                "on 127.0.0.1"
            )
        return _spinning(UdpInTransport(host, port, url=url), spin_s)
    if scheme == "udpout":
        return _spinning(UdpOutTransport(host, port, url=url), spin_s)
    return _spinning(TcpTransport(host, port, url=url), spin_s)


_S = TypeVar("_S", bound=_SocketTransport)


def _spinning(transport: _S, spin_s: float) -> _S:
    transport.spin_s = spin_s
    return transport
