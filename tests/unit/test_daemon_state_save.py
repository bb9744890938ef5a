"""A state file that cannot be written is refused at start-up, and one that stops being writable in
flight is a warning event, never a traceback that loses the rest of the shut-down."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest

from a2cpid_mav.config import Config
from a2cpid_mav.daemon import Daemon, RunOptions
from a2cpid_mav.errors import StateFileError
from a2cpid_mav.mavlink.codec import Codec
from a2cpid_mav.mavlink.connection import Connection
from a2cpid_mav.transport import memory_pair


def _daemon(state_path: Path) -> Daemon:
    ours, _ = memory_pair()
    return Daemon(Config(), Connection(ours, Codec(1, 191)), RunOptions(state_path=state_path), out=None)


def test_a_state_path_that_cannot_be_written_is_refused_at_start_up(tmp_path: Path) -> None:
    (tmp_path / "a_file").write_text("not a directory")
    with pytest.raises(StateFileError, match="a_file exists and is not a directory"):
        _daemon(tmp_path / "a_file" / "learner.a2s")


def test_a_save_that_fails_in_flight_is_a_warning_event(tmp_path: Path) -> None:
    state_dir = tmp_path / "state"
    daemon = _daemon(state_dir / "learner.a2s")
    shutil.rmtree(state_dir)
    state_dir.write_text("the directory went away and a file took its name")
    daemon.controller.steps = 1  # something learned, so there is something to save
    daemon._save_state()
    daemon._finish()
    texts = [e.text for e in daemon.summary.events]
    assert any(t.startswith("a2cpid: state not saved:") and "learner.a2s" in t for t in texts), texts
    assert texts[-1].startswith("a2cpid: stopped"), "the shut-down went on to the end"
    assert daemon.summary.state_saves == 0
