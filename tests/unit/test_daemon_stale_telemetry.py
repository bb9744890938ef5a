"""The daemon never acts on attitude that arrived late (a fake clock drives its message handler)."""

from __future__ import annotations

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from a2cpid_mav.config import Config
from a2cpid_mav.daemon import Daemon, Phase, RunOptions
from a2cpid_mav.mavlink.codec import Codec
from a2cpid_mav.mavlink.connection import Connection
from a2cpid_mav.mavlink.messages import companion_heartbeat
from a2cpid_mav.mavlink.telemetry import LocalPositionNed, TelemetryGate, from_mavlink
from a2cpid_mav.transport import memory_pair


def _attitude(time_boot_ms: int) -> mavlink2.MAVLink_attitude_message:
    msg = mavlink2.MAVLink_attitude_message(time_boot_ms, 0.01, 0.0, 0.0, 0.0, 0.0, 0.0)
    vehicle = mavlink2.MAVLink(None, srcSystem=1, srcComponent=1)
    (decoded,) = Codec(1, 191).decode(msg.pack(vehicle))
    return decoded


def test_attitude_delayed_past_the_limit_is_never_the_one_acted_on() -> None:
    now = [100.0]
    a, _ = memory_pair()
    daemon = Daemon(Config(), Connection(a, Codec(1, 191)), RunOptions(), out=None, clock=lambda: now[0])
    daemon.intake.gate = TelemetryGate(1, 1)
    for k in range(5):  # on time: 10 ms apart, arriving 10 ms apart
        now[0] = 100.0 + 0.01 * k
        daemon._on_message(_attitude(1000 + 10 * k))
    assert daemon._attitude is not None and daemon._attitude.time_boot_ms == 1040
    now[0] = 100.05 + 0.25  # stamped 10 ms later, arrives 250 ms late
    daemon._on_message(_attitude(1050))
    assert daemon._attitude.time_boot_ms == 1040, "the late sample must not become the one acted on"
    assert daemon.summary.stale_attitude == 1
    # Ages count afresh from the late one: the next sample, on time after it, is used.
    now[0] = 100.31
    daemon._on_message(_attitude(1060))
    assert daemon._attitude.time_boot_ms == 1060


def test_a_position_too_old_for_the_attitude_holds_the_last_command() -> None:
    a, vehicle = memory_pair()
    daemon = Daemon(Config(), Connection(a, Codec(1, 191)), RunOptions(), out=None)
    daemon.intake.gate = TelemetryGate(1, 1)
    daemon._on_message(_attitude(5000))
    position = from_mavlink(mavlink2.MAVLink_local_position_ned_message(1000, 0, 0, -1, 0, 0, 0))
    assert isinstance(position, LocalPositionNed)
    daemon._position = position  # 4 s older than the attitude
    daemon.phase = Phase.ACTIVE
    daemon._last_command = companion_heartbeat()  # stands for the last command sent
    daemon._control_step()
    assert daemon.summary.stale_position == 1 and daemon.summary.steps == 0
    assert daemon.conn.messages_out == 1, "the last command is held, as for a late attitude"
    assert vehicle.recv(0.1) is not None
    assert "late 1" in daemon._status_line()


@pytest.mark.parametrize(("late_s", "acted_on"), [(0.05, True), (0.15, False)])
def test_the_lateness_limit_is_the_configured_one(late_s: float, acted_on: bool) -> None:
    now = [100.0]
    a, _ = memory_pair()
    daemon = Daemon(Config(), Connection(a, Codec(1, 191)), RunOptions(), out=None, clock=lambda: now[0])
    daemon.intake.gate = TelemetryGate(1, 1)
    assert daemon.config.safety.max_telemetry_age_s == 0.1
    for k in range(5):
        now[0] = 100.0 + 0.01 * k
        daemon._on_message(_attitude(1000 + 10 * k))
    now[0] = 100.05 + late_s  # stamped 10 ms after the last one, arrives late_s late
    daemon._on_message(_attitude(1050))
    assert daemon._attitude is not None and (daemon._attitude.time_boot_ms == 1050) == acted_on
    assert daemon.summary.stale_attitude == (0 if acted_on else 1)


@pytest.mark.parametrize(("older_ms", "acted_on"), [(50, True), (150, False)])
def test_the_position_age_limit_is_the_configured_one(older_ms: int, acted_on: bool) -> None:
    a, _ = memory_pair()
    daemon = Daemon(Config(), Connection(a, Codec(1, 191)), RunOptions(), out=None)
    daemon.intake.gate = TelemetryGate(1, 1)
    daemon._on_message(_attitude(5000))
    position = from_mavlink(mavlink2.MAVLink_local_position_ned_message(5000 - older_ms, 0, 0, -1, 0, 0, 0))
    assert isinstance(position, LocalPositionNed)
    daemon._position = position
    daemon.phase = Phase.ACTIVE
    daemon._control_step()
    assert daemon.summary.stale_position == (0 if acted_on else 1)
    assert daemon.summary.steps == (1 if acted_on else 0)
