"""MAVProxy (a subprocess) against the signed SITL: refused until ``signing setup PASSPHRASE``, then flies."""

from __future__ import annotations

import time
from pathlib import Path

import pytest

from sitl.autopilot import Mode

from .conftest import run_sitl
from .mavproxy_session import MavProxy
from .test_mavproxy import MAVPROXY, _free_udp_port, _until

PASSPHRASE = "mavproxy-sitl-secret"


@pytest.mark.slow
def test_mavproxy_signing_setup_talks_to_the_signed_sitl(tmp_path: Path) -> None:
    assert MAVPROXY.exists(), "MAVProxy is not installed (scripts/check installs it)"
    key = tmp_path / "signing.key"
    key.write_text(PASSPHRASE + "\n")
    port = _free_udp_port()
    with run_sitl(port, tmp_path / "eeprom.params", "--signing-key", str(key)) as sitl:
        mavproxy = MavProxy(str(MAVPROXY), port, tmp_path, "param,mode,arm,cmdlong,signing")
        expect, cmd = mavproxy.expect, mavproxy.cmd
        try:
            expect("Detected vehicle 1:1")  # it reads our signed frames without checking them
            cmd("set param_ftp 0")
            cmd("mode GUIDED")  # unsigned: refused and counted
            _until(lambda: sitl.ep.count.rx_unsigned > 0, 10.0, "unsigned frames counted")
            time.sleep(1.0)  # MAVProxy retries mode changes; give it time to (not) succeed
            assert sitl.v.autopilot.mode == Mode.STABILIZE
            cmd("signing setup " + PASSPHRASE)
            expect("Setup signing key")
            assert sitl.ep.count.rx_setup_signing == 0  # SETUP_SIGNING went unsigned: dropped as such
            cmd("mode GUIDED")
            _until(lambda: sitl.v.autopilot.mode == Mode.GUIDED, 10.0, "mode GUIDED, signed")
            cmd("arm throttle")
            _until(lambda: sitl.v.autopilot.armed, 10.0, "arming, signed")
            cmd("param fetch")
            expect("Received ")  # "Received N parameters": the list, asked for signed
            cmd("param set ATC_RAT_RLL_P 0.155")
            _until(lambda: abs(sitl.v.params["ATC_RAT_RLL_P"] - 0.155) < 1e-6, 10.0, "param set, signed")
            c = sitl.ep.count
            assert c.rx_bad_signature == 0 and c.rx_replayed == 0 and c.rx_bad == 0
        finally:
            mavproxy.close()
