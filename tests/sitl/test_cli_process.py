"""The CLI as a real process: outputs, status line, SIGTERM saves the parameters and exits 0."""

from __future__ import annotations

import signal
import subprocess
import sys
from pathlib import Path

import pytest

from sitl.params import REAL32

from .conftest import Gcs

ROOT = Path(__file__).resolve().parents[2]


@pytest.mark.slow
def test_process_runs_reports_and_stops_cleanly(tmp_path: Path) -> None:
    gcs = Gcs()
    pfile = tmp_path / "eeprom.params"
    proc = subprocess.Popen(
        [sys.executable, "-m", "sitl.cli", "--out", f"udpout:127.0.0.1:{gcs.port}", "--params", str(pfile)],
        cwd=ROOT, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    try:
        gcs.wait_type("HEARTBEAT", 10.0)
        gcs.send(gcs.mav.param_set_encode(1, 1, b"ATC_ANG_RLL_P", 6.0, REAL32))
        gcs.wait_type("PARAM_VALUE", pred=lambda m: m.param_id == "ATC_ANG_RLL_P")
        gcs.wait_type("HEARTBEAT", 3.0)
        gcs.wait_type("HEARTBEAT", 3.0)  # 1 Hz: 2 s of wall time have passed, a status line is due
        proc.send_signal(signal.SIGTERM)
        assert proc.wait(10) == 0
    finally:
        if proc.poll() is None:
            proc.kill()
        gcs.close()
    err = proc.stderr.read() if proc.stderr else ""
    assert "a2cpid-sitl: airframe paper" in err
    assert "mode=STABILIZE" in err and "bad=0" in err
    assert "ATC_ANG_RLL_P 6.0" in pfile.read_text()
