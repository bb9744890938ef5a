"""The five steps of ``gains push`` (learned gains, or ``--tuned`` a tune-mode result) and ``gains revert``
against one vehicle, with I/O passed in.

1. read the current values (PARAM_REQUEST_READ) and show the review (param, old, new, change %);
2. refuse non-finite values, values outside the profile bounds, steps above the maximum, an armed vehicle
   (unless allowed); ask for confirmation unless told yes, then check the armed state again on a
   heartbeat received after the answer (the prompt may have waited for minutes);
3. write a backup of the old values before the first change and print its path, marked unfinished
   until the vehicle holds one whole set of values again (all set, or the rollback verified); an
   unfinished backup of the vehicle in the backup directory refuses later pushes and reverts
   (:func:`refuse_if_unfinished`) but its own revert;
4. set each param, confirmed by its PARAM_VALUE echo (timeout and retries), the armed state checked
   before each;
5. on any failure (Ctrl-C and SIGTERM included) restore every param already touched, verify, and fail
   with a report.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

from a2cpid_mav.errors import ConfigError, GainsRefusedError, PushFailedError
from a2cpid_mav.gains.backup import (
    TUNE_RESULT,
    Backup,
    BackupParam,
    find_unfinished,
    mark_finished,
    revert_command,
    reverts_of,
    utc_now,
    write_backup,
)
from a2cpid_mav.gains.conversion import ATTITUDE_AXES, Target, convert
from a2cpid_mav.gains.plan import CurrentValue, Plan, build_plan, review_table
from a2cpid_mav.gains.profile import Profile
from a2cpid_mav.gains.report import GainSet
from a2cpid_mav.gains.transaction import ParamLink, apply_changes
from a2cpid_mav.mavlink.telemetry import autopilot_name

__all__ = [
    "TUNE_RESULT",
    "PushOptions",
    "VehicleInfo",
    "execute",
    "plan_push",
    "plan_revert",
    "plan_tuned",
    "refuse_if_unfinished",
    "resolve_full_scales",
]


@dataclass(frozen=True)
class VehicleInfo:
    """The vehicle pushed to; ``armed`` reads what arrived since and answers from the newest heartbeat's
    SAFETY_ARMED bit; ``armed_now`` answers from a heartbeat received after the call (it waits for one),
    for after a wait of unknown length (the confirmation prompt); None: ``armed`` serves both."""

    sysid: int
    compid: int
    autopilot: int
    url: str
    armed: Callable[[], bool]
    armed_now: Callable[[], bool] | None = None


@dataclass(frozen=True)
class PushOptions:
    dry_run: bool = False
    yes: bool = False
    allow_armed: bool = False
    max_change_pct: float | None = None  # None: the profile's
    backup_path: Callable[[str], Path] = lambda reason: Path(f"gains-backup-{reason}.yaml")


def resolve_full_scales(
    link: ParamLink, profile: Profile, gain_set: GainSet, log: Callable[[str], None]
) -> dict[str, float]:
    """Torque full scales [N, N, N m]: the vehicle's param if any, else the profile, else the source."""
    out: dict[str, float] = {}
    fs = profile.full_scale
    units = {"roll": "N", "pitch": "N", "yaw": "N m"}
    for axis in ATTITUDE_AXES:
        param = getattr(fs, f"{axis}_param")
        fallback = getattr(fs, "yaw_nm" if axis == "yaw" else f"{axis}_n")
        value, where = None, ""
        if param is not None:
            pv = link.probe(param)
            if pv is not None and math.isfinite(pv.value) and pv.value > 0:
                value, where = pv.value, f"vehicle param {param}"
        if value is None and fallback is not None:
            value, where = float(fallback), "the profile"
        if value is None and axis in gain_set.full_scales:
            value, where = gain_set.full_scales[axis], f"{gain_set.source} (vehicle section)"
        if value is None:
            raise ConfigError(
                f"{axis} torque full scale unknown: the vehicle has no {param or 'full-scale param'}, the "
                f"profile's full_scale has no value and {gain_set.source} gives none"
            )
        log(f"{axis} full scale {value:.6g} {units[axis]} from {where}")
        out[axis] = value
    return out


def _read_current(link: ParamLink, names: list[str]) -> dict[str, CurrentValue]:
    current = {}
    for name in names:
        pv = link.read(name)
        current[name] = CurrentValue(pv.value, pv.type)
    return current


def _refuse_other_autopilot(profile: Profile, vehicle: VehicleInfo) -> None:
    """Refuse, before anything is read, a vehicle whose heartbeat names another autopilot type than the
    profile's: its parameter names are another firmware's (a PX4 profile's MC_ROLL_P went unanswered
    on ArduPilot)."""
    if profile.mav_autopilot and vehicle.autopilot != profile.mav_autopilot:
        raise GainsRefusedError(
            f"profile {profile.name!r} is for {autopilot_name(profile.mav_autopilot)} vehicles, this one's "
            f"heartbeat says {autopilot_name(vehicle.autopilot)}: give the profile of its autopilot "
            "(--profile ardupilot or px4); nothing read or changed"
        )


def plan_push(
    link: ParamLink,
    vehicle: VehicleInfo,
    gain_set: GainSet,
    profile: Profile,
    options: PushOptions,
    log: Callable[[str], None],
) -> Plan:
    """Steps 1 and 2 (without the confirmation): convert, read the current values, review (with the part
    of each change that is learned, when the gains' source has the static gains)."""
    _refuse_other_autopilot(profile, vehicle)
    full_scales = resolve_full_scales(link, profile, gain_set, log) if gain_set.mode == "torque" else None
    mapping = profile.mode(gain_set.mode)
    result = convert(gain_set.mode, gain_set.gains, mapping, full_scales)
    static = {a: g for a, g in gain_set.static.items() if a in gain_set.gains}
    static_values = {t.param: t.value for t in convert(gain_set.mode, static, mapping, full_scales).targets}
    current = _read_current(link, [t.param for t in result.targets])
    step = profile.max_change_pct if options.max_change_pct is None else options.max_change_pct
    return build_plan(
        result.targets,
        current,
        max_change_pct=step,
        armed=vehicle.armed(),
        allow_armed=options.allow_armed,
        unmapped=result.unmapped,
        static=static_values,
    )


def plan_revert(link: ParamLink, vehicle: VehicleInfo, backup: Backup, options: PushOptions) -> Plan:
    """Review of restoring ``backup``: no profile bounds and no step limit, the values were the vehicle's.

    A tune-mode result (reason ``tune-result``) is refused before anything is read: its values are new
    gains, not the vehicle's old ones, and ``push --tuned`` applies them with bounds and a step limit."""
    if backup.reason == TUNE_RESULT:
        raise GainsRefusedError(
            f"the file's reason is {TUNE_RESULT!r}: it holds new gains from tune mode, not a backup of the "
            "vehicle's values; apply it with 'gains push --tuned FILE' (profile bounds and maximum step); "
            "nothing changed"
        )
    bounds = {p.name: (-math.inf, math.inf) for p in backup.params}
    return _plan_file(link, vehicle, backup, options, "backup", bounds, None)


def plan_tuned(
    link: ParamLink, vehicle: VehicleInfo, tuned: Backup, profile: Profile, options: PushOptions
) -> Plan:
    """Review of setting a tune-mode result (``tuned-gains-*.yaml``): the profile's ``tuned`` bounds and
    its step limit (or ``--max-change``), as a push; a file of another kind or with a rate gain the
    profile does not list is refused before anything is read."""
    if tuned.reason != TUNE_RESULT:
        raise GainsRefusedError(
            f"the file's reason is {tuned.reason!r}, not {TUNE_RESULT!r}: it is not a tune-mode result "
            f"(a backup is restored with '{revert_command('FILE', vehicle.url)}')"
        )
    _refuse_other_autopilot(profile, vehicle)
    bounds = profile.tuned.bounds()
    unknown = [p.name for p in tuned.params if p.name not in bounds]
    if unknown:
        raise GainsRefusedError(
            f"{', '.join(unknown)}: not rate gains of profile {profile.name!r} (its 'tuned' section); "
            "nothing changed"
        )
    step = profile.max_change_pct if options.max_change_pct is None else options.max_change_pct
    return _plan_file(link, vehicle, tuned, options, "tune result", bounds, step)


def _plan_file(
    link: ParamLink,
    vehicle: VehicleInfo,
    file: Backup,
    options: PushOptions,
    what: str,
    bounds: dict[str, tuple[float, float]],
    max_change_pct: float | None,
) -> Plan:
    """Review of setting the values of a backup-format ``file``. Each is sent (and backed up) with the
    type the vehicle reports, as a push does; a file whose type differs gets a note in the review."""
    if file.sysid != vehicle.sysid:
        raise GainsRefusedError(
            f"the {what} is of system {file.sysid}, this vehicle is system {vehicle.sysid}: refusing"
        )
    if file.autopilot != vehicle.autopilot:  # its parameters are another firmware's
        raise GainsRefusedError(
            f"the {what} is of a {autopilot_name(file.autopilot)} vehicle, this one's heartbeat says "
            f"{autopilot_name(vehicle.autopilot)}: refusing, nothing changed"
        )
    targets = [Target("", "", p.name, what, p.value, *bounds[p.name]) for p in file.params]
    current = _read_current(link, [p.name for p in file.params])
    notes = [
        f"{p.name}: the {what} says type {p.type}, the vehicle reports {current[p.name].type}: "
        f"sent and backed up as type {current[p.name].type}"
        for p in file.params
        if p.type != current[p.name].type
    ]
    return build_plan(
        targets,
        current,
        max_change_pct=max_change_pct,
        armed=vehicle.armed(),
        allow_armed=options.allow_armed,
        notes=notes,
    )


def refuse_if_unfinished(
    directory: Path, vehicle: VehicleInfo, allowed: Sequence[Path] = (), reverting: Path | None = None
) -> None:
    """Refuse (before anything is read) while ``directory`` holds an unfinished backup of this vehicle,
    other than those ``allowed`` (``--ignore-unfinished``), the backup being ``reverting`` and the
    backups of earlier reverts of it that were cut short (this revert finishes them): a push killed
    half-way left the vehicle with some new values, which a new backup would take for the originals.

    The command told for an unfinished revert's backup is the revert of the backup it restores: its
    own values are the half-applied ones it found."""
    found = find_unfinished(directory, vehicle.sysid)
    ok = {p.resolve() for p in allowed}
    if reverting is not None:
        ok |= {reverting.resolve(), *(p.resolve() for p, _ in reverts_of(found, reverting))}
    unfinished: list[Path] = []
    restore: list[Path] = []  # what to revert, newest first, each once
    for path, backup in found:
        if path.resolve() in ok:
            continue
        unfinished.append(path)
        target = Path(backup.restores) if backup.restores else path
        if target not in restore:
            restore.append(target)
    if not unfinished:
        return
    commands = "\n".join(f"  {revert_command(p, vehicle.url)}" for p in restore)
    order = " (newest first)" if len(restore) > 1 else ""
    raise GainsRefusedError(
        f"unfinished backup(s) of system {vehicle.sysid} in {directory}: "
        f"{', '.join(str(p) for p in unfinished)}: a push or revert was cut short (killed?) after writing "
        "it, so the vehicle may still hold some of that push's new values; nothing was read or changed. "
        f"Restore the originals{order} with\n{commands}\n"
        "or, if the vehicle's present values are known good, pass --ignore-unfinished FILE (or move FILE "
        "out of --backup-dir)"
    )


def _refuse_if_armed(vehicle: VehicleInfo, reason: str, *, after_prompt: bool) -> None:
    """Step 2's armed refusal once more, after the confirmation and before the backup and first set.

    The review's armed state is from before the prompt, which may have waited for minutes: after it,
    only a heartbeat received since tells (``armed_now``); without a prompt the newest one read does."""
    armed = vehicle.armed_now if after_prompt and vehicle.armed_now is not None else vehicle.armed
    if armed():
        when = "while the confirmation was awaited" if after_prompt else "meanwhile"
        raise GainsRefusedError(f"{reason} refused, nothing changed: the vehicle was armed {when}")


def execute(
    link: ParamLink,
    vehicle: VehicleInfo,
    plan: Plan,
    options: PushOptions,
    *,
    reason: str,
    profile_name: str,
    confirm: Callable[[str], bool],
    out: Callable[[str], None],
    on_done: Callable[[], None] = lambda: None,
    restores: Path | None = None,
) -> int:
    """Review, refuse or confirm, back up, apply with rollback. Returns 0 or raises the typed error.

    ``on_done()`` runs once the vehicle is known to hold the plan's values (all set, or nothing to
    change): a revert marks the backup it restored finished. ``restores``: a revert's, the backup it
    restores, named in the backup this one writes."""
    out(review_table(plan))
    if plan.refused:
        raise GainsRefusedError(f"{reason} refused, nothing changed: " + "; ".join(plan.refusals))
    if not plan.changes:
        out(
            f"nothing to {reason}: nothing in the gains given maps to a parameter of profile "
            f"{profile_name!r} (see 'not pushed' above)"
        )
        return 0
    changes = plan.to_apply
    if not changes:
        out("nothing to change: the vehicle already has these values")
        if not options.dry_run:
            on_done()
        return 0
    if options.dry_run:
        out(f"dry run: {len(changes)} param(s) would change; nothing was sent")
        return 0
    asked = not options.yes
    if asked and not confirm(f"apply {len(changes)} change(s) to system {vehicle.sysid}? [y/N] "):
        raise GainsRefusedError(f"{reason} not confirmed, nothing changed")
    if not options.allow_armed:
        _refuse_if_armed(vehicle, reason, after_prompt=asked)
    path = options.backup_path(reason)
    backup = Backup(
        params=tuple(BackupParam(c.param, c.old, c.param_type) for c in changes),
        sysid=vehicle.sysid,
        compid=vehicle.compid,
        autopilot=vehicle.autopilot,
        url=vehicle.url,
        profile=profile_name,
        reason=reason,
        created_utc=utc_now(),
        finished=False,
        restores="" if restores is None else str(restores.resolve()),
    )
    write_backup(path, backup, what="--backup-dir")
    out(f"backup of the old values: {path}")

    def guard() -> str | None:
        if vehicle.armed() and not options.allow_armed:
            return "the vehicle was armed meanwhile"
        return None

    # Unfinished until the vehicle is known to hold one whole set of values: all new (applied) or all
    # old (rollback verified). A rollback not confirmed (RollbackFailedError) leaves it unfinished.
    try:
        report = apply_changes(link, changes, guard=guard, log=out, backup_path=str(path), url=vehicle.url)
    except PushFailedError:
        mark_finished(path, backup, out)
        raise
    mark_finished(path, backup, out)
    on_done()
    out(f"{reason}: {len(report.applied)} param(s) set, each confirmed by its echo; backup {path}")
    return 0
