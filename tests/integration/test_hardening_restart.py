"""The SITL restarts under a running daemon: it re-detects the vehicle, re-requests the streams and sends
no control message until the vehicle is armed in the daemon's mode again (counted at the vehicle side)."""

from __future__ import annotations

import os
import signal
import time
from pathlib import Path

import pytest

from a2cpid_mav.daemon import Phase, RunOptions

from .daemon_harness import GroundStation, flight_config
from .fault_proxy import Faults
from .test_hardening_faults import proxied_flight

pytestmark = pytest.mark.slow


def _wait(predicate, timeout_s: float, what: str) -> None:  # type: ignore[no-untyped-def]
    deadline = time.monotonic() + timeout_s
    while not predicate():
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out waiting for {what}")
        time.sleep(0.005)


def test_sitl_restart_is_detected_and_nothing_is_commanded_until_rearmed(tmp_path: Path) -> None:
    with proxied_flight(tmp_path, Faults()) as (flight, proxy):
        flight.start(flight_config("rates"), RunOptions(log_dir=tmp_path / "logs"))
        daemon = flight.daemon
        assert daemon is not None
        _wait(lambda: daemon.summary.steps > 150 and len(proxy.controls_delivered) > 150, 15.0, "flying")

        os.kill(flight.sitl.process.pid, signal.SIGKILL)
        flight.sitl.process.wait()
        killed = time.monotonic()
        flight.restart_sitl()
        _wait(
            lambda: any("re-requesting streams" in e.text for e in daemon.summary.events), 10.0, "re-detect"
        )
        # Waiting, or handed back if the new boot's disarmed heartbeat came before the link-loss timeout.
        idle = (Phase.WAITING, Phase.HANDED_BACK)
        _wait(lambda: daemon.phase in idle and daemon._attitude is not None, 10.0, "fresh telemetry")
        time.sleep(1.0)  # the vehicle streams, disarmed: the daemon must stay silent meanwhile
        steps_waiting = daemon.summary.steps
        gcs = GroundStation(flight.gcs_port)
        try:
            gcs.hello()
            gcs.set_mode("GUIDED_NOGPS")
            rearmed = time.monotonic()
            gcs.arm()
            _wait(lambda: daemon.summary.steps > steps_waiting + 50, 10.0, "control to resume")
        finally:
            gcs.close()
        summary = flight.stop()
    # A command already queued when the SITL died may arrive a moment later; none after that.
    silent = [t for t in proxy.controls_delivered if killed + 0.05 < t < rearmed]
    assert silent == [], f"{len(silent)} control messages reached the vehicle before it was re-armed"
    assert any(t > rearmed for t in proxy.controls_delivered)
    texts = [e.text for e in summary.events]
    assert any("link back" in t for t in texts) and texts.count("a2cpid: taking control") == 2
