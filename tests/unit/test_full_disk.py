"""A disk that fills up in flight (or an SD card remounted read-only) stops the logs, never the flight:
the daemon tells it once per log and flies on; the rows and records written before stay readable.

/dev/full is a real file whose every write reaches the kernel and fails with ENOSPC, as a full disk's do.
"""

from __future__ import annotations

import dataclasses
import errno
import time
from pathlib import Path

import numpy as np
import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from a2cpid_mav.config import AXIS_NAMES, Config
from a2cpid_mav.control.controller import ControlStep
from a2cpid_mav.daemon import Daemon, DaemonExit, RunOptions
from a2cpid_mav.daemon.steplog import StepLog, read_step_log
from a2cpid_mav.mavlink.codec import Codec
from a2cpid_mav.mavlink.connection import Connection
from a2cpid_mav.mavlink.tlog import TlogReader, TlogWriter

from .gains.fakes import MemoryVehicle
from .test_daemon_duration import FULL_SCALES, _armed_in_our_mode, _config, _Rebooting
from .test_daemon_exit import _Run

FULL = Path("/dev/full")
pytestmark = pytest.mark.skipif(not FULL.exists(), reason="needs /dev/full (Linux)")


def _step(k: int) -> ControlStep:
    n = len(AXIS_NAMES)
    return ControlStep(
        np.full(n, 0.1 * k), np.ones((n, 3)), np.zeros((n, 3)), np.zeros((n, 3)), np.ones(n, bool)
    )


def _write_rows(log: StepLog, rows: range) -> None:
    zeros = np.zeros(len(AXIS_NAMES))
    for k in rows:
        log.write(0.01 * k, (0.0, 0.0), (0.0, 0.0), 0.5, zeros, zeros, _step(k), None)


def test_a_step_log_whose_disk_fills_up_keeps_its_rows_and_drops_the_rest(tmp_path: Path) -> None:
    path = tmp_path / "steps.csv"
    log = StepLog(path, np.ones((len(AXIS_NAMES), 3)), flush_every=10)
    _write_rows(log, range(20))  # flushed: on disk
    disk_gone = log._file  # the disk fills: its file now fails every write
    log._file = FULL.open("w", encoding="utf-8")
    _write_rows(log, range(20, 40))  # no error raised to the control loop
    log.close()
    disk_gone.close()
    assert log.error is not None and log.error.errno == errno.ENOSPC
    assert read_step_log(path)["t_s"].size == 20


def test_a_tlog_whose_disk_fills_up_keeps_its_records_and_drops_the_rest(tmp_path: Path) -> None:
    path = tmp_path / "a.tlog"
    frame = Codec(1, 1).encode(mavlink2.MAVLink_heartbeat_message(2, 3, 0, 0, 3, 3))
    tlog = TlogWriter(path)  # flushed after every record
    for k in range(5):
        tlog.write_frame(frame, 1_700_000_000_000_000 + k)
    disk_gone = tlog._file
    tlog._file = FULL.open("wb")
    for k in range(5, 10):
        tlog.write_frame(frame, 1_700_000_000_000_000 + k)
    tlog.flush()
    tlog.close()
    disk_gone.close()
    assert tlog.error is not None and tlog.error.errno == errno.ENOSPC
    assert len(list(TlogReader(path))) == 5


def _logged(config: Config) -> Config:
    return dataclasses.replace(config, logging=dataclasses.replace(config.logging, tlog=True, step_log=True))


def test_the_daemon_flies_on_when_its_logs_can_no_longer_be_written(tmp_path: Path) -> None:
    with MemoryVehicle(FULL_SCALES, stream=_Rebooting(after_s=1e9)) as vehicle:
        _armed_in_our_mode(vehicle)
        connection = Connection(vehicle.near, Codec(1, 191), tlog=TlogWriter(tmp_path / "a.tlog"))
        daemon = Daemon(_logged(_config()), connection, RunOptions(log_dir=tmp_path), out=None)
        run = _Run(daemon)
        deadline = time.monotonic() + 5.0
        while daemon.summary.steps < 20:  # flying, the logs being written
            assert time.monotonic() < deadline, "never flew"
            time.sleep(0.01)
        step_log, tlog = daemon.period.step_log, connection.tlog
        assert step_log is not None and tlog is not None
        # The disk fills: from now on both files fail every write (the old ones stay open until the end,
        # in case the loop is in the middle of a write to them).
        gone = [step_log._file, tlog._file]
        step_log._file, tlog._file = FULL.open("w", encoding="utf-8"), FULL.open("wb")
        steps_when_full = daemon.summary.steps
        while daemon.summary.steps < steps_when_full + 50:
            assert time.monotonic() < deadline, "the flight stopped with its logs"
            time.sleep(0.01)
        summary = run.stop()
        for file in gone:
            file.close()
    assert summary.reason is DaemonExit.STOPPED
    assert len(summary.log_errors) == 2 and all("No space left on device" in e for e in summary.log_errors)
    warnings = [e.text for e in summary.events if "flying on without it" in e.text]
    assert len(warnings) == 2, "told once per log"
    assert read_step_log(summary.step_log_path)["t_s"].size >= 19, "the rows before the disk filled"


def test_an_experiment_run_whose_step_log_stopped_is_a_failed_run_not_a_result(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    from a2cpid_mav.errors import ConfigError
    from a2cpid_mav.experiments.runner import RunSpec, run_one

    scenario = tmp_path / "short.yaml"
    scenario.write_text("duration_s: 2.0\nreference: {kind: hover}\n")
    opened = StepLog.__init__

    def on_a_disk_that_fills(self: StepLog, *args: object, **kwargs: object) -> None:
        opened(self, *args, **kwargs)  # type: ignore[arg-type]  # its header is on the disk
        self._file.close()
        self._file = FULL.open("w", encoding="utf-8")

    monkeypatch.setattr(StepLog, "__init__", on_a_disk_that_fills)
    with pytest.raises(ConfigError, match=r"steps-.*\.csv stopped: No space left on device"):
        run_one(RunSpec(scenario, "pid", 1, tmp_path / "out", transport="memory"))


def test_a_tune_session_tunes_on_and_restores_when_its_tlog_can_no_longer_be_written(tmp_path: Path) -> None:
    from a2cpid_mav.tune_mode.session import TuneExit

    from .tune_mode.test_tune_session import PARAMS, _rate_stream, _session

    with MemoryVehicle(PARAMS, stream=lambda _vehicle, ms: _rate_stream(ms)) as vehicle:
        vehicle.armed = True
        session = _session(vehicle, tmp_path / "backups", guard_window_s=0.0)
        session.conn.tlog = TlogWriter(tmp_path / "tune.tlog")
        session.conn.tlog._file.close()
        session.conn.tlog._file = FULL.open("wb")  # the disk filled before the first record
        session.duration_s = 2.0
        summary = session.run()
        session.conn.close()
    assert summary.reason is TuneExit.DURATION, summary.detail
    assert summary.restored and summary.writes > 0
    told = [e for e in summary.events if "stopped: No space left on device; tuning on without it" in e]
    assert len(told) == 1, summary.events
