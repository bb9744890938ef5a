"""Read, back up and restore the vehicle's original parameters, each set confirmed by its echo.

Restoring keeps retrying (for a link that is down, "as soon as the link allows") until every
parameter reads back equal to its original or ``timeout_s`` passes; it never leaves a parameter at an
intermediate value silently: what could not be confirmed is raised as RollbackFailedError.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from pathlib import Path

from a2cpid_mav.errors import A2cpidError, ParamError, RollbackFailedError
from a2cpid_mav.gains.backup import Backup, BackupParam, utc_now, write_backup
from a2cpid_mav.gains.transaction import ParamLink
from a2cpid_mav.mavlink.params import values_match

__all__ = ["read_originals", "restore_originals", "write_param_file"]


def read_originals(link: ParamLink, names: Sequence[str]) -> list[BackupParam]:
    """The current value and type of each parameter (a read failure is raised before any change)."""
    out = []
    for name in names:
        pv = link.read(name)
        out.append(BackupParam(name, pv.value, pv.type))
    return out


def write_param_file(
    path: Path,
    params: Sequence[BackupParam],
    *,
    sysid: int,
    compid: int,
    url: str,
    reason: str,
    what: str = "tune.backup_dir",
) -> Path:
    """A backup-format file of ``params`` (``gains revert --backup`` restores a backup, ``gains push
    --tuned`` applies a tune result); returns ``path``. Unwritable: ConfigError naming ``what``."""
    backup = Backup(
        params=tuple(params),
        sysid=sysid,
        compid=compid,
        autopilot=3,
        url=url,
        profile="ardupilot",
        reason=reason,
        created_utc=utc_now(),
    )
    write_backup(path, backup, what=what)
    return path


def restore_originals(
    link: ParamLink,
    originals: Sequence[BackupParam],
    *,
    timeout_s: float,
    backup_path: Path,
    log: Callable[[str], None] = lambda _line: None,
    clock: Callable[[], float] = time.monotonic,
    wait: Callable[[float], None] = time.sleep,
) -> None:
    """Set every parameter back to its original and verify it by a fresh read; retry until ``timeout_s``."""
    deadline = clock() + timeout_s
    pending = list(originals)
    last_error: dict[str, str] = {}
    while pending:
        still: list[BackupParam] = []
        for p in pending:
            try:
                if not values_match(p.value, link.read(p.name).value):
                    link.set(p.name, p.value, p.type)
                    back = link.read(p.name)
                    if not values_match(p.value, back.value):
                        raise ParamError(f"{p.name} read back {back.value!r}, expected {p.value!r}")
            except A2cpidError as err:
                still.append(p)
                last_error[p.name] = str(err)
                continue
            log(f"restored {p.name} = {p.value:.6g}, verified")
        pending = still
        if pending:
            if clock() >= deadline:
                lost = "; ".join(f"{p.name}: {last_error.get(p.name, '?')}" for p in pending)
                raise RollbackFailedError(
                    f"original gains NOT confirmed restored within {timeout_s:g} s: {lost}. Check the "
                    f"vehicle and run 'a2cpid-mav gains revert --connect URL --backup {backup_path}'"
                )
            log(f"restore: {len(pending)} param(s) not confirmed yet, retrying")
            wait(0.2)
