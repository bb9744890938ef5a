"""The learner's state file: locked to one run, read at start-up, written in the background while
control goes on."""

from __future__ import annotations

import contextlib
import fcntl
import os
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import Self

from a2cpid_mav.config import Config
from a2cpid_mav.control.controller import A2CPIDController
from a2cpid_mav.errors import StateFileError
from a2cpid_mav.fileio import write_target
from a2cpid_mav.state_file import (
    LearnerState,
    capture,
    check_state_path,
    load_state,
    restore,
    save_state,
)

__all__ = ["SaveReport", "StateFileLock", "StateSaver", "read_state_file"]


def read_state_file(
    path: Path, config: Config | None = None, *, writable: bool = True
) -> LearnerState | None:
    """The learner state saved at ``path``, None if there is none yet. A StateFileError for a file that
    is corrupt or truncated, one that does not fit a controller of ``config`` (when given: everything
    :func:`restore` checks, on a scratch controller), and, when it will be ``writable``, a path that
    cannot be written: a state that could never be saved is refused at start-up rather than lost at
    every save. A run that does not learn never writes it, so it may lie on read-only media."""
    if writable:
        check_state_path(path)
    try:
        target = write_target(path)
    except OSError as err:
        raise StateFileError(f"{path}: cannot read state file: {err.strerror}") from None
    if not target.exists():
        return None
    state = load_state(path)
    if config is not None:
        restore(A2CPIDController(config), state, source=str(path))
    return state


class StateFileLock:
    """``PATH.lock`` held locked (flock) while a run uses the state file at ``PATH``, with that run's pid
    in it. A second run on the same state file would learn beside the first and overwrite what it
    saves: it is refused with a StateFileError naming the path and the pid that holds the lock. The
    lock goes with the process, also one killed; :meth:`release` (or the end of a ``with``) also
    removes the file.
    """

    def __init__(self, state_path: Path) -> None:
        check_state_path(state_path)  # its directory exists and can be written
        self.path = Path(f"{write_target(state_path)}.lock")  # one lock whatever link names the file
        try:
            fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
        except OSError as err:
            raise StateFileError(f"{state_path}: cannot lock it: {self.path}: {err.strerror}") from None
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = os.read(fd, 32).decode("ascii", "replace").strip()
            os.close(fd)
            pid = f" (pid {holder})" if holder.isdigit() else ""
            raise StateFileError(
                f"{state_path}: in use by another run{pid}; give each run a state file of its own"
            ) from None
        os.ftruncate(fd, 0)
        os.write(fd, f"{os.getpid()}\n".encode("ascii"))
        self._fd: int | None = fd

    def __enter__(self) -> Self:
        return self

    def __exit__(self, *_exc: object) -> None:
        self.release()

    def release(self) -> None:
        """Remove the lock file and unlock (idempotent); removed while still held, so no other run
        can have locked the file that goes."""
        if self._fd is None:
            return
        with contextlib.suppress(OSError):
            self.path.unlink()
        os.close(self._fd)
        self._fd = None


@dataclass(frozen=True)
class SaveReport:
    """What one :meth:`StateSaver.save` call did and found.

    ``started``: a write of the current state began in the background. ``failed``: the previous write,
    finished since the last report, failed with this error (each failure is reported exactly once, by
    the next ``save`` or by ``close``). Truthy when a write started, as ``save`` returned before.
    """

    started: bool
    failed: StateFileError | None = None

    def __bool__(self) -> bool:
        return self.started


class StateSaver:
    """Snapshots the controller in the loop's thread and writes the file (atomically, see
    :func:`~a2cpid_mav.state_file.save_state`) in one background thread, at most one write at a time.

    A write that fails (a StateFileError naming the path and the OS reason) is never lost: the next
    :meth:`save` reports it in its :class:`SaveReport`, or :meth:`close` returns it. ``saved`` and
    ``failed`` count the writes that have finished so far, each way.
    """

    def __init__(self, path: Path | None) -> None:
        self.path = path
        self.saved = 0
        self.failed = 0
        self._writer = ThreadPoolExecutor(max_workers=1, thread_name_prefix="a2cpid-save")
        self._pending: Future[None] | None = None

    def save(self, controller: A2CPIDController) -> SaveReport:
        """Start a write of what ``controller`` learned, and report the previous write if it failed.

        Nothing starts when there is nothing to save (no path, not learning, no step yet) or the
        previous write is still on its way (the next call catches up). An error other than a
        StateFileError in the writer is a bug and is raised here.
        """
        if self._pending is not None and not self._pending.done():
            return SaveReport(started=False)
        failed = self._collect()
        if self.path is None or not controller.learning or controller.steps == 0:
            return SaveReport(started=False, failed=failed)
        self._pending = self._writer.submit(save_state, self.path, capture(controller))
        return SaveReport(started=True, failed=failed)

    def save_last(self, controller: A2CPIDController) -> SaveReport:
        """As :meth:`save`, after waiting for a write still on its way: the file ends with what
        ``controller`` has learned now, not with an older snapshot that happened to be in flight."""
        if self._pending is not None:
            self._pending.exception()  # waits; save() collects the outcome
        return self.save(controller)

    def close(self) -> StateFileError | None:
        """Wait for the write in flight, stop the thread and return the failure not yet reported, if
        any (None when every write succeeded or was reported). Calling it again returns None."""
        try:
            return self._collect()
        finally:
            self._writer.shutdown(wait=True)

    def _collect(self) -> StateFileError | None:
        """The outcome of the last write (waiting for it), counted once: its StateFileError, or None."""
        pending, self._pending = self._pending, None
        if pending is None:
            return None
        error = pending.exception()
        if error is None:
            self.saved += 1
            return None
        if not isinstance(error, StateFileError):
            raise error
        self.failed += 1
        return error
