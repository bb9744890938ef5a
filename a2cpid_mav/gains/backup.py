"""Backup files of parameter values, written before the first change of a push or revert.

YAML, human readable, written atomically (temporary file, fsync, rename)::

    format: a2cpid-gains-backup
    version: 1
    created_utc: '2025-01-01T12:00:00Z'
    reason: push                      # or revert
    profile: ardupilot                # profile the push used (informative)
    vehicle: {sysid: 1, compid: 1, autopilot: 3, url: 'udpin:127.0.0.1:14540'}
    params:
    - {name: ATC_ANG_RLL_P, value: 4.5, type: 9}

``value`` is the value the vehicle reported (a float32, written exactly); ``type`` its MAV_PARAM_TYPE.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml

from a2cpid_mav.config.schema import load_yaml_mapping
from a2cpid_mav.errors import ConfigError
from a2cpid_mav.fileio import write_atomic

__all__ = ["BACKUP_FORMAT", "Backup", "BackupParam", "default_backup_path", "read_backup", "write_backup"]

BACKUP_FORMAT = "a2cpid-gains-backup"
_VERSION = 1


@dataclass(frozen=True)
class BackupParam:
    name: str
    value: float
    type: int


@dataclass(frozen=True)
class Backup:
    params: tuple[BackupParam, ...]
    sysid: int
    compid: int
    autopilot: int
    url: str
    profile: str
    reason: str
    created_utc: str

    def to_mapping(self) -> dict[str, Any]:
        return {
            "format": BACKUP_FORMAT,
            "version": _VERSION,
            "created_utc": self.created_utc,
            "reason": self.reason,
            "profile": self.profile,
            "vehicle": {
                "sysid": self.sysid,
                "compid": self.compid,
                "autopilot": self.autopilot,
                "url": self.url,
            },
            "params": [{"name": p.name, "value": p.value, "type": p.type} for p in self.params],
        }


def utc_now() -> str:
    return time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())


def default_backup_path(directory: Path, sysid: int, reason: str) -> Path:
    """``DIR/gains-backup-SYS<id>-<reason>-YYYYmmdd-HHMMSS[-n].yaml``, never an existing file."""
    stem = f"gains-backup-sys{sysid}-{reason}-{time.strftime('%Y%m%d-%H%M%S')}"
    path = directory / f"{stem}.yaml"
    n = 1
    while path.exists():
        path = directory / f"{stem}-{n}.yaml"
        n += 1
    return path


def write_backup(path: Path, backup: Backup, *, what: str = "--backup-dir") -> None:
    """Write ``backup`` to ``path`` atomically; the directory is created if needed.

    A file that cannot be written is a ConfigError naming ``what`` (the option or key that chose the
    directory) and the path, not a traceback: the callers write it before the first change."""
    text = (
        "# a2cpid-mav gains backup: restore with\n"
        f"#   a2cpid-mav gains revert --connect URL --backup {path}\n"
        + yaml.safe_dump(backup.to_mapping(), sort_keys=False, default_flow_style=None)
    )
    try:
        write_atomic(path, text.encode("utf-8"))
    except OSError as err:
        raise ConfigError(f"{what} {path.parent}: cannot write {path.name}: {err.strerror or err}") from None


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
    raw_params = data.get("params")
    params: list[BackupParam] = []
    if not isinstance(raw_params, list) or not raw_params:
        errors.append("params: expected a non-empty list of {name, value, type}")
        raw_params = []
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
        if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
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
    )
