"""Read, back up and restore the vehicle's original parameters, each set confirmed by its echo.

Restoring keeps retrying (for a link that is down, "as soon as the link allows") until every
parameter reads back equal to its original or ``timeout_s`` passes; it never leaves a parameter at an
intermediate value silently: what could not be confirmed is raised as RollbackFailedError.

A tune backup is written unfinished (``finished: false``, as a push's backup) and rewritten finished
once every original is verified. One left unfinished means a session (or a push) was killed, or its
restore failed, with the vehicle possibly still holding changed gains: the next session of that vehicle
refuses to start (:func:`refuse_unfinished_tune`) rather than back up those values as originals, and
so does a ``gains push``.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path

from a2cpid_mav.errors import A2cpidError, ConfigError, ParamError, RollbackFailedError
from a2cpid_mav.gains.backup import (
    Backup,
    BackupParam,
    find_unfinished,
    mark_finished,
    revert_command,
    utc_now,
    write_backup,
)
from a2cpid_mav.gains.transaction import ParamLink
from a2cpid_mav.mavlink.params import values_match

__all__ = [
    "UnfinishedTuneError",
    "param_backup",
    "read_originals",
    "refuse_unfinished_tune",
    "restore_originals",
    "write_param_file",
]


class UnfinishedTuneError(ConfigError):
    """``tune.backup_dir`` holds an unfinished backup of this vehicle (a tune or a push cut short) whose
    values the vehicle does not hold: backing them up as originals would make half-applied gains
    permanent. Exit 2, as the other refusals before anything changes."""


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
    finished: bool = True,
    what: str = "tune.backup_dir",
) -> Path:
    """A backup-format file of ``params`` (``gains revert --backup`` restores a backup, ``gains push
    --tuned`` applies a tune result); returns ``path``. Unwritable: ConfigError naming ``what``."""
    write_backup(
        path,
        param_backup(params, sysid=sysid, compid=compid, url=url, reason=reason, finished=finished),
        what=what,
    )
    return path


def param_backup(
    params: Sequence[BackupParam], *, sysid: int, compid: int, url: str, reason: str, finished: bool = True
) -> Backup:
    """The backup of ``params`` of an ArduPilot vehicle, as tune mode writes it; a session's backup is
    written unfinished (``finished=False``) until its restore is verified."""
    return Backup(
        params=tuple(params),
        sysid=sysid,
        compid=compid,
        autopilot=3,
        url=url,
        profile="ardupilot",
        reason=reason,
        created_utc=utc_now(),
        finished=finished,
    )


def refuse_unfinished_tune(
    directory: Path,
    sysid: int,
    present: Mapping[str, float],
    *,
    url: str,
    log: Callable[[str], None] = lambda _line: None,
) -> None:
    """Raise UnfinishedTuneError for the newest unfinished backup of system ``sysid`` in ``directory``
    (a tune's or a push's) whose values differ from the vehicle's ``present`` ones (by name), naming it
    and the revert command.

    One whose values the vehicle holds (it was reverted, or its session stopped before any change) is
    marked finished and passed: it is finished in fact."""
    for path, backup in find_unfinished(directory, sysid):
        differ = [
            p.name
            for p in backup.params
            if p.name not in present or not values_match(p.value, present[p.name])
        ]
        if differ:
            raise UnfinishedTuneError(
                f"tune.backup_dir: {path} is the backup of a {backup.reason} of system {sysid} that did not "
                f"finish (killed, or its restore failed); the vehicle now differs from it in "
                f"{', '.join(differ)}. Nothing was changed. Restore it first: {revert_command(path, url)} "
                "(or, to keep the vehicle's present values, move the file out of tune.backup_dir)"
            )
        if not mark_finished(path, backup, log, what="tune.backup_dir"):
            raise ConfigError(f"tune.backup_dir: cannot mark {path} finished")
        log(f"{path}: an unfinished backup whose values the vehicle holds again; marked finished")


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
    """Set every parameter back to its original and verify it by a fresh read; retry until ``timeout_s``
    (checked before each parameter: one pass over them all on a dead link takes seconds)."""
    start = clock()
    deadline = start + timeout_s
    pending = list(originals)
    last_error: dict[str, str] = {}
    sent: set[str] = set()  # a set whose echo was lost may have been applied: that one was restored too
    while pending:
        still: list[BackupParam] = []
        for i, p in enumerate(pending):
            if i > 0 and clock() >= deadline:  # the rest are still to be confirmed
                still += pending[i:]
                break
            try:
                if not values_match(p.value, link.read(p.name).value):
                    sent.add(p.name)
                    link.set(p.name, p.value, p.type)
                    back = link.read(p.name)
                    if not values_match(p.value, back.value):
                        raise ParamError(f"{p.name} read back {back.value!r}, expected {p.value!r}")
            except A2cpidError as err:
                still.append(p)
                last_error[p.name] = str(err)
                continue
            if p.name in sent:
                log(f"restored {p.name} = {p.value:.6g}, verified")
            else:
                log(f"{p.name} = {p.value:.6g} unchanged (already the original), verified")
        pending = still
        if pending:
            if clock() >= deadline:
                lost = "; ".join(f"{p.name}: {last_error.get(p.name, '?')}" for p in pending)
                raise RollbackFailedError(
                    f"original gains NOT confirmed restored (tried for {clock() - start:.1f} s, "
                    f"tune.restore_timeout_s {timeout_s:g}): {lost}. Check the "
                    f"vehicle and run 'a2cpid-mav gains revert --connect URL --backup {backup_path}'"
                )
            log(f"restore: {len(pending)} param(s) not confirmed yet, retrying")
            wait(0.2)
