"""The CLI as a real process: outputs, status line, SIGTERM saves the parameters and exits 0."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import pytest

from sitl.params import REAL32

from .conftest import Gcs

ROOT = Path(__file__).resolve().parents[2]


@contextmanager
def _sitl_process(params: Path) -> Iterator[tuple[Gcs, subprocess.Popen[str]]]:
    """``a2cpid-sitl`` as a process sending to a ground station, its stderr a pipe; killed at the end
    if the test did not stop it, and the ground station closed."""
    gcs = Gcs()
    out = ["--out", f"udpout:127.0.0.1:{gcs.port}", "--params", str(params)]
    proc = subprocess.Popen(
        [sys.executable, "-m", "sitl.cli", *out], cwd=ROOT, stderr=subprocess.PIPE, text=True
    )
    try:
        yield gcs, proc
    finally:
        if proc.poll() is None:
            proc.kill()
        gcs.close()


@pytest.mark.slow
def test_process_runs_reports_and_stops_cleanly(tmp_path: Path) -> None:
    pfile = tmp_path / "eeprom.params"
    with _sitl_process(pfile) as (gcs, proc):
        gcs.wait_type("HEARTBEAT", 10.0)
        gcs.send(gcs.mav.param_set_encode(1, 1, b"ATC_ANG_RLL_P", 6.0, REAL32))
        gcs.wait_type("PARAM_VALUE", pred=lambda m: m.param_id == "ATC_ANG_RLL_P")
        gcs.wait_type("HEARTBEAT", 3.0)
        gcs.wait_type("HEARTBEAT", 3.0)  # 1 Hz: 2 s of wall time have passed, a status line is due
        proc.send_signal(signal.SIGTERM)
        assert proc.wait(10) == 0
    err = proc.stderr.read() if proc.stderr else ""
    assert "a2cpid-sitl: airframe paper" in err
    assert "mode=STABILIZE" in err and "bad=0" in err
    assert "ATC_ANG_RLL_P 6.0" in pfile.read_text()


@pytest.mark.slow
def test_a_status_reader_that_goes_away_does_not_stop_the_vehicle(tmp_path: Path) -> None:
    # `a2cpid-sitl ... 2>&1 | head -2`: the next status line was a BrokenPipeError, and the vehicle stopped.
    with _sitl_process(tmp_path / "p") as (gcs, proc):
        assert proc.stderr is not None and "a2cpid-sitl: airframe" in proc.stderr.readline()
        proc.stderr.close()  # the reader is gone before the first status line (1 s)
        for _ in range(3):  # 1 Hz: three status lines were due meanwhile
            gcs.wait_type("HEARTBEAT", 3.0)
        assert proc.poll() is None
        proc.send_signal(signal.SIGTERM)
        assert proc.wait(10) == 0


def _running(pid: int) -> bool:
    """``pid`` exists and is no zombie (an orphan's end is reaped by whoever adopted it, if at all)."""
    try:
        status = Path(f"/proc/{pid}/status").read_text()
    except FileNotFoundError:
        return False
    return "\nState:\tZ" not in status


@pytest.mark.slow
def test_exit_with_parent_given_the_parent_pid_stops_when_the_parent_died_while_it_started(
    tmp_path: Path,
) -> None:
    # Before: the parent was the one seen once the SITL had started; one that died during its ~0.3 s
    # of start-up was never missed, and the SITL ran on for good under init.
    script = (
        f"{sys.executable} -m sitl.cli --out udpout:127.0.0.1:9 --params {tmp_path / 'p'} --quiet "
        "--exit-with-parent $$ & echo $!"
    )
    started = subprocess.run(["sh", "-c", script], cwd=ROOT, capture_output=True, text=True, check=True)
    pid = int(started.stdout)  # the shell has exited at once: the SITL is an orphan from its first step
    deadline = time.monotonic() + 15.0
    while _running(pid) and time.monotonic() < deadline:
        time.sleep(0.1)
    if _running(pid):
        os.kill(pid, signal.SIGKILL)
        pytest.fail("the SITL outlived the parent it was given")
    assert (tmp_path / "p").exists()  # it stopped as on SIGTERM: the parameters saved


def test_exit_with_parent_refuses_a_living_process_that_is_not_its_parent(tmp_path: Path) -> None:
    # Before: watched through our parent id, a living grandparent read as gone and the SITL quit at once.
    command = [
        sys.executable,
        "-m",
        "sitl.cli",
        "--out",
        "udpout:127.0.0.1:9",
        "--params",
        str(tmp_path / "p"),
    ]
    done = subprocess.run(
        [*command, "--exit-with-parent", str(os.getppid())],
        cwd=ROOT,
        check=False,
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert done.returncode == 2
    assert f"--exit-with-parent {os.getppid()}: that process is not this one's parent" in done.stderr
