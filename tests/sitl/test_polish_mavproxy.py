"""docs/sitl.md's MAVProxy recipe against the SITL: no FTP timeouts, no "fence breach" on connect."""

from __future__ import annotations

import sys
import time
from pathlib import Path

import pytest

from .conftest import run_sitl
from .mavproxy_session import MavProxy
from .test_mavproxy import _free_udp_port

MAVPROXY = Path(sys.executable).parent / "mavproxy.py"


def _await_second_sys_status(mavproxy: MavProxy) -> None:
    """Until MAVProxy shows that it received two SYS_STATUS (1 Hz). Its modules see a message after its
    count goes up, so only from the second on is the first sure to have reached the fence module."""
    for _ in range(20):
        mavproxy.cmd("status SYS_STATUS")
        try:
            line = mavproxy.expect("SYS_STATUS {", timeout=1.0)
        except AssertionError:
            continue
        if int(line.split(":", 1)[0].split()[-1]) >= 2:
            return
        time.sleep(0.5)
    raise AssertionError(f"MAVProxy did not receive two SYS_STATUS; output:\n{''.join(mavproxy.seen)}")


@pytest.mark.slow
def test_the_documented_mavproxy_recipe_connects_without_ftp_timeouts_or_fence_breach(tmp_path: Path) -> None:
    assert MAVPROXY.exists(), "MAVProxy is not installed (scripts/check installs it)"
    port = _free_udp_port()
    with run_sitl(port, tmp_path / "eeprom.params"):
        # The fence and ftp modules are the ones that spoke up; param fetches the list as on any connect.
        mavproxy = MavProxy(str(MAVPROXY), port, tmp_path, "param,fence,ftp", ["--cmd", "set param_ftp 0"])
        try:
            mavproxy.expect("Detected vehicle 1:1")
            mavproxy.expect("Received ")  # "Received N parameters"
            _await_second_sys_status(mavproxy)
        finally:
            mavproxy.close()
    output = "".join(mavproxy.seen)
    assert "fence breach" not in output, output
    assert "FTP" not in output, output
