"""The daemon against the bundled SITL process over real UDP, plus a small ground station.

The SITL runs as its own process (as a flight controller is its own hardware); the ground station is
the product's own MAVLink connection on a second SITL output, used to arm, change modes and watch.
"""

from __future__ import annotations

import dataclasses
import errno
import os
import signal
import socket
import subprocess
import threading
import time
from collections import Counter
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from a2cpid_mav.config import Config, ReferenceConfig
from a2cpid_mav.daemon import Daemon, RunOptions, RunSummary
from a2cpid_mav.daemon.connect import open_connection
from a2cpid_mav.daemon.vehicle_setup import ARDUCOPTER_MODES
from a2cpid_mav.errors import LinkError
from a2cpid_mav.mavlink.codec import Codec
from a2cpid_mav.mavlink.connection import Connection
from a2cpid_mav.mavlink.telemetry import Heartbeat, from_mavlink
from a2cpid_mav.sitl_process import SitlProcess, free_udp_port, start_sitl
from a2cpid_mav.transport import UdpInTransport, open_transport


def flight_config(
    mode: str = "rates", *, reference: ReferenceConfig | None = None, arm: bool = True, **sections: Any
) -> Config:
    base = Config()
    config = dataclasses.replace(
        base,
        control=dataclasses.replace(base.control, mode=mode),
        flight=dataclasses.replace(base.flight, take_control=arm, arm=arm),
        logging=dataclasses.replace(base.logging, status_interval_s=0.0),
        reference=reference or base.reference,
    )
    return dataclasses.replace(config, **sections) if sections else config


class GroundStation:
    """A GCS on the SITL's second output (a udpin there): arm, set modes, read heartbeats."""

    def __init__(self, port: int) -> None:
        transport = open_transport(f"udpout:127.0.0.1:{port}")
        self.conn = Connection(transport, Codec(255, 190), adopt_vehicle_sysid=False)
        self.last_heartbeat: Heartbeat | None = None
        self.texts: list[tuple[int, str]] = []  # (source component, text) of every STATUSTEXT seen

    def hello(self, timeout_s: float = 10.0) -> None:
        """Announce ourselves until the vehicle answers (its udpin output learns our address)."""
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            self.conn.send(mavlink2.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3))
            try:
                self.last_heartbeat = self.conn.wait_heartbeat(1.0)
                return
            except LinkError:  # keep knocking until the deadline
                continue
        raise TimeoutError("the SITL never answered the ground station")

    def set_mode(self, name: str) -> None:
        self.conn.command(mavlink2.MAV_CMD_DO_SET_MODE, [1.0, float(ARDUCOPTER_MODES[name])])

    def arm(self) -> None:
        self.conn.command(mavlink2.MAV_CMD_COMPONENT_ARM_DISARM, [1.0])

    def wait_for(self, predicate: Any, timeout_s: float = 10.0) -> Heartbeat:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            for hb in self._poll_heartbeats():
                if predicate(hb):
                    return hb
        raise TimeoutError("heartbeat condition not met")

    def wait_for_text(self, fragment: str, timeout_s: float = 5.0) -> tuple[int, str]:
        """The first STATUSTEXT seen (before or now) that contains ``fragment``: (component, text)."""
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            found = [t for t in self.texts if fragment in t[1]]
            if found:
                return found[0]
            self._poll_heartbeats()
        raise TimeoutError(f"no STATUSTEXT with {fragment!r} within {timeout_s:g} s")

    def _poll_heartbeats(self) -> list[Heartbeat]:
        """The vehicle's heartbeats of one 0.1 s poll; every STATUSTEXT goes to :attr:`texts`."""
        beats = []
        for msg in self.conn.poll(0.1):
            if msg.get_type() == "STATUSTEXT":
                self.texts.append((msg.get_srcComponent(), str(msg.text)))
            hb = from_mavlink(msg)
            if isinstance(hb, Heartbeat) and hb.compid == 1:
                self.last_heartbeat = hb
                beats.append(hb)
        return beats

    def close(self) -> None:
        self.conn.close()


def stream_rates_hz(url: str, vehicle_s: float = 2.5, timeout_s: float = 15.0) -> dict[str, float]:
    """What the SITL sends to the companion listening at ``url``, per message type [Hz of vehicle time],
    counted over ``vehicle_s`` of its ATTITUDE clock (so a loaded machine does not change the rates)."""
    conn = Connection(open_transport(url), Codec(1, 191))
    counts: Counter[str] = Counter()
    first_ms = last_ms = -1
    deadline = time.monotonic() + timeout_s
    try:
        while first_ms < 0 or last_ms - first_ms < vehicle_s * 1000.0:
            if time.monotonic() > deadline:
                raise TimeoutError(f"no {vehicle_s:g} s of ATTITUDE on {url} within {timeout_s:g} s")
            for msg in conn.poll(0.1):
                if msg.get_type() == "ATTITUDE":
                    last_ms = int(msg.time_boot_ms)
                    first_ms = last_ms if first_ms < 0 else first_ms
                if first_ms >= 0:
                    counts[msg.get_type()] += 1
    finally:
        conn.close()
    span_s = (last_ms - first_ms) / 1000.0
    return {mtype: n / span_s for mtype, n in counts.items()}


@dataclass
class Flight:
    sitl: SitlProcess
    gcs_port: int
    tmp: Path
    summary: RunSummary | None = None
    daemon: Daemon | None = None
    thread: threading.Thread | None = None
    errors: list[BaseException] = field(default_factory=list)

    def fly(self, config: Config, options: RunOptions) -> RunSummary:
        """Run the daemon to the end in this thread."""
        return self.fly_over(_connect(config, self.sitl), options)

    def fly_over(self, config: Config, options: RunOptions) -> RunSummary:
        """As :meth:`fly`, over the link ``config`` names (another of the SITL's outputs, say)."""
        connection = open_connection(config, options.log_dir)
        try:
            self.daemon = Daemon(config, connection, options, out=None)
            self.summary = self.daemon.run()
        finally:
            connection.close()
        return self.summary

    def start(self, config: Config, options: RunOptions) -> None:
        """Run the daemon in a background thread (stop it with ``stop``)."""

        def target() -> None:
            try:
                self.fly(config, options)
            except BaseException as err:  # reported by stop()
                self.errors.append(err)

        self.thread = threading.Thread(target=target, daemon=True)
        self.thread.start()
        deadline = time.monotonic() + 10.0
        while self.daemon is None and time.monotonic() < deadline:
            time.sleep(0.01)

    def wait_for_steps(self, steps: int, timeout_s: float = 15.0) -> Daemon:
        """The daemon :meth:`start` started, once it has flown more than ``steps - 1`` control steps."""
        daemon = self.daemon
        assert daemon is not None
        deadline = time.monotonic() + timeout_s
        while daemon.summary.steps < steps:
            assert time.monotonic() < deadline, "the daemon did not fly"
            time.sleep(0.01)
        return daemon

    def stop(self) -> RunSummary:
        assert self.thread is not None and self.daemon is not None
        self.daemon.request_stop()
        self.thread.join(30.0)
        if self.errors:
            raise self.errors[0]
        assert self.summary is not None
        return self.summary

    def restart_sitl(self, extra_args: tuple[str, ...] = ()) -> None:
        self.sitl = start_sitl(
            port=self.sitl.port,
            params_path=self.sitl.params_path,
            extra_args=["--out", f"udpin:127.0.0.1:{self.gcs_port}", *extra_args],
        )


def sigterm_until_exit(process: subprocess.Popen[bytes], timeout_s: float) -> None:
    """SIGTERM ``process`` every 5 ms until it exits (or ``timeout_s`` passes): a burst like ``kill``
    twice or a service manager's, whose later signals land during the orderly stop and its exit."""
    deadline = time.monotonic() + timeout_s
    while process.poll() is None and time.monotonic() < deadline:
        process.send_signal(signal.SIGTERM)
        time.sleep(0.005)


def _connect(config: Config, sitl: SitlProcess) -> Config:
    return dataclasses.replace(config, link=dataclasses.replace(config.link, connect=sitl.companion_url))


@contextmanager
def sitl_flight(tmp_path: Path, *extra_args: str) -> Iterator[Flight]:
    """A SITL process with a ground-station output; yields a :class:`Flight` to run the daemon against."""
    gcs_port = free_udp_port()
    sitl = start_sitl(
        params_path=tmp_path / "eeprom.params",
        extra_args=["--out", f"udpin:127.0.0.1:{gcs_port}", *extra_args],
        stderr_path=tmp_path / "sitl.err",
    )
    flight = Flight(sitl, gcs_port, tmp_path)
    try:
        yield flight
    finally:
        if flight.daemon is not None and flight.thread is not None and flight.thread.is_alive():
            flight.daemon.request_stop()
            flight.thread.join(10.0)
        flight.sitl.stop()


class LossyProxy:
    """UDP relay between a SITL output (it sends to ``port``) and a companion listening on ``companion_port``.

    Every datagram from the vehicle is decoded and re-framed without the messages ``drop(msg)`` selects
    (``dropped`` counts them); the companion's datagrams pass unchanged. Runs in a daemon thread.
    """

    def __init__(self, companion_port: int, drop: Any, on_uplink: Any = None) -> None:
        import socket

        self.drop = drop
        self.on_uplink = on_uplink  # sees every message the companion sends
        self._uplink_parser = mavlink2.MAVLink(None)
        self._uplink_parser.robust_parsing = True
        self.dropped = 0
        self._vehicle_side = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self._vehicle_side.bind(("127.0.0.1", 0))
        self.port: int = self._vehicle_side.getsockname()[1]
        self._companion_side = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self._companion_side.bind(("127.0.0.1", 0))
        self._companion = ("127.0.0.1", companion_port)
        self._vehicle: Any = None
        self._parser = mavlink2.MAVLink(None)
        self._parser.robust_parsing = True
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _filter(self, data: bytes) -> bytes:
        msgs = self._parser.parse_buffer(data) or []
        kept = b""
        for msg in msgs:
            if msg.get_type() == "BAD_DATA":
                continue
            if self.drop(msg):
                self.dropped += 1
            else:
                kept += bytes(msg.get_msgbuf())
        return kept

    def _run(self) -> None:
        import select

        socks = [self._vehicle_side, self._companion_side]
        while not self._stop.is_set():
            ready, _, _ = select.select(socks, [], [], 0.05)
            for sock in ready:
                try:
                    data, addr = sock.recvfrom(65535)
                    if sock is self._vehicle_side:
                        self._vehicle = addr
                        out = self._filter(data)
                        if out:
                            self._companion_side.sendto(out, self._companion)
                    elif self._vehicle is not None:
                        if self.on_uplink is not None:
                            for msg in self._uplink_parser.parse_buffer(data) or []:
                                self.on_uplink(msg)
                        self._vehicle_side.sendto(data, self._vehicle)
                except OSError:
                    continue  # nobody listening yet on the other side

    def close(self) -> None:
        self._stop.set()
        self._thread.join(2.0)
        self._vehicle_side.close()
        self._companion_side.close()


def read_param(gcs: GroundStation, name: str, timeout_s: float = 5.0) -> float:
    """A parameter's value read by the ground station (its own link, not the one under test)."""
    from a2cpid_mav.mavlink.exchange import RetryPolicy
    from a2cpid_mav.mavlink.params import ParamReader

    assert gcs.conn.target_system is not None and gcs.conn.target_component is not None
    while gcs.conn.poll(0.0):
        pass  # PARAM_VALUE echoes of earlier sets are queued here too: an old one would answer the read
    reader = ParamReader(gcs.conn.target_system, gcs.conn.target_component, name, RetryPolicy(0.3, 5))
    return float(gcs.conn.run(reader, timeout_s).value)


def set_param(gcs: GroundStation, name: str, value: float, timeout_s: float = 5.0) -> None:
    """Set an INT32 parameter as the ground station (its own link), confirmed by the echo."""
    from a2cpid_mav.mavlink.exchange import RetryPolicy
    from a2cpid_mav.mavlink.params import ParamSetTransaction

    assert gcs.conn.target_system is not None and gcs.conn.target_component is not None
    while gcs.conn.poll(0.0):
        pass  # an echo of an earlier set (the daemon's, routed here too) would answer this one
    txn = ParamSetTransaction(
        gcs.conn.target_system,
        gcs.conn.target_component,
        name,
        value,
        param_type=mavlink2.MAV_PARAM_TYPE_INT32,
        policy=RetryPolicy(0.3, 5),
    )
    gcs.conn.run(txn, timeout_s)


class RefusingNetwork:
    """A companion's UDP socket, with its sends refused while ``refusing`` (as a kernel refuses them when
    the Wi-Fi or Ethernet drops out: no route to the vehicle); receiving is untouched."""

    def __init__(self, sock: socket.socket) -> None:
        self._sock = sock
        self.refusing = True
        self.refused = 0

    def sendto(self, data: bytes, address: tuple[str, int]) -> int:
        if self.refusing:
            self.refused += 1
            raise OSError(errno.ENETUNREACH, os.strerror(errno.ENETUNREACH))
        return self._sock.sendto(data, address)

    def __getattr__(self, name: str) -> Any:
        return getattr(self._sock, name)


def refuse_sends(conn: Connection) -> RefusingNetwork:
    """From now on ``conn``'s UDP listener has every send refused, until ``refusing`` is cleared."""
    transport = conn.transport
    assert isinstance(transport, UdpInTransport)
    network = RefusingNetwork(transport._sock)
    transport._sock = network  # type: ignore[assignment]
    return network
