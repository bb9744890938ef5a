"""--duration is vehicle time flown, across a restart of the vehicle; a run whose time runs out with
the vehicle gone says so and exits as a link error, not as a run that flew its duration."""

from __future__ import annotations

import dataclasses
import threading
import time

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from a2cpid_mav.config import Config
from a2cpid_mav.daemon import Daemon, DaemonExit, RunOptions
from a2cpid_mav.daemon.vehicle_setup import ARDUCOPTER_MODES
from a2cpid_mav.mavlink.codec import Codec, MavMessage
from a2cpid_mav.mavlink.connection import Connection

from .gains.fakes import MemoryVehicle

# The SITL airframe's full scales: the torque-mode set-up reads them at once instead of timing out.
FULL_SCALES = {
    "SIM_ACT_THR_N": 12.753,
    "SIM_ACT_RLL_N": 3.188,
    "SIM_ACT_PIT_N": 3.188,
    "SIM_ACT_YAW_NM": 0.153,
}


def _config(heartbeat_wait_s: float = 10.0) -> Config:
    config = Config()
    return dataclasses.replace(
        config,
        control=dataclasses.replace(config.control, mode="torque"),
        link=dataclasses.replace(config.link, heartbeat_wait_s=heartbeat_wait_s),
        logging=dataclasses.replace(config.logging, status_interval_s=0.0, tlog=False, step_log=False),
    )


class _Rebooting:
    """The stream of a vehicle that reboots once (its clock back near zero) ``after_s`` into the run."""

    def __init__(self, after_s: float) -> None:
        self.after_s = after_s
        self.first_ms: int | None = None
        self.rebooted_at_ms: int | None = None

    def __call__(self, _vehicle: MemoryVehicle, time_boot_ms: int) -> list[MavMessage]:
        self.first_ms = time_boot_ms if self.first_ms is None else self.first_ms
        if self.rebooted_at_ms is None and time_boot_ms - self.first_ms > self.after_s * 1000:
            self.rebooted_at_ms = time_boot_ms
        shown = time_boot_ms if self.rebooted_at_ms is None else time_boot_ms - self.rebooted_at_ms + 500
        return [
            mavlink2.MAVLink_attitude_message(shown, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0),
            mavlink2.MAVLink_local_position_ned_message(shown, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0),
        ]


def _armed_in_our_mode(vehicle: MemoryVehicle) -> MemoryVehicle:
    vehicle.armed, vehicle.custom_mode = True, ARDUCOPTER_MODES["GUIDED_NOGPS"]
    return vehicle


def test_the_duration_counts_the_time_flown_before_a_restart() -> None:
    stream = _Rebooting(after_s=1.0)
    with MemoryVehicle(FULL_SCALES, stream=stream) as vehicle:
        _armed_in_our_mode(vehicle)
        daemon = Daemon(
            _config(), Connection(vehicle.near, Codec(1, 191)), RunOptions(duration_s=2.5), out=None
        )
        started = time.monotonic()
        summary = daemon.run()
        took_s = time.monotonic() - started
    assert stream.rebooted_at_ms is not None
    assert summary.reason is DaemonExit.DURATION
    assert any("restart" in e.text or "link back" in e.text for e in summary.events)
    # 1 s before the restart and 1.5 s after it; the old count took the wall bound, 2.5 + 10 s.
    assert 2.3 < took_s < 5.0, f"{took_s:.1f} s"


def test_a_run_that_ends_with_the_vehicle_gone_is_a_link_error() -> None:
    with MemoryVehicle(FULL_SCALES, stream=_Rebooting(after_s=1e9)) as vehicle:
        _armed_in_our_mode(vehicle)
        connection = Connection(vehicle.near, Codec(1, 191))
        daemon = Daemon(_config(heartbeat_wait_s=0.5), connection, RunOptions(duration_s=2.0), out=None)
        silence = threading.Timer(1.0, vehicle.__exit__)  # the vehicle falls silent for good
        silence.start()
        summary = daemon.run()
    assert summary.steps > 20, "it flew before the vehicle went"
    assert summary.reason is DaemonExit.VEHICLE_LOST
    assert "not heard again" in summary.reason.value
