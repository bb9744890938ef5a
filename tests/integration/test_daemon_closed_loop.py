"""The daemon flies the bundled SITL over real UDP (lock-step, so fast and deterministic).

Bounds are stated here, measured from the per-step log the daemon writes.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from a2cpid_mav.config import ReferenceConfig
from a2cpid_mav.daemon import RunOptions
from a2cpid_mav.daemon.steplog import read_step_log
from a2cpid_mav.mavlink.tlog import TlogReader

from .daemon_harness import flight_config, sitl_flight

pytestmark = pytest.mark.slow

STEP = ReferenceConfig(
    kind="waypoint", center_x_m=1.0, center_y_m=-0.5, altitude_m=1.5, yaw_amplitude_rad=0.3
)
SQUARE = ReferenceConfig(kind="square", period_s=40.0, start_delay_s=3.0, altitude_m=1.0)


def _fly(tmp_path: Path, mode: str, reference: ReferenceConfig, duration_s: float) -> dict[str, np.ndarray]:
    with sitl_flight(tmp_path, "--lockstep") as flight:
        options = RunOptions(duration_s=duration_s, log_dir=tmp_path / "logs")
        summary = flight.fly(flight_config(mode, reference=reference), options)
    assert summary.steps >= 0.9 * duration_s * 100
    assert summary.step_log_path is not None
    log = read_step_log(summary.step_log_path)
    log["t_s"] = log["t_s"] - log["t_s"][0]
    return log


@pytest.mark.parametrize("mode", ["rates", "torque"])
def test_take_off_hover_and_step(tmp_path: Path, mode: str) -> None:
    log = _fly(tmp_path, mode, STEP, 16.0)
    t = log["t_s"]
    climbed = t > 4.0
    assert np.all(log["z"][climbed] > 0.5), "took off and stayed up"
    settled = t > 12.0
    assert np.max(np.abs(log["z"][settled] - 1.5)) < 0.05
    assert np.max(np.abs(log["x_m"][settled] - 1.0)) < 0.1
    assert np.max(np.abs(log["y_m"][settled] + 0.5)) < 0.1
    assert np.max(np.abs(log["yaw"][settled] - 0.3)) < math.radians(3)
    assert np.max(np.abs(log["roll"][settled])) < math.radians(2)
    assert np.max(np.abs(log["pitch"][settled])) < math.radians(2)


@pytest.mark.parametrize("mode", ["rates", "torque"])
def test_square_path(tmp_path: Path, mode: str) -> None:
    log = _fly(tmp_path, mode, SQUARE, 43.0)
    t = log["t_s"]
    # Each corner is held 10 s; the position must have arrived by the end of the hold.
    for corner_end_s in (13.0, 23.0, 33.0, 43.0):
        i = int(np.searchsorted(t, corner_end_s - 0.05))
        err = math.hypot(log["x_ref_m"][i] - log["x_m"][i], log["y_ref_m"][i] - log["y_m"][i])
        assert err < 0.15, f"{err:.2f} m off at the corner ending {corner_end_s} s"
    flying = t > 3.0
    for axis in ("roll", "pitch"):
        rmse = math.sqrt(np.mean((log[f"{axis}_ref"][flying] - log[axis][flying]) ** 2))
        assert rmse < math.radians(3), f"{axis} tracking RMSE {math.degrees(rmse):.2f} deg"
    assert np.max(np.abs(log["z"][flying] - 1.0)) < 0.05


def test_tlog_is_readable_by_mavutil(tmp_path: Path) -> None:
    from pymavlink import mavutil

    with sitl_flight(tmp_path, "--lockstep") as flight:
        flight.fly(flight_config("rates"), RunOptions(duration_s=2.0, log_dir=tmp_path / "logs"))
    (tlog,) = (tmp_path / "logs").glob("*.tlog")
    types = set()
    reader = mavutil.mavlink_connection(str(tlog))
    while (msg := reader.recv_match()) is not None:
        types.add(msg.get_type())
    assert {"HEARTBEAT", "ATTITUDE", "LOCAL_POSITION_NED", "SET_ATTITUDE_TARGET", "COMMAND_ACK"} <= types
    assert sum(1 for _ in TlogReader(tlog)) > 500


def test_the_step_log_of_a_real_flight_plots(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from a2cpid_mav.cli import main

    with sitl_flight(tmp_path, "--lockstep") as flight:
        summary = flight.fly(flight_config("torque"), RunOptions(duration_s=3.0, log_dir=tmp_path / "logs"))
    assert summary.step_log_path is not None
    assert main(["plot", str(summary.step_log_path), "--out", str(tmp_path / "flight.png")]) == 0
    out = capsys.readouterr().out
    assert f"{summary.steps} control steps" in out
    assert (tmp_path / "flight.png").read_bytes()[:4] == b"\x89PNG"


def test_a_vehicle_handed_over_in_the_air_flies_its_shape_from_there(tmp_path: Path) -> None:
    """Left hovering at 5 m, 3 m north, 2 m east, heading 1 rad (the first run), the vehicle is taken
    over by a daemon with the default reference: it climbs 1 m from where it is and keeps its place and
    heading, where a reference in the local frame would drop it to 1 m over the origin, heading north."""
    away = ReferenceConfig(
        kind="waypoint", origin="home", center_x_m=3.0, center_y_m=-2.0, altitude_m=5.0, yaw_amplitude_rad=1.0
    )
    with sitl_flight(tmp_path, "--lockstep") as flight:
        first = RunOptions(duration_s=14.0, log_dir=tmp_path / "a")
        flight.fly(flight_config("rates", reference=away), first)
        summary = flight.fly(flight_config("rates"), RunOptions(duration_s=8.0, log_dir=tmp_path / "b"))
    assert summary.step_log_path is not None
    log = read_step_log(summary.step_log_path)
    assert abs(log["z"][0] - 5.0) < 0.1 and abs(log["yaw"][0] - 1.0) < 0.05, "handed over where it was left"
    assert np.all(log["z"] > log["z"][0] - 0.1), "no fall"
    assert np.all(np.abs(log["z_ref"] - (log["z"][0] + 1.0)) < 1e-9)
    assert abs(log["z"][-1] - (log["z"][0] + 1.0)) < 0.05
    assert np.all(np.hypot(log["x_m"] - log["x_m"][0], log["y_m"] - log["y_m"][0]) < 0.2)
    assert np.all(np.abs(log["yaw"] - log["yaw"][0]) < math.radians(3))


def test_a_udpout_connection_to_a_vehicle_that_waits_to_be_heard_first_flies(tmp_path: Path) -> None:
    """The SITL's second output listens (udpin), as MAVProxy's --out udpin: does: it answers only once
    it has heard from its client, so the daemon says hello while it waits for the vehicle."""
    import dataclasses

    with sitl_flight(tmp_path, "--lockstep") as flight:
        config = flight_config("torque")
        link = dataclasses.replace(config.link, connect=f"udpout:127.0.0.1:{flight.gcs_port}")
        summary = flight.fly_over(
            dataclasses.replace(config, link=link), RunOptions(duration_s=2.0, log_dir=tmp_path / "logs")
        )
    assert summary.steps > 150
