"""A tune backup is unfinished until its restore is verified: a session refuses to back up the
half-tuned values an interrupted one left as "originals", and names the file and the command that
restores it; so does a push (one mechanism, the backup's ``finished``)."""

from __future__ import annotations

import threading
from pathlib import Path

import pytest

from a2cpid_mav.gains.backup import BackupParam, find_unfinished, mark_finished, read_backup
from a2cpid_mav.tune_mode import TuneExit
from a2cpid_mav.tune_mode.restore import (
    UnfinishedTuneError,
    refuse_unfinished_tune,
    write_param_file,
)

from ..gains.fakes import MemoryVehicle
from .test_tune_session import PARAMS, _session

URL = "udpin:127.0.0.1:14540"
HALF_TUNED = {**PARAMS, "ATC_RAT_RLL_P": 0.14175, "GCS_PID_MASK": 7.0}  # what a SIGKILLed tune leaves


def _left_behind(directory: Path, sysid: int = 1) -> Path:
    """The backup of a tune session that never restored (killed): the vehicle's values before it."""
    params = [BackupParam(name, value, 9) for name, value in PARAMS.items()]
    path = directory / f"gains-backup-sys{sysid}-tune-20250101-120000.yaml"
    return write_param_file(path, params, sysid=sysid, compid=1, url=URL, reason="tune", finished=False)


def test_an_unfinished_tune_backup_the_vehicle_differs_from_is_refused_naming_the_revert(
    tmp_path: Path,
) -> None:
    left = _left_behind(tmp_path)
    with pytest.raises(UnfinishedTuneError) as refused:
        refuse_unfinished_tune(tmp_path, 1, HALF_TUNED, url=URL)
    message = str(refused.value)
    assert refused.value.exit_code == 2
    assert f"a2cpid-mav gains revert --connect {URL} --backup {left}" in message
    assert "ATC_RAT_RLL_P, GCS_PID_MASK" in message
    refuse_unfinished_tune(tmp_path, 2, HALF_TUNED, url=URL)  # another vehicle's: not this one's


def test_an_unfinished_backup_the_vehicle_holds_again_is_marked_restored_and_passed(tmp_path: Path) -> None:
    left = _left_behind(tmp_path)  # e.g. after 'gains revert --backup' of it
    lines: list[str] = []
    refuse_unfinished_tune(tmp_path, 1, PARAMS, url=URL, log=lines.append)
    assert lines and str(left) in lines[0]
    refuse_unfinished_tune(tmp_path, 1, HALF_TUNED, url=URL)  # marked: no longer in the way


def test_a_backup_marked_finished_keeps_its_values_and_blocks_no_one(tmp_path: Path) -> None:
    left = _left_behind(tmp_path)
    before = read_backup(left)
    assert [p for p, _ in find_unfinished(tmp_path, 1)] == [left], "a gains push sees it too"
    assert mark_finished(left, before, print)
    assert read_backup(left).params == before.params and read_backup(left).finished
    assert find_unfinished(tmp_path, 1) == []
    refuse_unfinished_tune(tmp_path, 1, HALF_TUNED, url=URL)


def test_a_session_refuses_to_start_over_an_interrupted_tune_and_changes_nothing(tmp_path: Path) -> None:
    left = _left_behind(tmp_path)
    with MemoryVehicle(HALF_TUNED) as vehicle:
        session = _session(vehicle, tmp_path)
        with pytest.raises(UnfinishedTuneError, match="gains revert --connect"):
            session.run()
        session.conn.close()
    assert vehicle.sets == [] and vehicle.vehicle.params == HALF_TUNED
    assert sorted(tmp_path.glob("gains-backup-*.yaml")) == [left], "no backup of the half-tuned values"


def test_a_session_whose_restore_was_verified_does_not_block_the_next_one(tmp_path: Path) -> None:
    for _ in range(2):
        with MemoryVehicle(PARAMS) as vehicle:
            session = _session(vehicle, tmp_path)
            threading.Timer(0.5, session.request_stop).start()
            summary = session.run()
            session.conn.close()
        assert summary.reason is TuneExit.STOPPED and summary.restored
        assert summary.backup_path is not None and read_backup(summary.backup_path).finished
