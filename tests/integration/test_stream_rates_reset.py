"""The stream rates the daemon and tune mode ask for (SET_MESSAGE_INTERVAL) are the vehicle's defaults
again once they have exited: measured on the SITL's companion output over real UDP, before and after."""

from __future__ import annotations

import dataclasses
import time
from pathlib import Path

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from a2cpid_mav.config import Config
from a2cpid_mav.daemon import RunOptions
from a2cpid_mav.daemon.connect import open_connection
from a2cpid_mav.sitl_process import running_sitl
from a2cpid_mav.tune_mode import TuneExit, TuneSession

from .daemon_harness import flight_config, sitl_flight, stream_rates_hz

pytestmark = pytest.mark.slow


def _assert_same_rates(before: dict[str, float], after: dict[str, float], watched: tuple[str, ...]) -> None:
    for mtype in watched:
        assert before.get(mtype, 0.0) > 0.0, f"{mtype} streams by default"
        assert after.get(mtype, 0.0) == pytest.approx(before[mtype], rel=0.25), (mtype, before, after)


def test_the_daemon_sets_its_streams_back_to_the_defaults_when_it_stops(tmp_path: Path) -> None:
    # ATTITUDE and LOCAL_POSITION_NED at the control rate (100 Hz, defaults 50 Hz); SERVO_OUTPUT_RAW off
    # and RC_CHANNELS at 20 Hz (defaults 10 Hz and 4 Hz), as a run's stream_rates_hz may ask.
    other_rates_hz = {
        mavlink2.MAVLINK_MSG_ID_SERVO_OUTPUT_RAW: 0.0,
        mavlink2.MAVLINK_MSG_ID_RC_CHANNELS: 20.0,
    }
    watched = ("ATTITUDE", "LOCAL_POSITION_NED", "SERVO_OUTPUT_RAW", "RC_CHANNELS")
    with sitl_flight(tmp_path) as flight:
        url = flight.sitl.companion_url
        before = stream_rates_hz(url)
        flight.start(flight_config("rates"), RunOptions(stream_rates_hz=other_rates_hz))
        flight.wait_for_steps(200)
        started = time.monotonic()
        summary = flight.stop()  # what SIGINT / SIGTERM do: hand back, then exit
        assert time.monotonic() - started < 10.0
        assert any("handing back: daemon stopping" in e.text for e in summary.events)
        assert not any("not reset" in e.text for e in summary.events), [e.text for e in summary.events]
        after = stream_rates_hz(url)
    _assert_same_rates(before, after, watched)


def test_tune_mode_sets_its_streams_back_to_the_defaults_when_it_stops(tmp_path: Path) -> None:
    # ATTITUDE, LOCAL_POSITION_NED, ATTITUDE_TARGET at tune.rate_hz (100 Hz; defaults 50, 50, 10 Hz) and
    # RC_CHANNELS at 10 Hz for the abort switch (default 4 Hz).
    watched = ("ATTITUDE", "LOCAL_POSITION_NED", "ATTITUDE_TARGET", "RC_CHANNELS")
    with running_sitl(params_path=tmp_path / "eeprom.params") as sitl:
        before = stream_rates_hz(sitl.companion_url)
        base = Config()
        config = dataclasses.replace(
            base,
            tune=dataclasses.replace(base.tune, backup_dir=str(tmp_path), abort_rc_channel=7),
            link=dataclasses.replace(base.link, connect=sitl.companion_url),
        )
        connection = open_connection(config, None)
        try:
            summary = TuneSession(config, connection, duration_s=1.0, out=None).run()
        finally:
            connection.close()
        assert summary.reason is TuneExit.DURATION and summary.restored
        assert not any("not reset" in e for e in summary.events), summary.events
        after = stream_rates_hz(sitl.companion_url)
    _assert_same_rates(before, after, watched)
