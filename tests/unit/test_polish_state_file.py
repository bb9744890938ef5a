"""An empty state file is called empty, not a file of another kind."""

from __future__ import annotations

from pathlib import Path

import pytest

from a2cpid_mav.errors import StateFileError
from a2cpid_mav.state_file import load_state


def test_an_empty_state_file_is_called_empty(tmp_path: Path) -> None:
    empty = tmp_path / "learner.a2s"
    empty.write_bytes(b"")
    with pytest.raises(StateFileError, match=r"learner\.a2s: empty state file \(0 bytes\)$"):
        load_state(empty)


def test_a_file_of_another_kind_still_has_bad_magic(tmp_path: Path) -> None:
    other = tmp_path / "notes.txt"
    other.write_text("hello")
    with pytest.raises(StateFileError, match="bad magic"):
        load_state(other)


def test_a_fifo_or_a_directory_is_refused_at_once_not_read(tmp_path: Path) -> None:
    import os
    import threading

    fifo = tmp_path / "pipe.a2s"
    os.mkfifo(fifo)  # reading it blocks until a writer comes
    errors: list[BaseException] = []

    def load(path: Path) -> None:
        try:
            load_state(path)
        except BaseException as err:
            errors.append(err)

    for path in (fifo, tmp_path):
        reader = threading.Thread(target=load, args=(path,), daemon=True)
        reader.start()
        reader.join(5.0)
        if reader.is_alive():  # blocked on the FIFO: unblock it, then fail
            with fifo.open("wb"):
                pass
            reader.join(5.0)
            pytest.fail(f"{path}: load_state blocked instead of refusing it")
    assert len(errors) == 2 and all(isinstance(e, StateFileError) for e in errors)
    assert all("not a regular file" in str(e) for e in errors)


def test_a_state_path_that_is_a_symlink_is_saved_through_it(tmp_path: Path) -> None:
    """learner.a2s -> states/drone7.a2s: a save updates the target and leaves the link a link."""
    from a2cpid_mav.config import Config
    from a2cpid_mav.control.controller import A2CPIDController
    from a2cpid_mav.state_file import capture, save_state

    (tmp_path / "states").mkdir()
    target = tmp_path / "states" / "drone7.a2s"
    link = tmp_path / "learner.a2s"
    link.symlink_to(target)
    controller = A2CPIDController(Config())
    save_state(link, capture(controller))
    assert link.is_symlink() and link.resolve() == target
    assert load_state(target).steps == controller.steps
    assert not list(tmp_path.glob(".*.tmp")) and not list((tmp_path / "states").glob(".*.tmp"))
