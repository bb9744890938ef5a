"""The learner's state file, written in the background while control goes on."""

from __future__ import annotations

from concurrent.futures import Future, ThreadPoolExecutor
from pathlib import Path

from a2cpid_mav.control.controller import A2CPIDController
from a2cpid_mav.state_file import capture, save_state

__all__ = ["StateSaver"]


class StateSaver:
    """Snapshots the controller in the loop's thread and writes the file (atomically, see
    :func:`~a2cpid_mav.state_file.save_state`) in one background thread, at most one write at a time."""

    def __init__(self, path: Path | None) -> None:
        self.path = path
        self._writer = ThreadPoolExecutor(max_workers=1, thread_name_prefix="a2cpid-save")
        self._pending: Future[None] | None = None

    def save(self, controller: A2CPIDController) -> bool:
        """Start a write of what ``controller`` learned; False when there is nothing to save (no path,
        not learning, no step yet) or the previous write is still on its way (the next call catches up)."""
        if self.path is None or not controller.learning or controller.steps == 0:
            return False
        if self._pending is not None and not self._pending.done():
            return False
        self._pending = self._writer.submit(save_state, self.path, capture(controller))
        return True

    def close(self) -> None:
        """Wait for the write in flight (its error, if any, is raised here) and stop the thread."""
        try:
            if self._pending is not None:
                self._pending.result()
        finally:
            self._writer.shutdown(wait=True)
