"""Backup files: round trip, and each bad file is one clear error naming file and key."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import pytest

from a2cpid_mav.errors import ConfigError
from a2cpid_mav.gains.backup import (
    TUNE_RESULT,
    Backup,
    BackupParam,
    default_backup_path,
    find_unfinished,
    read_backup,
    write_backup,
)
from a2cpid_mav.mavlink.params import to_float32

GOOD = Backup(
    params=(BackupParam("ATC_ANG_RLL_P", 4.5, 9), BackupParam("ATC_RAT_RLL_P", to_float32(0.135), 9)),
    sysid=1,
    compid=1,
    autopilot=3,
    url="udpin:127.0.0.1:14540",
    profile="ardupilot",
    reason="push",
    created_utc="2025-01-01T00:00:00Z",
)


def test_round_trip_is_exact(tmp_path: Path) -> None:
    path = default_backup_path(tmp_path, 1, "push")
    write_backup(path, GOOD)
    assert read_backup(path) == GOOD
    assert "gains revert" in path.read_text()
    assert default_backup_path(tmp_path, 1, "push") != path  # never overwrites


@pytest.mark.parametrize(
    ("text", "key"),
    [
        ("format: other\nversion: 1\nvehicle: {sysid: 1, compid: 1, autopilot: 3}\nparams: []\n", "format"),
        ("format: a2cpid-gains-backup\nversion: 1\nvehicle: {sysid: 1, compid: 1, autopilot: 3}\n", "params"),
        (
            "format: a2cpid-gains-backup\nversion: 1\nvehicle: {sysid: 1, compid: 1, autopilot: 3}\n"
            "params: [{name: ATC_ANG_RLL_P, value: .nan, type: 9}]\n",
            "params[0].value",
        ),
        (
            "format: a2cpid-gains-backup\nversion: 1\nvehicle: {sysid: 1, compid: 1, autopilot: 3}\n"
            "params: [{name: THIS_NAME_IS_TOO_LONG, value: 1.0, type: 9}]\n",
            "params[0].name",
        ),
        (
            "format: a2cpid-gains-backup\nversion: 1\nvehicle: {sysid: x, compid: 1, autopilot: 3}\n"
            "params: [{name: A, value: 1.0, type: 9}]\n",
            "vehicle.sysid",
        ),
        (
            "format: a2cpid-gains-backup\nversion: 1\nvehicle: {sysid: 1, compid: 1, autopilot: 3}\n"
            f"params: [{{name: A, value: {'9' * 400}, type: 9}}]\n",
            "params[0].value: expected a finite number",  # too large for a float: no OverflowError
        ),
        ("\x00" * 512, "not valid YAML (line 1, column 1): character #x0000 is not allowed"),  # a bad SD card
    ],
)
def test_bad_backup_files(tmp_path: Path, text: str, key: str) -> None:
    path = tmp_path / "bad.yaml"
    path.write_text(text)
    with pytest.raises(ConfigError) as err:
        read_backup(path)
    assert str(path) in str(err.value) and key in str(err.value)


def _nine_params() -> Backup:
    return dataclasses.replace(GOOD, params=tuple(BackupParam(f"P{i}", float(i), 9) for i in range(9)))


def test_a_backup_cut_off_at_a_line_boundary_is_refused(tmp_path: Path) -> None:
    path = tmp_path / "b.yaml"
    write_backup(path, _nine_params())
    lines = path.read_text().splitlines(keepends=True)
    first = next(i for i, line in enumerate(lines) if line.startswith("- {name: P0"))
    path.write_text("".join(lines[: first + 5]))  # 5 of the 9 entries, every line whole
    with pytest.raises(ConfigError) as err:
        read_backup(path)
    assert f"{path}: count: the file says 9 params but holds 5" in str(err.value)


def test_an_old_backup_without_count_is_read_as_unchecked(tmp_path: Path) -> None:
    path = tmp_path / "old.yaml"
    write_backup(path, GOOD)
    path.write_text("".join(line for line in path.read_text().splitlines(True) if "count:" not in line))
    assert read_backup(path) == dataclasses.replace(GOOD, count_checked=False)


def test_the_header_tells_the_command_that_fits_the_reason(tmp_path: Path) -> None:
    tuned = tmp_path / "tuned-gains-sys1.yaml"
    write_backup(tuned, dataclasses.replace(GOOD, reason=TUNE_RESULT))
    header = [line for line in tuned.read_text().splitlines() if line.startswith("#")]
    assert header[-1] == f"#   a2cpid-mav gains push --connect URL --tuned {tuned}"
    assert "gains revert" not in tuned.read_text()
    for reason in ("push", "revert", "tune"):
        backup = tmp_path / f"{reason}.yaml"
        write_backup(backup, dataclasses.replace(GOOD, reason=reason))
        assert f"#   a2cpid-mav gains revert --connect URL --backup {backup}\n" in backup.read_text()


def test_an_unfinished_backup_round_trips_and_is_found_for_its_system_only(tmp_path: Path) -> None:
    unfinished = dataclasses.replace(GOOD, finished=False)
    path = default_backup_path(tmp_path, 1, "push")
    write_backup(path, unfinished)
    assert read_backup(path) == unfinished and "UNFINISHED" in path.read_text()
    write_backup(default_backup_path(tmp_path, 1, "revert"), GOOD)  # finished: not found
    write_backup(default_backup_path(tmp_path, 2, "push"), dataclasses.replace(unfinished, sysid=2))
    (tmp_path / "gains-backup-sys1-push-junk.yaml").write_text("not: a backup\n")
    (tmp_path / "gains-backup-sys1-push-zeros.yaml").write_bytes(b"\x00" * 512)  # power lost mid-write
    assert [p for p, _ in find_unfinished(tmp_path, 1)] == [path]
    assert find_unfinished(tmp_path / "missing", 1) == []
