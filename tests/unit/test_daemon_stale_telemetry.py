"""The daemon never acts on attitude that arrived late (a fake clock drives its message handler)."""

from __future__ import annotations

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from a2cpid_mav.config import Config
from a2cpid_mav.daemon import Daemon, Phase, RunOptions, vehicle_setup
from a2cpid_mav.daemon.status import StatusClock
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
    now[0] = 100.31  # the next one is as late: not acted on either (ages do not count from a late one)
    daemon._on_message(_attitude(1060))
    assert daemon._attitude.time_boot_ms == 1040 and daemon.summary.stale_attitude == 2
    now[0] = 100.07  # one on time again is used (the fake clock steps back: only the offset matters)
    daemon._on_message(_attitude(1070))
    assert daemon._attitude.time_boot_ms == 1070


def _active(now: list[float], monkeypatch: pytest.MonkeyPatch) -> tuple[Daemon, list[str]]:
    """A daemon flying (ACTIVE, a command just sent) on 100 Hz samples that arrived on time; the mode
    switches it asks for are recorded."""
    a, _ = memory_pair()
    daemon = Daemon(Config(), Connection(a, Codec(1, 191)), RunOptions(), out=None, clock=lambda: now[0])
    daemon.intake.gate = TelemetryGate(1, 1)
    switches: list[str] = []
    monkeypatch.setattr(vehicle_setup, "set_mode", lambda _c, mode, _o, **_kw: switches.append(mode))
    for k in range(5):
        now[0] = 100.0 + 0.01 * k
        daemon._on_message(_attitude(1000 + 10 * k))
    daemon.phase = Phase.ACTIVE
    daemon._last_command, daemon._last_command_s = companion_heartbeat(), now[0]
    return daemon, switches


@pytest.mark.parametrize("held_s", [0.4, 1.0])
def test_no_sample_of_a_backlog_that_arrives_at_once_is_acted_on_while_late(
    monkeypatch: pytest.MonkeyPatch, held_s: float
) -> None:
    # The link held the samples and lets them through at once, as a radio or Wi-Fi buffer does (or
    # the daemon itself stalled): each is as old as it is, and the newest ones are on time.
    now = [100.0]
    daemon, switches = _active(now, monkeypatch)
    now[0] = 100.04 + held_s
    n = round(held_s * 100)
    acted_on = []
    for k in range(1, n + 1):
        daemon._on_message(_attitude(1040 + 10 * k))
        acted_on.append(daemon._attitude is not None and daemon._attitude.time_boot_ms == 1040 + 10 * k)
    late = n - 10  # those more than 0.1 s behind
    assert acted_on == [False] * late + [True] * 10
    assert daemon.summary.stale_attitude == late
    assert daemon.phase is Phase.ACTIVE and switches == [], "a backlog ends on time: no hand-back"
    assert daemon.conn.messages_out == 0, "the last command, as old as the backlog, is not sent again"


def test_telemetry_late_for_longer_than_the_telemetry_timeout_hands_back(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    # The link now delays everything by 0.25 s: no sample is usable for control.
    now = [100.0]
    daemon, switches = _active(now, monkeypatch)
    for k in range(1, 60):
        now[0] = 100.04 + 0.01 * k + 0.25
        daemon._on_message(_attitude(1040 + 10 * k))
        if daemon.phase is not Phase.ACTIVE:
            break
    assert daemon.phase is Phase.HANDED_BACK and switches == ["ALT_HOLD"]
    assert 0.5 < (k - 1) * 0.01 <= 0.52, "after link.telemetry_timeout_s of late samples"
    (text,) = [e.text for e in daemon.summary.events if "handing back" in e.text]
    assert text == (
        "a2cpid: handing back: telemetry late for 0.5 s (the last 250 ms behind, limit "
        "safety.max_telemetry_age_s 100 ms)"
    )


def test_a_position_too_old_for_the_attitude_holds_the_last_command() -> None:
    a, vehicle = memory_pair()
    daemon = Daemon(Config(), Connection(a, Codec(1, 191)), RunOptions(), out=None)
    daemon.intake.gate = TelemetryGate(1, 1)
    daemon._on_message(_attitude(5000))
    position = from_mavlink(mavlink2.MAVLink_local_position_ned_message(1000, 0, 0, -1, 0, 0, 0))
    assert isinstance(position, LocalPositionNed)
    daemon._position = position  # 4 s older than the attitude
    daemon.phase = Phase.ACTIVE
    daemon._last_command, daemon._last_command_s = companion_heartbeat(), daemon.clock()  # just sent
    daemon._control_step()
    assert daemon.summary.stale_position == 1 and daemon.summary.steps == 0
    assert daemon.conn.messages_out == 1, "the last command is held, as for a late attitude"
    assert vehicle.recv(0.1) is not None
    assert "late 1" in daemon._status_line(0.0)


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


def test_the_status_rate_is_over_the_time_the_interval_really_took() -> None:
    # A stall of ours (SIGSTOP, a busy core) makes the interval longer than logging.status_interval_s.
    now = [100.0]
    a, _ = memory_pair()
    daemon = Daemon(Config(), Connection(a, Codec(1, 191)), RunOptions(), out=None, clock=lambda: now[0])
    daemon._status_clock = StatusClock(1.0, 100.0, 0)
    now[0] = 105.8
    rate_hz = daemon._status_clock.due(now[0], 77)
    assert rate_hz is not None
    assert "  13.3 Hz" in daemon._status_line(rate_hz)
    assert "control steps 0" in daemon._status_line(rate_hz)


def _position(time_boot_ms: int) -> LocalPositionNed:
    position = from_mavlink(mavlink2.MAVLink_local_position_ned_message(time_boot_ms, 0, 0, -1, 0, 0, 0))
    assert isinstance(position, LocalPositionNed)
    return position


def test_telemetry_slower_than_the_control_rate_is_told_once() -> None:
    # 10 Hz of attitude for a 100 Hz loop: every period is a gap of more than 5 periods, so each one
    # restarts the loop; the pilot's config is wrong, and is told so once, not every step.
    a, _ = memory_pair()
    daemon = Daemon(Config(), Connection(a, Codec(1, 191)), RunOptions(lockstep=True), out=None)
    daemon.intake.gate = TelemetryGate(1, 1)
    daemon.phase = Phase.ACTIVE
    for k in range(30):
        daemon._on_message(_attitude(1000 + 100 * k))
        daemon._position = _position(1000 + 100 * k)
        daemon._control_step()
    told = [e.text for e in daemon.summary.events if "too slow" in e.text]
    assert told == [
        "a2cpid: attitude comes every 100 ms, too slow for control.rate_hz 100 Hz: each step restarts "
        "the loop (no integral, nothing learned); set control.rate_hz to the vehicle's stream rate"
    ]
