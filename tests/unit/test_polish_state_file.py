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
