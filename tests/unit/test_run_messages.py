"""What ``run`` tells its user: a link loss says "link lost" once, modes go by their names, and the
first status line shows the link as it is (up once the vehicle's heartbeat and telemetry were heard)."""

from __future__ import annotations

import dataclasses
import io
import threading
import time
from pathlib import Path

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from a2cpid_mav.config import Config
from a2cpid_mav.daemon import Daemon, RunOptions, vehicle_setup
from a2cpid_mav.daemon.connect import open_connection
from a2cpid_mav.mavlink.codec import Codec, MavMessage
from a2cpid_mav.mavlink.connection import Connection
from a2cpid_mav.mavlink.link import LinkEventKind
from a2cpid_mav.mavlink.telemetry import Heartbeat
from a2cpid_mav.transport import memory_pair
from a2cpid_mav.tune_mode import TuneExit, TuneSession
from a2cpid_mav.tune_mode.safety import pilot_abort

from .gains.fakes import MemoryVehicle
from .tune_mode.test_tune_parts import DEFAULTS


def _attitude(_vehicle: MemoryVehicle, time_boot_ms: int) -> list[MavMessage]:
    return [mavlink2.MAVLink_attitude_message(time_boot_ms, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)]


def _heartbeat(custom_mode: int, armed: bool = True) -> Heartbeat:
    return Heartbeat(1, 1, 2, 3, 128 if armed else 0, custom_mode, 4, armed)


def test_a_link_loss_says_link_lost_once() -> None:
    now = [100.0]
    ours, _ = memory_pair()
    daemon = Daemon(Config(), Connection(ours, Codec(1, 191)), RunOptions(), out=None, clock=lambda: now[0])
    daemon.monitor.on_heartbeat(now[0])
    daemon.monitor.on_telemetry(5000, now[0])
    assert [e.kind for e in daemon.monitor.update(now[0])] == [LinkEventKind.UP]
    now[0] += 0.53
    (lost,) = daemon.monitor.update(now[0])
    assert lost.kind is LinkEventKind.LOST and lost.detail == "no usable telemetry for 0.53 s"
    daemon._on_link_event(lost.kind, lost.detail)
    (text,) = [e.text for e in daemon.summary.events]
    assert text == "a2cpid: link lost (no usable telemetry for 0.53 s); not commanding"


@pytest.mark.parametrize(
    ("custom_mode", "name"),
    [
        (0, "STABILIZE"),
        (2, "ALT_HOLD"),
        (5, "LOITER"),
        (6, "RTL"),
        (20, "GUIDED_NOGPS"),
        (29, "29"),
        (99, "99"),
    ],
)
def test_modes_go_by_their_arducopter_names_and_unknown_ones_by_number(custom_mode: int, name: str) -> None:
    assert vehicle_setup.mode_name(custom_mode) == name


def test_a_pilots_mode_change_in_tune_mode_names_both_modes() -> None:
    assert pilot_abort(_heartbeat(2), _heartbeat(5)) == "pilot changed mode (ALT_HOLD -> LOITER)"


def test_tune_mode_says_the_mode_it_starts_tuning_in(tmp_path: Path) -> None:
    base = Config()
    config = dataclasses.replace(
        base,
        tune=dataclasses.replace(base.tune, backup_dir=str(tmp_path)),
        logging=dataclasses.replace(base.logging, tlog=False),
    )
    with MemoryVehicle({**DEFAULTS, "GCS_PID_MASK": 7.0}) as vehicle:  # heartbeats in mode 0
        vehicle.armed = True
        session = TuneSession(config, open_connection(config, None, transport=vehicle.near), out=None)
        thread = threading.Thread(target=session.run, daemon=True)
        thread.start()
        deadline = time.monotonic() + 10.0
        while not any("tuning" in text for text in session.summary.events):
            assert time.monotonic() < deadline, session.summary.events
            time.sleep(0.01)
        session.request_stop()
        thread.join(10.0)
        session.conn.close()
    assert session.summary.reason is TuneExit.STOPPED
    assert "a2cpid tune: vehicle armed in mode STABILIZE; tuning" in session.summary.events


def test_the_first_status_line_shows_the_link_up_once_the_vehicle_was_heard() -> None:
    config = Config()
    config = dataclasses.replace(config, logging=dataclasses.replace(config.logging, status_interval_s=0.2))
    out = io.StringIO()
    with MemoryVehicle({"GUID_OPTIONS": 8.0}, stream=_attitude) as vehicle:
        daemon = Daemon(config, Connection(vehicle.near, Codec(1, 191)), RunOptions(), out=out)
        thread = threading.Thread(target=daemon.run, daemon=True)
        thread.start()
        deadline = time.monotonic() + 5.0
        while not _status_lines(out) and time.monotonic() < deadline:
            time.sleep(0.01)
        daemon.request_stop()
        thread.join(5.0)
    first = _status_lines(out)[0]
    assert first.split()[:3] == ["waiting", "link", "up"], first


def _status_lines(out: io.StringIO) -> list[str]:
    return [line for line in out.getvalue().splitlines() if not line.startswith("[")]
