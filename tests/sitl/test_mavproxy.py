"""A real ground station: MAVProxy (a subprocess) connects, shows and sets a gain, changes mode, arms."""

from __future__ import annotations

import shutil
import socket
import sys
import time
from collections.abc import Callable
from pathlib import Path

import pytest

from sitl.autopilot import Mode

from .conftest import run_sitl
from .mavproxy_session import MavProxy

MAVPROXY = Path(sys.executable).parent / "mavproxy.py"


def _free_udp_port() -> int:
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    port = int(s.getsockname()[1])
    s.close()
    return port


def _until(cond: Callable[[], bool], timeout: float, what: str) -> None:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if cond():
            return
        time.sleep(0.05)
    raise AssertionError(f"timed out waiting for {what}")


@pytest.mark.slow
def test_mavproxy_shows_sets_param_changes_mode_arms_and_force_arms(tmp_path: Path) -> None:
    # scripts/check installs MAVProxy; a missing ground station is a failure, not a skip.
    found = shutil.which("mavproxy.py")
    assert MAVPROXY.exists() or found is not None, "MAVProxy is not installed (scripts/check installs it)"
    port = _free_udp_port()
    exe = str(MAVPROXY) if MAVPROXY.exists() else str(found)
    with run_sitl(port, tmp_path / "eeprom.params") as sitl:
        mavproxy = MavProxy(exe, port, tmp_path, "param,mode,arm,cmdlong")
        expect, cmd = mavproxy.expect, mavproxy.cmd
        try:
            expect("Detected vehicle 1:1")
            cmd("set param_ftp 0")
            expect("Received ")  # "Received N parameters": MAVProxy fetched the list
            cmd("param show ATC_RAT_RLL_P")
            assert "0.135" in expect("ATC_RAT_RLL_P")
            cmd("param set ATC_RAT_RLL_P 0.155")
            _until(lambda: abs(sitl.v.params["ATC_RAT_RLL_P"] - 0.155) < 1e-6, 10.0, "param set")
            cmd("mode GUIDED")
            _until(lambda: sitl.v.autopilot.mode == Mode.GUIDED, 10.0, "mode GUIDED")
            expect("GUIDED")
            cmd("arm throttle")
            _until(lambda: sitl.v.autopilot.armed, 10.0, "arming")
            expect("ARMED")
            cmd("disarm")
            _until(lambda: not sitl.v.autopilot.armed, 10.0, "disarming")
            cmd("mode LAND")
            _until(lambda: sitl.v.autopilot.mode == Mode.LAND, 10.0, "mode LAND")
            cmd("arm throttle force")  # p2 2989, ArduPilot's forced arm: LAND is no armable mode
            _until(lambda: sitl.v.autopilot.armed, 10.0, "a forced arm")
            assert sitl.ep.count.rx_bad == 0
        finally:
            mavproxy.close()
    saved = (tmp_path / "eeprom.params").read_text()
    assert "ATC_RAT_RLL_P 0.155" in saved
