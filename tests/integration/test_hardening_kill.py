"""``kill -9`` the daemon CLI at random moments, 20 times, against one lock-step SITL.

After every kill: the state file loads (the previous one or a newer one, never a torn one), every .tlog
reads back up to the crash (TlogReader and pymavlink's own reader), so does every step log (its torn
last row left out), and the next run resumes.
"""

from __future__ import annotations

import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from pymavlink import mavutil

from a2cpid_mav.daemon.steplog import read_step_log, step_log_columns
from a2cpid_mav.mavlink.tlog import TlogReader
from a2cpid_mav.state_file import load_state

from .daemon_harness import sitl_flight

pytestmark = pytest.mark.slow

KILLS = 20


def _daemon(url: str, config: Path, state: Path, logs: Path, *extra: str) -> subprocess.Popen[bytes]:
    command = [sys.executable, "-m", "a2cpid_mav", "run", "--connect", url, "--arm", "--config", str(config)]
    command += ["--state", str(state), "--log-dir", str(logs), "--quiet", *extra]
    return subprocess.Popen(command, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)


def _pymavlink_count(path: Path) -> int:
    log = mavutil.mavlink_connection(str(path))
    n = 0
    while log.recv_match() is not None:
        n += 1
    log.close()
    return n


def _wait_for_tlogs(logs: Path, count: int, timeout_s: float = 30.0) -> None:
    deadline = time.monotonic() + timeout_s
    while len(list(logs.glob("*.tlog"))) < count:
        assert time.monotonic() < deadline, f"no .tlog number {count} within {timeout_s:g} s"
        time.sleep(0.01)


def test_kill_minus_nine_never_loses_the_state_or_the_tlog(tmp_path: Path) -> None:
    rng = np.random.default_rng(7)
    config = tmp_path / "fast-saves.yaml"
    config.write_text("persistence:\n  save_interval_s: 0.1\n")  # saves all the time: kills land mid-write
    state, logs = tmp_path / "learner.a2s", tmp_path / "logs"
    saved_steps = [0]
    with sitl_flight(tmp_path, "--lockstep") as flight:
        for run in range(KILLS):
            daemon = _daemon(flight.sitl.companion_url, config, state, logs)
            _wait_for_tlogs(logs, run + 1)  # this run's .tlog is open (start-up takes longer under load)
            time.sleep(float(rng.uniform(0.0, 1.4)))  # a random moment: start-up, flight or a save
            daemon.send_signal(signal.SIGKILL)
            daemon.wait(10)
            if state.exists():
                steps = load_state(state).steps  # raises on a torn or corrupt file
                assert steps >= saved_steps[-1], "a kill never takes the file back to an older state"
                saved_steps.append(steps)
            for tlog in logs.glob("*.tlog"):
                reader = TlogReader(tlog)
                ours = sum(1 for _ in reader)
                assert reader.codec.stats.bad_frames == 0, f"{tlog.name}: only the last record may be torn"
                assert _pymavlink_count(tlog) == ours
            for step_log in logs.glob("steps-*.csv"):
                if step_log.stat().st_size == 0:
                    continue  # killed between creating the file and writing its header
                columns = read_step_log(step_log)  # raises on a row torn anywhere but at the end
                assert list(columns) == step_log_columns()
                assert all(np.isfinite(columns["t_s"]))
            # A kill during a write may leave that write's temporary file; the next save removes it.
            assert len(list(tmp_path.glob("*.tmp"))) <= 1  # pathlib's * matches dot files too
        assert len(list(logs.glob("*.tlog"))) == KILLS, "no run overwrote another's .tlog"
        assert saved_steps[-1] > 0, "some runs lived long enough to save"

        final = _daemon(flight.sitl.companion_url, config, state, logs, "--duration", "1")
        _, err = final.communicate(timeout=60)
        assert final.returncode == 0, err.decode()
    assert load_state(state).steps > saved_steps[-1] + 50, "the step count continues after the kills"
    assert not list(tmp_path.glob("*.tmp")), "a clean run leaves no temporary file behind"
