"""Backup files of parameter values, written before the first change of a push or revert.

YAML, human readable, written atomically (temporary file, fsync, rename)::

    format: a2cpid-gains-backup
    version: 1
    created_utc: '2025-01-01T12:00:00Z'
    reason: push                      # or revert (tune, tune-result: tune mode's files)
    restores: /path/to/backup.yaml    # a revert's only: the backup it restores
    profile: ardupilot                # profile the push used (informative)
    vehicle: {sysid: 1, compid: 1, autopilot: 3, url: 'udpin:127.0.0.1:14540'}
    finished: true                    # false while the push runs: see below
    count: 1                          # how many params follow: a file cut short is refused
    params:
    - {name: ATC_ANG_RLL_P, value: 4.5, type: 9}

``value`` is the value the vehicle reported (a float32, written exactly); ``type`` its MAV_PARAM_TYPE.

A push writes its backup with ``finished: false`` before the first set and rewrites it with ``true``
once every set is confirmed or the rollback is verified; a push killed in between (SIGKILL, power
loss) leaves ``false``, and :func:`find_unfinished` finds it, so the next push does not take the
half-applied values for the originals. ``finished`` and ``count`` are new top-level keys of version 1:
older readers ignore them; a file without ``count`` is read, with :attr:`Backup.count_checked` False.

A revert's own backup holds the values it found, which after a push cut short are half-applied:
``restores`` names the backup the revert restores, which holds the originals. A revert cut short in
turn is finished by reverting that one again, not by restoring its own backup.
"""

from __future__ import annotations

import dataclasses
import shlex
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml

from a2cpid_mav.config.schema import is_finite_number, load_yaml_mapping
from a2cpid_mav.errors import ConfigError
from a2cpid_mav.fileio import write_atomic

__all__ = [
    "BACKUP_FORMAT",
    "TUNE_RESULT",
    "Backup",
    "BackupParam",
    "default_backup_path",
    "find_unfinished",
    "mark_finished",
    "new_stamped_path",
    "read_backup",
    "revert_command",
    "reverts_of",
    "write_backup",
]

BACKUP_FORMAT = "a2cpid-gains-backup"
_VERSION = 1

#: The ``reason`` of a tune-mode result file (tune_mode writes it, ``push --tuned`` requires it).
TUNE_RESULT = "tune-result"


@dataclass(frozen=True)
class BackupParam:
    name: str
    value: float
    type: int


@dataclass(frozen=True)
class Backup:
    """A backup (or tune result); ``finished`` False: the push that wrote it has not (yet) completed;
    ``count_checked`` False: read from an old file without ``count``, its completeness unknown;
    ``restores``: a revert's backup only, the absolute path of the backup that revert restores."""

    params: tuple[BackupParam, ...]
    sysid: int
    compid: int
    autopilot: int
    url: str
    profile: str
    reason: str
    created_utc: str
    finished: bool = True
    count_checked: bool = True
    restores: str = ""

    def to_mapping(self) -> dict[str, Any]:
        return {
            "format": BACKUP_FORMAT,
            "version": _VERSION,
            "created_utc": self.created_utc,
            "reason": self.reason,
            **({"restores": self.restores} if self.restores else {}),
            "profile": self.profile,
            "vehicle": {
                "sysid": self.sysid,
                "compid": self.compid,
                "autopilot": self.autopilot,
                "url": self.url,
            },
            "finished": self.finished,
            "count": len(self.params),
            "params": [{"name": p.name, "value": p.value, "type": p.type} for p in self.params],
        }


def utc_now() -> str:
    return time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())


def default_backup_path(directory: Path, sysid: int, reason: str) -> Path:
    """``DIR/gains-backup-SYS<id>-<reason>-YYYYmmdd-HHMMSS[-n].yaml``, never an existing file."""
    return new_stamped_path(directory, f"gains-backup-sys{sysid}-{reason}")


def new_stamped_path(directory: Path, prefix: str) -> Path:
    """``DIR/<prefix>-YYYYmmdd-HHMMSS[-n].yaml``, never an existing file."""
    stem = f"{prefix}-{time.strftime('%Y%m%d-%H%M%S')}"
    path = directory / f"{stem}.yaml"
    n = 1
    while path.exists():
        path = directory / f"{stem}-{n}.yaml"
        n += 1
    return path


def revert_command(path: Path | str, url: str = "URL") -> str:
    """The command line that restores the backup ``path`` over ``url``."""
    return f"a2cpid-mav gains revert --connect {shlex.quote(url)} --backup {shlex.quote(str(path))}"


def _header(path: Path, backup: Backup) -> str:
    """The comment on top of the file: what to do with it, which depends on its reason."""
    if backup.reason == TUNE_RESULT:
        return (
            "# a2cpid-mav tune result (new rate gains): review and apply with\n"
            f"#   a2cpid-mav gains push --connect URL --tuned {shlex.quote(str(path))}\n"
        )
    if backup.finished:
        status = ""
    elif backup.restores:
        status = (
            "# UNFINISHED: the revert that wrote it has not completed (or was killed): the vehicle may\n"
            "# hold half-restored values. Finish the revert (the originals) with\n"
            f"#   {revert_command(backup.restores)}\n# or go back to these values:\n"
        )
    else:
        status = (
            "# UNFINISHED: the push that wrote it has not completed (or was killed): the vehicle may\n"
            "# hold half-applied values; these are the originals.\n"
        )
    return f"{status}# a2cpid-mav gains backup: restore with\n#   {revert_command(path)}\n"


def write_backup(path: Path, backup: Backup, *, what: str = "--backup-dir") -> None:
    """Write ``backup`` to ``path`` atomically; the directory is created if needed.

    A file that cannot be written is a ConfigError naming ``what`` (the option or key that chose the
    directory) and the path, not a traceback: the callers write it before the first change."""
    text = _header(path, backup) + yaml.safe_dump(
        backup.to_mapping(), sort_keys=False, default_flow_style=None
    )
    try:
        write_atomic(path, text.encode("utf-8"))
    except OSError as err:
        raise ConfigError(f"{what} {path.parent}: cannot write {path.name}: {err.strerror or err}") from None


def mark_finished(
    path: Path, backup: Backup, out: Callable[[str], None], *, what: str = "--backup-dir"
) -> bool:
    """Rewrite ``backup`` at ``path`` with ``finished: true``, atomically; whether that worked. A failure
    is told, not raised: the vehicle's values are settled, an unfinished file only makes the next push
    (or tune) refuse until it is reverted or named with --ignore-unfinished."""
    try:
        write_backup(path, dataclasses.replace(backup, finished=True), what=what)
    except ConfigError as err:
        out(f"warning: could not mark {path} finished: {err}")
        return False
    return True


def find_unfinished(directory: Path, sysid: int) -> list[tuple[Path, Backup]]:
    """The backups of system ``sysid`` in ``directory`` whose push or revert did not finish, with what
    they hold, newest first (an unfinished file was written once: its modification time is its
    creation). A file that cannot be read as a backup is not one of ours and is passed over."""
    found = []
    for path in directory.glob(f"gains-backup-sys{sysid}-*.yaml"):
        try:
            backup = read_backup(path)
        except ConfigError:
            continue
        if not backup.finished and backup.sysid == sysid:
            found.append((path, backup))
    return sorted(found, key=lambda item: item[0].stat().st_mtime_ns, reverse=True)


def reverts_of(unfinished: list[tuple[Path, Backup]], restored: Path) -> list[tuple[Path, Backup]]:
    """Those of the ``unfinished`` backups (:func:`find_unfinished`) written by reverts of ``restored``
    that were cut short (their ``restores`` names it): a revert of ``restored`` that completes settles
    them too."""
    target = restored.resolve()
    return [(p, b) for p, b in unfinished if b.restores and Path(b.restores) == target]


def _check_count(data: dict[str, Any], listed: int, errors: list[str]) -> bool:
    """Whether the file has a ``count`` (old files have none); a wrong one is an error."""
    if "count" not in data:
        return False
    count = data["count"]
    if isinstance(count, bool) or not isinstance(count, int) or count < 1:
        errors.append(f"count: expected a positive integer, got {count!r}")
    elif count != listed:
        errors.append(f"count: the file says {count} params but holds {listed} (cut short or edited?)")
    return True


def read_backup(path: Path) -> Backup:
    """Read and check a backup file; one ConfigError names the file and every bad key."""
    data = load_yaml_mapping(path)
    errors: list[str] = []
    if data.get("format") != BACKUP_FORMAT:
        errors.append(f"format: expected {BACKUP_FORMAT!r}, got {data.get('format')!r}")
    if data.get("version") != _VERSION:
        errors.append(f"version: expected {_VERSION}, got {data.get('version')!r}")
    vehicle = data.get("vehicle")
    if not isinstance(vehicle, dict):
        errors.append("vehicle: expected a mapping with sysid, compid, autopilot, url")
        vehicle = {}
    ids = {}
    for key in ("sysid", "compid", "autopilot"):
        v = vehicle.get(key)
        if isinstance(v, bool) or not isinstance(v, int) or not 0 <= v <= 255:
            errors.append(f"vehicle.{key}: expected an integer 0..255, got {v!r}")
            v = 0
        ids[key] = v
    finished = data.get("finished", True)  # files written before the key: their push completed
    if not isinstance(finished, bool):
        errors.append(f"finished: expected true or false, got {finished!r}")
    restores = data.get("restores", "")
    if not isinstance(restores, str):
        errors.append(f"restores: expected the path of a backup, got {restores!r}")
    raw_params = data.get("params")
    params: list[BackupParam] = []
    if not isinstance(raw_params, list) or not raw_params:
        errors.append("params: expected a non-empty list of {name, value, type}")
        raw_params = []
    count_checked = _check_count(data, len(raw_params), errors)
    seen: set[str] = set()
    for i, p in enumerate(raw_params):
        key = f"params[{i}]"
        if not isinstance(p, dict) or set(p) != {"name", "value", "type"}:
            errors.append(f"{key}: expected a mapping with exactly name, value, type, got {p!r}")
            continue
        name, value, ptype = p["name"], p["value"], p["type"]
        if not isinstance(name, str) or not name.isascii() or not 1 <= len(name) <= 16:
            errors.append(f"{key}.name: expected a parameter name (1..16 ASCII characters), got {name!r}")
            continue
        if name in seen:
            errors.append(f"{key}.name: {name} appears twice")
        seen.add(name)
        if not is_finite_number(value):
            errors.append(f"{key}.value: expected a finite number, got {value!r}")
            continue
        if isinstance(ptype, bool) or not isinstance(ptype, int) or not 1 <= ptype <= 10:
            errors.append(f"{key}.type: expected a MAV_PARAM_TYPE 1..10, got {ptype!r}")
            continue
        params.append(BackupParam(name, float(value), ptype))
    if errors:
        raise ConfigError("\n".join(f"{path}: {e}" for e in errors))
    return Backup(
        params=tuple(params),
        sysid=ids["sysid"],
        compid=ids["compid"],
        autopilot=ids["autopilot"],
        url=str(vehicle.get("url", "")),
        profile=str(data.get("profile", "")),
        reason=str(data.get("reason", "")),
        created_utc=str(data.get("created_utc", "")),
        finished=bool(finished),
        count_checked=count_checked,
        restores=str(restores),
    )
