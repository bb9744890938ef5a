"""A second real ground-station library: MAVSDK (C++, through its Python binding, in a subprocess) finds
the SITL, reads its version, attitude and parameters, sets one, arms, takes off (GUIDED and
MAV_CMD_NAV_TAKEOFF), holds (BRAKE), flies offboard attitude targets (SET_ATTITUDE_TARGET), stops
offboard (BRAKE: the vehicle stops) and lands with MAV_CMD_NAV_LAND."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest

from sitl.autopilot import Mode

from .conftest import run_sitl
from .test_mavproxy import _free_udp_port

CLIENT = Path(__file__).with_name("mavsdk_flight.py")


def _fly(port: int) -> dict[str, dict[str, Any]]:
    done = subprocess.run(
        [sys.executable, str(CLIENT), str(port)], capture_output=True, text=True, timeout=120, check=False
    )
    steps = {}
    for line in done.stdout.splitlines():
        if line.startswith("RESULT "):
            step = json.loads(line.removeprefix("RESULT "))
            steps[step.pop("step")] = step
    assert done.returncode == 0, f"the MAVSDK client failed:\n{done.stdout}\n{done.stderr}"
    return steps


@pytest.mark.slow
def test_mavsdk_reads_sets_arms_flies_offboard_takes_off_and_lands(tmp_path: Path) -> None:
    port = _free_udp_port()
    with run_sitl(port, tmp_path / "eeprom.params", "--speedup", "3") as sitl:
        steps = _fly(port)
        assert sitl.ep.count.rx_bad == 0
        param_count = len(list(sitl.v.params))
        final_mode = sitl.v.autopilot.mode
    assert steps["discovered"] == {"ok": True}
    assert steps["version"]["major"] == 4
    assert abs(steps["attitude"]["roll_deg"]) < 1.0
    assert steps["param"] == {"rate_p": pytest.approx(0.135), "guid_options": 0}
    assert steps["param_set"]["angle_p"] == pytest.approx(4.0)
    assert steps["all_params"]["floats"] + steps["all_params"]["ints"] == param_count
    assert steps["health"] == {"ok": True, "armable": True}  # GPS, home and the pre-arm checks
    assert steps["gps"] == {"fix": 3, "satellites": 10}  # FIX_3D
    assert steps["takeoff_disarmed"] == {"ok": False, "error": "FAILED"}
    assert steps["arm"] == {"ok": True} and steps["armed"] == {"armed": True}
    assert steps["takeoff"] == {"ok": True}
    assert steps["climbed"] == {"above_2_5_m": True} and steps["in_air"] == {"in_air": True}
    assert steps["hold"] == {"ok": True}
    assert steps["offboard_start"] == {"ok": True}
    assert steps["rolled"]["roll_deg"] == pytest.approx(10.0, abs=1.5) and steps["rolled"]["speed_m_s"] > 1.0
    assert steps["offboard_stop"] == {"ok": True}  # BRAKE
    assert steps["braked"] == {"stopped": True}
    assert steps["land"] == {"ok": True}
    assert steps["landed_and_disarmed"] == {"disarmed": True}
    assert final_mode == Mode.LAND
    assert "ATC_ANG_RLL_P 4" in (tmp_path / "eeprom.params").read_text()
