"""A hand-back to LOITER or RTL over real UDP; with no GPS fix the vehicle refuses them and the daemon
gives it ALT_HOLD or LAND instead of leaving it in a mode nobody commands."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import pytest

from a2cpid_mav.daemon import RunOptions
from a2cpid_mav.daemon.vehicle_setup import ARDUCOPTER_MODES

from .daemon_harness import GroundStation, flight_config, set_param, sitl_flight

pytestmark = pytest.mark.slow


@pytest.mark.parametrize(
    ("mode", "gps_fix", "expected"),
    [("LOITER", True, "LOITER"), ("LOITER", False, "ALT_HOLD"), ("RTL", True, "RTL"), ("RTL", False, "LAND")],
)
def test_a_position_hand_back_without_a_gps_fix_gives_way(
    tmp_path: Path, mode: str, gps_fix: bool, expected: str
) -> None:
    base = flight_config("rates")
    config = dataclasses.replace(base, flight=dataclasses.replace(base.flight, handback_mode=mode))
    with sitl_flight(tmp_path, "--lockstep") as flight:
        gcs = GroundStation(flight.gcs_port)
        try:
            gcs.hello()
            if not gps_fix:
                set_param(gcs, "SIM_GPS_DISABLE", 1)
            summary = flight.fly(config, RunOptions(duration_s=2.0, log_dir=tmp_path / "logs"))
            heartbeat = gcs.wait_for(lambda hb: hb.custom_mode == ARDUCOPTER_MODES[expected])
            assert heartbeat.armed, "handed back in flight, still armed"
        finally:
            gcs.close()
    texts = [e.text for e in summary.events]
    refusals = [t for t in texts if f"{mode} refused" in t]
    if gps_fix:
        assert refusals == [], texts
    else:
        assert len(refusals) == 1, texts
        assert "MAV_RESULT_FAILED" in refusals[0] and refusals[0].endswith(f"switching to {expected} instead")
        assert not any(t.startswith("a2cpid: could not switch") for t in texts), texts
