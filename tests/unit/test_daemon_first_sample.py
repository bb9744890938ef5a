"""The daemon's start-up against an in-memory vehicle in real time: control never starts on a sample
held longer than safety.max_telemetry_age_s (a slow set-up during a gap in telemetry), and a stop asked
during the set-up changes nothing on the vehicle after it."""

from __future__ import annotations

import dataclasses
import threading
import time
from pathlib import Path
from typing import Any

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from a2cpid_mav.config import Config
from a2cpid_mav.daemon import Daemon, RunOptions, vehicle_setup
from a2cpid_mav.daemon.steplog import read_step_log
from a2cpid_mav.mavlink.codec import Codec, MavMessage
from a2cpid_mav.mavlink.connection import Connection

from .gains.fakes import MemoryVehicle

GUIDED_NOGPS = vehicle_setup.ARDUCOPTER_MODES["GUIDED_NOGPS"]  # the daemon's default mode


def _taking_control(config: Config) -> Config:
    return dataclasses.replace(
        config,
        flight=dataclasses.replace(config.flight, take_control=True, arm=True),
        logging=dataclasses.replace(config.logging, status_interval_s=0.0),
    )


class _OneSampleThenAGap:
    """A stream of one sample, then nothing for ``gap_s`` (the daemon sets up and takes control
    meanwhile), then samples again; ``resumed_ms`` is the vehicle time of the first after the gap."""

    def __init__(self, gap_s: float) -> None:
        self.gap_s = gap_s
        self.gap_ends_s: float | None = None
        self.resumed_ms: int | None = None

    def __call__(self, _vehicle: MemoryVehicle, time_boot_ms: int) -> list[MavMessage]:
        now_s = time.monotonic()
        if self.gap_ends_s is None:
            self.gap_ends_s = now_s + self.gap_s
        elif now_s < self.gap_ends_s:
            return []
        elif self.resumed_ms is None:
            self.resumed_ms = time_boot_ms
        return [
            mavlink2.MAVLink_attitude_message(time_boot_ms, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0),
            mavlink2.MAVLink_local_position_ned_message(time_boot_ms, 0.0, 0.0, -1.0, 0.0, 0.0, 0.0),
        ]


def test_control_never_starts_on_a_sample_held_through_a_slow_set_up(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    request_streams = vehicle_setup.request_streams

    def slow_vehicle(conn: Connection, rate_hz: float, observer: Any, *rest: Any) -> None:
        deadline_s = time.monotonic() + 0.3  # a vehicle slow to acknowledge: the set-up takes that long,
        while time.monotonic() < deadline_s:  # the daemon receiving all the while
            for msg in conn.poll(0.01):
                observer(msg)
        request_streams(conn, rate_hz, observer, *rest)

    monkeypatch.setattr(vehicle_setup, "request_streams", slow_vehicle)
    stream = _OneSampleThenAGap(gap_s=0.6)
    raw_thrust_set = {"GUID_OPTIONS": float(vehicle_setup.GUID_OPTIONS_RAW_THRUST)}  # rates mode reads it
    with MemoryVehicle(raw_thrust_set, stream=stream) as vehicle:
        vehicle.armed, vehicle.custom_mode = True, GUIDED_NOGPS  # ours already: control starts at once
        daemon = Daemon(
            _taking_control(Config()),
            Connection(vehicle.near, Codec(1, 191)),
            RunOptions(log_dir=tmp_path),
            out=None,
        )
        threading.Timer(1.2, daemon.request_stop).start()
        summary = daemon.run()
    assert summary.steps > 0 and stream.resumed_ms is not None
    assert summary.step_log_path is not None
    first_ms = round(read_step_log(summary.step_log_path)["t_s"][0] * 1000.0)
    assert first_ms >= stream.resumed_ms, "the first command came from the sample held from before the gap"


def test_a_stop_asked_while_guid_options_is_read_changes_nothing(monkeypatch: pytest.MonkeyPatch) -> None:
    read = vehicle_setup.guid_options_to_change
    daemons: list[Daemon] = []

    def read_then_ctrl_c(conn: Connection, observer: vehicle_setup.Observer) -> float | None:
        value = read(conn, observer)
        daemons[0].request_stop()
        return value

    monkeypatch.setattr(vehicle_setup, "guid_options_to_change", read_then_ctrl_c)
    config = dataclasses.replace(Config(), control=dataclasses.replace(Config().control, mode="rates"))
    with MemoryVehicle({"GUID_OPTIONS": 0.0}) as vehicle:
        daemons.append(
            Daemon(_taking_control(config), Connection(vehicle.near, Codec(1, 191)), RunOptions(), out=None)
        )
        daemons[0].run()
    assert vehicle.sets == [], "no PARAM_SET after the stop"
    commands = {int(m.command) for m in vehicle.vehicle.received if m.get_type() == "COMMAND_LONG"}
    assert not commands & {mavlink2.MAV_CMD_COMPONENT_ARM_DISARM, mavlink2.MAV_CMD_DO_SET_MODE}
