"""The background state saver: every write's failure reaches the caller once, successes are counted."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from a2cpid_mav.config import Config
from a2cpid_mav.control.controller import A2CPIDController
from a2cpid_mav.daemon import persistence
from a2cpid_mav.daemon.persistence import StateSaver
from a2cpid_mav.errors import StateFileError
from a2cpid_mav.state_file import load_state


def _flown(steps: int = 3) -> A2CPIDController:
    controller = A2CPIDController(Config())
    for _ in range(steps):
        controller.step(np.array([0.1, -0.05, 0.1, 1.0]), np.zeros(4), 0.01, np.zeros(4))
    return controller


def _wait(saver: StateSaver) -> None:
    """Let the write in flight finish, so the next save() can start one (and report this one)."""
    if saver._pending is not None:
        saver._pending.exception()


def test_writes_are_counted_and_close_reports_nothing(tmp_path: Path) -> None:
    path = tmp_path / "learner.a2s"
    saver = StateSaver(path)
    controller = _flown()
    first = saver.save(controller)
    assert first.started and first.failed is None and first
    _wait(saver)
    assert saver.save(controller).failed is None
    assert saver.close() is None
    assert (saver.saved, saver.failed) == (2, 0)
    assert load_state(path).steps == controller.steps


def test_each_failed_write_is_reported_once(tmp_path: Path) -> None:
    """A periodic save that fails is reported by the next save() (which tries again), the last one by
    close(); nothing is raised in the loop's thread and no failure is lost or reported twice."""
    (tmp_path / "a-file").write_text("")
    path = tmp_path / "a-file" / "learner.a2s"
    saver = StateSaver(path)
    controller = _flown()
    assert saver.save(controller).started
    _wait(saver)
    second = saver.save(controller)
    assert second.started
    assert isinstance(second.failed, StateFileError)
    assert str(second.failed).startswith(f"{path}: cannot write the state file")
    _wait(saver)
    controller.learning = False  # nothing more to save: the failure of the second write still comes
    third = saver.save(controller)
    assert not third.started and isinstance(third.failed, StateFileError)
    assert saver.save(controller).failed is None
    assert saver.close() is None
    assert (saver.saved, saver.failed) == (0, 2)


def test_close_returns_the_last_failure(tmp_path: Path) -> None:
    (tmp_path / "a-file").write_text("")
    saver = StateSaver(tmp_path / "a-file" / "learner.a2s")
    assert saver.save(_flown()).started
    error = saver.close()
    assert isinstance(error, StateFileError) and "a-file exists and is not a directory" in str(error)
    assert saver.failed == 1


def test_nothing_to_save(tmp_path: Path) -> None:
    saver = StateSaver(tmp_path / "learner.a2s")
    report = saver.save(_flown(steps=0))
    assert not report.started and not report and report.failed is None
    assert StateSaver(None).save(_flown()).started is False
    assert saver.close() is None and not (tmp_path / "learner.a2s").exists()


def test_a_bug_in_the_writer_is_raised_not_reported(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    def broken(*_: object) -> None:
        raise RuntimeError("bug")

    monkeypatch.setattr(persistence, "save_state", broken)
    saver = StateSaver(tmp_path / "learner.a2s")
    controller = _flown()
    assert saver.save(controller).started
    _wait(saver)
    with pytest.raises(RuntimeError, match="bug"):
        saver.save(controller)
    saver.close()


def test_the_last_save_waits_for_a_write_in_flight_and_writes_the_state_as_it_is_now(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A periodic write still on its way when the run ends must not be the file's last word."""
    import threading

    release = threading.Event()
    real_save = persistence.save_state

    def slow(*args: object) -> None:
        release.wait(5.0)
        real_save(*args)  # type: ignore[arg-type]

    monkeypatch.setattr(persistence, "save_state", slow)
    path = tmp_path / "learner.a2s"
    saver = StateSaver(path)
    controller = _flown(steps=3)
    assert saver.save(controller).started  # the periodic write, slow
    controller.step(np.array([0.1, -0.05, 0.1, 1.0]), np.zeros(4), 0.01, np.zeros(4))
    assert not saver.save(controller).started, "a plain save skips while one is in flight"
    threading.Timer(0.2, release.set).start()
    assert saver.save_last(controller).started
    assert saver.close() is None
    assert load_state(path).steps == controller.steps == 4
    assert saver.saved == 2
