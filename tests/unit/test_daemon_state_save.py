"""A state file that cannot be written is refused at start-up, and one that stops being writable in
flight is a warning event, never a traceback that loses the rest of the shut-down."""

from __future__ import annotations

import dataclasses
import shutil
from pathlib import Path

import pytest

from a2cpid_mav.config import Config
from a2cpid_mav.control.controller import A2CPIDController
from a2cpid_mav.daemon import Daemon, RunOptions
from a2cpid_mav.errors import StateFileError
from a2cpid_mav.mavlink.codec import Codec
from a2cpid_mav.mavlink.connection import Connection
from a2cpid_mav.state_file import capture, save_state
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


@pytest.mark.parametrize("switch", ["learn", "dynamic_gains"])
def test_a_resumed_run_with_learning_off_in_the_config_says_so(tmp_path: Path, switch: str) -> None:
    # As --no-learn: nothing learned is added to the state file, so the stop line claims nothing for it.
    base = Config()
    config = dataclasses.replace(base, learner=dataclasses.replace(base.learner, **{switch: False}))
    state = tmp_path / "learner.a2s"
    save_state(state, capture(A2CPIDController(config.for_mode())))
    ours, _ = memory_pair()
    daemon = Daemon(config, Connection(ours, Codec(1, 191)), RunOptions(state_path=state), out=None)
    daemon._finish()
    assert daemon.summary.events[-1].text == "a2cpid: stopped after 0 control steps (learning off)"
