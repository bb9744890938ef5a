"""A hand-back to LOITER over real UDP: the vehicle holds its position, or, with no GPS fix, refuses
LOITER and the daemon gives it ALT_HOLD instead of leaving it in a mode nobody commands."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import pytest

from a2cpid_mav.daemon import RunOptions
from a2cpid_mav.daemon.vehicle_setup import ARDUCOPTER_MODES

from .daemon_harness import GroundStation, flight_config, set_param, sitl_flight

pytestmark = pytest.mark.slow


@pytest.mark.parametrize("gps_fix", [True, False])
def test_a_loiter_hand_back_without_a_gps_fix_gives_way_to_alt_hold(tmp_path: Path, gps_fix: bool) -> None:
    base = flight_config("rates")
    config = dataclasses.replace(base, flight=dataclasses.replace(base.flight, handback_mode="LOITER"))
    with sitl_flight(tmp_path, "--lockstep") as flight:
        gcs = GroundStation(flight.gcs_port)
        try:
            gcs.hello()
            if not gps_fix:
                set_param(gcs, "SIM_GPS_DISABLE", 1)
            summary = flight.fly(config, RunOptions(duration_s=2.0, log_dir=tmp_path / "logs"))
            expected = "LOITER" if gps_fix else "ALT_HOLD"
            heartbeat = gcs.wait_for(lambda hb: hb.custom_mode == ARDUCOPTER_MODES[expected])
            assert heartbeat.armed, "handed back in flight, still armed"
        finally:
            gcs.close()
    texts = [e.text for e in summary.events]
    refusals = [t for t in texts if "LOITER refused" in t]
    if gps_fix:
        assert refusals == [], texts
    else:
        assert len(refusals) == 1, texts
        assert "MAV_RESULT_FAILED" in refusals[0] and refusals[0].endswith("switching to ALT_HOLD instead")
        assert not any(t.startswith("a2cpid: could not switch") for t in texts), texts
