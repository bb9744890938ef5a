"""A real ground station: MAVProxy (a subprocess) connects, shows and sets a gain, changes mode, arms."""

from __future__ import annotations

import queue
import shutil
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Callable
from pathlib import Path

import pytest

from sitl.autopilot import Mode

from .conftest import run_sitl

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
def test_mavproxy_shows_sets_param_changes_mode_and_arms(tmp_path: Path) -> None:
    # scripts/check installs MAVProxy; a missing ground station is a failure, not a skip.
    found = shutil.which("mavproxy.py")
    assert MAVPROXY.exists() or found is not None, "MAVProxy is not installed (scripts/check installs it)"
    port = _free_udp_port()
    exe = str(MAVPROXY) if MAVPROXY.exists() else str(found)
    with run_sitl(port, tmp_path / "eeprom.params") as sitl:
        proc = subprocess.Popen(
            [sys.executable, exe, f"--master=udpin:127.0.0.1:{port}", "--no-state",
             "--default-modules=param,mode,arm,cmdlong"],
            stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, cwd=tmp_path,
        )  # fmt: skip
        lines: queue.Queue[str] = queue.Queue()
        seen: list[str] = []
        threading.Thread(target=lambda: [lines.put(x) for x in proc.stdout or []], daemon=True).start()

        def expect(fragment: str, timeout: float = 15.0) -> str:
            end = time.monotonic() + timeout
            while time.monotonic() < end:
                try:
                    line = lines.get(timeout=0.2)
                except queue.Empty:
                    continue
                seen.append(line)
                if fragment in line:
                    return line
            raise AssertionError(f"MAVProxy never printed {fragment!r}; output:\n{''.join(seen)}")

        def cmd(text: str) -> None:
            assert proc.stdin is not None
            proc.stdin.write(text + "\n")
            proc.stdin.flush()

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
            assert sitl.ep.count.rx_bad == 0
        finally:
            proc.kill()
            proc.wait(5)
    saved = (tmp_path / "eeprom.params").read_text()
    assert "ATC_RAT_RLL_P 0.155" in saved
