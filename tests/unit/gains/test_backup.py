"""Backup files: round trip, and each bad file is one clear error naming file and key."""

from __future__ import annotations

from pathlib import Path

import pytest

from a2cpid_mav.errors import ConfigError
from a2cpid_mav.gains.backup import Backup, BackupParam, default_backup_path, read_backup, write_backup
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
    ],
)
def test_bad_backup_files(tmp_path: Path, text: str, key: str) -> None:
    path = tmp_path / "bad.yaml"
    path.write_text(text)
    with pytest.raises(ConfigError) as err:
        read_backup(path)
    assert str(path) in str(err.value) and key in str(err.value)
