"""MAVProxy as a subprocess, driven line by line on stdin, its output read on a thread."""

from __future__ import annotations

import queue
import subprocess
import sys
import threading
import time
from collections.abc import Sequence
from pathlib import Path


class MavProxy:
    """``mavproxy.py --master=udpin:127.0.0.1:PORT`` with the given modules and ``extra_args``, run in
    ``cwd``."""

    def __init__(self, exe: str, port: int, cwd: Path, modules: str, extra_args: Sequence[str] = ()) -> None:
        command = [sys.executable, exe, f"--master=udpin:127.0.0.1:{port}", "--no-state"]
        self.proc = subprocess.Popen(
            [*command, f"--default-modules={modules}", *extra_args],
            stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, cwd=cwd,
        )  # fmt: skip
        self._lines: queue.Queue[str] = queue.Queue()
        self.seen: list[str] = []
        threading.Thread(
            target=lambda: [self._lines.put(x) for x in self.proc.stdout or []], daemon=True
        ).start()

    def expect(self, fragment: str, timeout: float = 15.0) -> str:
        """The next output line containing ``fragment``; fails the test with all output on timeout."""
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            try:
                line = self._lines.get(timeout=0.2)
            except queue.Empty:
                continue
            self.seen.append(line)
            if fragment in line:
                return line
        raise AssertionError(f"MAVProxy never printed {fragment!r}; output:\n{''.join(self.seen)}")

    def cmd(self, text: str) -> None:
        assert self.proc.stdin is not None
        self.proc.stdin.write(text + "\n")
        self.proc.stdin.flush()

    def close(self) -> None:
        self.proc.kill()
        self.proc.wait(5)
