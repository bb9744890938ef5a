"""A stop asked during start-up (Ctrl-C while the daemon waits for the vehicle or sets it up) ends the
run at once and never changes the vehicle's mode or arms it."""

from __future__ import annotations

import dataclasses
import time

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from a2cpid_mav.config import Config
from a2cpid_mav.daemon import Daemon, DaemonExit, RunOptions, vehicle_setup
from a2cpid_mav.mavlink.codec import Codec
from a2cpid_mav.mavlink.connection import Connection
from a2cpid_mav.transport import memory_pair


def _daemon(arm: bool) -> tuple[Daemon, Connection]:
    config = Config()
    config = dataclasses.replace(
        config,
        flight=dataclasses.replace(config.flight, take_control=arm, arm=arm),
        link=dataclasses.replace(config.link, heartbeat_wait_s=10.0),
    )
    ours, theirs = memory_pair()
    vehicle = Connection(theirs, Codec(1, 1))
    return Daemon(config, Connection(ours, Codec(1, 191)), RunOptions(), out=None), vehicle


def test_a_stop_while_waiting_for_the_vehicle_ends_the_wait_at_once() -> None:
    daemon, _ = _daemon(arm=True)
    daemon.request_stop()  # as the SIGINT handler does
    started = time.monotonic()
    summary = daemon.run()
    assert time.monotonic() - started < 1.0, "the 10 s heartbeat wait must not run out first"
    assert summary.reason is DaemonExit.STOPPED and summary.steps == 0
    assert daemon.conn.messages_out == 0, "nothing may reach a vehicle that appears later"


def test_a_stop_during_the_set_up_never_sets_the_mode_or_arms(monkeypatch: pytest.MonkeyPatch) -> None:
    daemon, vehicle = _daemon(arm=True)
    changes: list[str] = []
    monkeypatch.setattr(vehicle_setup, "request_streams", lambda *args: daemon.request_stop())
    monkeypatch.setattr(vehicle_setup, "set_mode", lambda conn, mode, observer: changes.append(mode))
    monkeypatch.setattr(vehicle_setup, "arm", lambda conn, observer: changes.append("arm"))
    vehicle.send(
        mavlink2.MAVLink_heartbeat_message(
            mavlink2.MAV_TYPE_QUADROTOR, mavlink2.MAV_AUTOPILOT_ARDUPILOTMEGA, 0, 0, 3, 3
        )
    )
    summary = daemon.run()
    assert changes == [], "a cancelled run leaves the vehicle's mode and arming as they were"
    assert summary.reason is DaemonExit.STOPPED and summary.steps == 0


def test_a_stop_during_the_mode_switch_never_arms(monkeypatch: pytest.MonkeyPatch) -> None:
    daemon, vehicle = _daemon(arm=True)
    changes: list[str] = []

    def set_mode(conn: Connection, mode: str, observer: object) -> None:
        changes.append(mode)
        daemon.request_stop()  # Ctrl-C while the mode change was being acknowledged

    monkeypatch.setattr(vehicle_setup, "request_streams", lambda *args: None)
    monkeypatch.setattr(vehicle_setup, "set_mode", set_mode)
    monkeypatch.setattr(vehicle_setup, "arm", lambda conn, observer: changes.append("arm"))
    monkeypatch.setattr(vehicle_setup, "read_full_scales", lambda conn, scales, observer: (scales, False))
    monkeypatch.setattr(vehicle_setup, "guid_options_to_change", lambda conn, observer: None)
    vehicle.send(
        mavlink2.MAVLink_heartbeat_message(
            mavlink2.MAV_TYPE_QUADROTOR, mavlink2.MAV_AUTOPILOT_ARDUPILOTMEGA, 0, 0, 3, 3
        )
    )
    daemon.run()
    assert changes == ["GUIDED_NOGPS"], "the mode was switched, but a vehicle is never armed after a stop"
