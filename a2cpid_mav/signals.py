"""The signals that stop a run: Ctrl-C (SIGINT), ``kill`` (SIGTERM), and the hang-up (SIGHUP) of a
terminal or SSH session that was closed. Each one takes the same orderly way out: hand back, restore
the gains, save. After a hang-up the terminal is gone and a write to it fails, so stdout and stderr,
where they are a terminal, are sent to /dev/null first: a print that fails must not cut a hand-back
or a restore short. (Pipes and files, a journal say, still take what is written.)
"""

from __future__ import annotations

import contextlib
import os
import signal
import stat
import sys
import threading
from collections.abc import Callable, Iterable, Iterator
from types import FrameType
from typing import TextIO

__all__ = [
    "STOP_SIGNALS",
    "handled_by",
    "ignore_stop_signals",
    "interrupt_signal",
    "on_stop_signals",
    "print_or_silence",
    "silence_if_hung_up",
    "stop_signals_as_interrupt",
]

STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)


def silence_if_hung_up(signum: int) -> None:
    """After SIGHUP, point stdout and stderr at /dev/null where they are a terminal (a character
    device: a hung-up terminal may no longer answer as one), buffered text included."""
    if signum == signal.SIGHUP:
        _silence_terminal()


def print_or_silence(text: str, file: TextIO) -> None:
    """Print ``text`` to ``file``; a terminal already gone (the write fails before SIGHUP is even
    delivered) is no error: stdout and stderr on a terminal go to /dev/null from then on."""
    try:
        print(text, file=file, flush=True)
    except OSError:
        _silence_terminal()


def _silence_terminal() -> None:
    try:
        null = os.open(os.devnull, os.O_WRONLY)
    except OSError:
        return
    try:
        for stream in (sys.stdout, sys.stderr):
            try:
                fd = stream.fileno()
                if stat.S_ISCHR(os.fstat(fd).st_mode):
                    os.dup2(null, fd)
            except (AttributeError, OSError, ValueError):  # replaced (tests), closed, or gone
                continue
    finally:
        os.close(null)


def on_stop_signals(stop: Callable[[], None]) -> None:
    """Call ``stop`` on each stop signal (main thread only, as Python's handlers are)."""

    def handle(signum: int, _frame: FrameType | None) -> None:
        silence_if_hung_up(signum)
        stop()

    for sig in STOP_SIGNALS:
        signal.signal(sig, handle)


def ignore_stop_signals() -> None:
    """The command is done: a stop signal now has nothing left to stop, so it is ignored. Left to a
    Python handler, a second SIGTERM close behind the first (``kill`` twice, a service manager) would
    end the process with exit 143 after a verified restore: interpreter shutdown puts SIG_DFL back for
    every signal that has a Python handler (CPython's ``_PySignal_Fini``) and then takes milliseconds
    more. An ignored signal stays ignored through it."""
    for sig in STOP_SIGNALS:
        signal.signal(sig, signal.SIG_IGN)


@contextlib.contextmanager
def handled_by(
    signals: Iterable[signal.Signals], handler: Callable[[int, FrameType | None], None]
) -> Iterator[None]:
    """Inside the block ``handler`` handles ``signals``; the handlers before are put back after. Main
    thread only (elsewhere Python cannot install handlers): there the block runs unchanged."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = {sig: signal.signal(sig, handler) for sig in signals}
    try:
        yield
    finally:
        for sig, before in previous.items():
            signal.signal(sig, before if before is not None else signal.SIG_DFL)


@contextlib.contextmanager
def stop_signals_as_interrupt() -> Iterator[None]:
    """Inside the block every stop signal raises KeyboardInterrupt, so a ``kill``, a closed SSH session
    or a SIGINT that the shell had set to be ignored (a background job of a script) takes the Ctrl-C
    path: the command unwinds and what it started is stopped on the way out (a SITL process, a push's
    changes). The interrupt of SIGTERM or SIGHUP carries the signal's name (:func:`interrupt_signal`).
    Main thread only (elsewhere Python cannot install handlers): there the block runs unchanged."""

    def interrupt(signum: int, _frame: FrameType | None) -> None:
        silence_if_hung_up(signum)
        if signum == signal.SIGINT:
            raise KeyboardInterrupt
        raise KeyboardInterrupt(signal.Signals(signum).name)

    with handled_by(STOP_SIGNALS, interrupt):
        yield


def interrupt_signal(interrupt: KeyboardInterrupt) -> signal.Signals:
    """The stop signal ``interrupt`` stands for: the one :func:`stop_signals_as_interrupt` named, else
    SIGINT (Ctrl-C)."""
    named = interrupt.args[0] if interrupt.args else None
    stop_signals = {sig.name: sig for sig in STOP_SIGNALS}
    return stop_signals.get(named, signal.SIGINT) if isinstance(named, str) else signal.SIGINT
