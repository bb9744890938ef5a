"""Throw-away directories (the SITL's params, the benchmarks' logs) are removed when the job ends."""

from __future__ import annotations

import tempfile
from pathlib import Path

import pytest

from a2cpid_mav.bench import bench_loop
from a2cpid_mav.config import Config
from a2cpid_mav.sitl_process import start_sitl
from a2cpid_mav.soak import bench_soak


@pytest.fixture
def temp_root(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    """Where tempfile makes its directories during the test."""
    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path))
    return tmp_path


def test_the_sitls_own_params_directory_goes_with_it(temp_root: Path) -> None:
    sitl = start_sitl()
    assert sitl.temp_dir is not None and sitl.params_path.parent == sitl.temp_dir
    assert sitl.temp_dir.parent == temp_root
    sitl.stop()
    assert list(temp_root.iterdir()) == []


def test_the_directory_of_params_the_caller_asked_for_is_kept(tmp_path: Path) -> None:
    (tmp_path / "other").write_text("mine")
    sitl = start_sitl(params_path=tmp_path / "eeprom.params")
    assert sitl.temp_dir is None
    sitl.stop()
    assert (tmp_path / "other").read_text() == "mine"


def test_bench_loop_and_soak_leave_no_directory_behind(temp_root: Path) -> None:
    assert bench_loop(Config(), 0.5)["steps"]
    assert bench_soak(Config(), 0.01, window_minutes=0.005)["windows"]
    assert list(temp_root.iterdir()) == []
