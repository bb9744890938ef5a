"""The stop signals: Ctrl-C, kill and a hang-up all reach the same stop; a hang-up silences a terminal."""

from __future__ import annotations

import os
import signal
import subprocess
import sys

import pytest

from a2cpid_mav.signals import STOP_SIGNALS, on_stop_signals


@pytest.mark.parametrize("sig", STOP_SIGNALS, ids=lambda s: s.name)
def test_each_stop_signal_calls_the_stop(sig: signal.Signals) -> None:
    previous = {s: signal.getsignal(s) for s in STOP_SIGNALS}
    calls: list[int] = []
    try:
        on_stop_signals(lambda: calls.append(1))
        os.kill(os.getpid(), sig)
        assert calls == [1]
    finally:
        for s, handler in previous.items():
            signal.signal(s, handler)


def test_after_a_hang_up_a_terminal_gets_nothing_and_a_pipe_still_gets_everything() -> None:
    """A child with stdout on a pipe and stderr on a pty: after SIGHUP its prints to the closed pty do
    not fail (they go to /dev/null) and the pipe still gets its text."""
    import pty

    master, slave = pty.openpty()
    child = (
        "import os, signal, sys, time\n"
        "from a2cpid_mav.signals import on_stop_signals\n"
        "stopped = []\n"
        "on_stop_signals(lambda: stopped.append(1))\n"
        "print('ready', flush=True)\n"
        "while not stopped: time.sleep(0.01)\n"
        "print('after the hang-up', file=sys.stderr, flush=True)\n"
        "print('still on the pipe', flush=True)\n"
    )
    process = subprocess.Popen([sys.executable, "-c", child], stdout=subprocess.PIPE, stderr=slave, text=True)
    os.close(slave)
    assert process.stdout is not None and process.stdout.readline() == "ready\n"
    os.close(master)
    process.send_signal(signal.SIGHUP)
    out, _ = process.communicate(timeout=10)
    assert process.returncode == 0 and out == "still on the pipe\n"
