"""``a2cpid-mav gains dump | push | revert``: wired into the main parser by :func:`add_gains_commands`."""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any, TypeVar

import yaml

from a2cpid_mav.argtypes import file_path, positive_float
from a2cpid_mav.errors import ConfigError, ParamError
from a2cpid_mav.mavlink.exchange import RetryPolicy

__all__ = ["add_gains_commands"]

_CONNECT_HELP = "vehicle link: udpin:HOST:PORT, udpout:HOST:PORT, tcp:HOST:PORT, /dev/X,BAUD"
_DEFAULT_WINDOW_S = 10.0


def add_gains_commands(subparsers: Any) -> None:
    """Add ``gains`` with its three actions to the ``a2cpid-mav`` sub-command parsers."""
    gains = subparsers.add_parser("gains", help="show learned gains; push them to the autopilot; revert")
    actions = gains.add_subparsers(title="gains commands", metavar="ACTION")

    dump = actions.add_parser("dump", help="per axis static, dynamic, averaged and effective gains, health")
    dump.add_argument("--state", type=file_path, required=True, help="learner state file written by 'run'")
    _log_args(dump)
    dump.add_argument("--format", choices=("table", "json", "yaml"), default="table", help="default table")
    dump.set_defaults(handler=_dump)

    push = actions.add_parser(
        "push",
        help="convert with a profile, review, back up, set each param with echo, roll back on failure",
    )
    _vehicle_link_args(push)
    push.add_argument(
        "--profile",
        metavar="NAME_OR_FILE",
        help="ardupilot, px4, or a profile YAML file; required with --state or --from (with --tuned "
        "default: the file's own, ardupilot)",
    )
    source = push.add_mutually_exclusive_group(required=True)
    source.add_argument("--state", type=file_path, help="learner state file: push its effective gains")
    source.add_argument(
        "--from",
        dest="from_file",
        type=Path,
        metavar="FILE",
        help="gains file ('dump' output or docs/gains.md)",
    )
    source.add_argument(
        "--tuned",
        type=Path,
        metavar="FILE",
        help="tune-mode result (tuned-gains-*.yaml from 'run --mode tune'): set its ATC_RAT_* as they are",
    )
    _log_args(push)
    push.add_argument(
        "--max-change",
        type=positive_float,
        metavar="PCT",
        help="largest change per param [%%] (default: the profile's)",
    )
    _common(push)
    push.set_defaults(handler=_push, push_parser=push)

    revert = actions.add_parser(
        "revert", help="restore a backup written by push, revert or tune mode (review, set, verify)"
    )
    _vehicle_link_args(revert)
    revert.add_argument(
        "--backup", type=Path, required=True, help="backup file written by push, revert or tune mode"
    )
    _common(revert)
    revert.set_defaults(handler=_revert)


def _vehicle_link_args(parser: argparse.ArgumentParser) -> None:
    """``--connect`` and ``--allow-remote``, as ``a2cpid-mav run`` has them."""
    parser.add_argument("--connect", metavar="URL", required=True, help=_CONNECT_HELP)
    parser.add_argument("--allow-remote", action="store_true", help="allow udpin on a non-loopback address")


def _log_args(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--log", type=Path, help="step log (steps-*.csv): average the increments over --window"
    )
    parser.add_argument(
        "--window",
        type=positive_float,
        metavar="S",
        help=f"averaging window [s of vehicle time], default {_DEFAULT_WINDOW_S:g}",
    )


def _common(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--dry-run", action="store_true", help="read and review only; send nothing")
    parser.add_argument("--yes", action="store_true", help="do not ask for confirmation")
    parser.add_argument("--allow-armed", action="store_true", help="allow changes while the vehicle is armed")
    parser.add_argument(
        "--backup-dir", type=Path, default=Path("."), help="where the backup file goes (default: current dir)"
    )
    parser.add_argument(
        "--ignore-unfinished",
        type=Path,
        action="append",
        default=[],
        metavar="FILE",
        help="go on despite FILE, an unfinished backup in --backup-dir (a push cut short); repeatable",
    )
    parser.add_argument(
        "--heartbeat-wait",
        type=positive_float,
        default=10.0,
        metavar="S",
        help="wait for the vehicle (default 10 s)",
    )
    parser.add_argument(
        "--signing-key",
        type=Path,
        metavar="FILE",
        help="MAVLink 2 signing: passphrase file (key = sha256, as MAVProxy's 'signing setup')",
    )


def _report(args: argparse.Namespace) -> Any:
    from a2cpid_mav.gains.report import build_report
    from a2cpid_mav.state_file import load_state

    window_s = args.window if args.window is not None else _DEFAULT_WINDOW_S
    return build_report(load_state(args.state), source=str(args.state), log_path=args.log, window_s=window_s)


def _dump(args: argparse.Namespace) -> int:
    from a2cpid_mav.gains.report import report_mapping, report_table

    report = _report(args)
    if args.format == "json":
        print(json.dumps(report_mapping(report), indent=2, allow_nan=False))
    elif args.format == "yaml":
        print(yaml.safe_dump(report_mapping(report), sort_keys=False), end="")
    else:
        print(report_table(report))
    return 0


def _confirm(prompt: str) -> bool:
    if not sys.stdin.isatty():
        print("no terminal to confirm on: pass --yes to apply without asking", file=sys.stderr)
        return False
    try:
        answer = input(prompt)
    except EOFError:
        return False
    return answer.strip().lower() in ("y", "yes")


def _read_file(path: Path) -> Any:
    """A backup-format file (``--backup``, ``--tuned``); one without ``count`` is read with a warning."""
    from a2cpid_mav.gains.backup import read_backup

    backup = read_backup(path)
    if not backup.count_checked:
        print(
            f"warning: {path} has no 'count' (written by an older a2cpid-mav): whether it is complete "
            "cannot be checked",
            file=sys.stderr,
        )
    return backup


_Plan = TypeVar("_Plan")


def _reading_params_of(option: str, path: Path, plan: Callable[[], _Plan]) -> _Plan:
    """``plan()``, whose parameter reads are those ``path`` names: a read that fails says which file
    named the parameter (another firmware's or version's file names one this vehicle may not have)."""
    try:
        return plan()
    except ParamError as err:
        raise ParamError(f"{option} {path}: {err} (the file names it; nothing changed)") from err


def _session(
    args: argparse.Namespace,
    policy: RetryPolicy,
    probe_timeout_s: float,
    run: Any,
    reverting: Path | None = None,
) -> int:
    """Connect, wait for the vehicle and ``run(link, vehicle, options)``; SIGTERM acts as Ctrl-C
    (cli.main makes it so; a push interrupted either way restores what it changed). Refused first while
    ``--backup-dir`` holds an unfinished backup of the vehicle, other than ``reverting`` or one named by
    --ignore-unfinished."""
    from a2cpid_mav.daemon.connect import companion_codec
    from a2cpid_mav.fileio import make_output_dir
    from a2cpid_mav.gains.backup import default_backup_path
    from a2cpid_mav.gains.session import PushOptions, VehicleInfo, refuse_if_unfinished
    from a2cpid_mav.gains.transaction import ConnectionParamLink
    from a2cpid_mav.mavlink.connection import Connection
    from a2cpid_mav.mavlink.messages import companion_heartbeat
    from a2cpid_mav.transport import open_transport

    max_change = getattr(args, "max_change", None)  # positive and finite: checked by argparse
    if not args.dry_run:  # an unusable directory is told before any parameter is read, not after 'y'
        make_output_dir(args.backup_dir, "--backup-dir")
    codec = companion_codec(getattr(args, "signing_key", None))
    connection = Connection(open_transport(args.connect, allow_remote=args.allow_remote), codec)
    try:
        hb = connection.wait_heartbeat(args.heartbeat_wait, hello=companion_heartbeat())
        link = ConnectionParamLink(connection, policy, probe_timeout_s=probe_timeout_s)
        link.last_heartbeat = hb

        def armed() -> bool:
            latest = link.refresh()
            return bool(latest is not None and latest.armed)

        def armed_now() -> bool:
            return link.fresh_heartbeat(args.heartbeat_wait).armed

        vehicle = VehicleInfo(hb.sysid, hb.compid, hb.autopilot, args.connect, armed, armed_now)
        refuse_if_unfinished(args.backup_dir, vehicle, args.ignore_unfinished, reverting)
        options = PushOptions(
            dry_run=args.dry_run,
            yes=args.yes,
            allow_armed=args.allow_armed,
            max_change_pct=max_change,
            backup_path=lambda reason: default_backup_path(args.backup_dir, hb.sysid, reason),
        )
        code: int = run(link, vehicle, options)
        return code
    finally:
        connection.close()


def _refuse_log_options_without_state(args: argparse.Namespace) -> None:
    """--log and --window average a state's increments: with another source they would be ignored."""
    source = "--from" if args.from_file is not None else "--tuned" if args.tuned is not None else None
    for option, value in (("--log", args.log), ("--window", args.window)):
        if source is not None and value is not None:
            args.push_parser.error(
                f"argument {option}: not allowed with argument {source} (it averages a --state's gains)"
            )


def _push(args: argparse.Namespace) -> int:
    from a2cpid_mav.gains.gainsfile import load_gains_file
    from a2cpid_mav.gains.profile import load_profile
    from a2cpid_mav.gains.session import execute, plan_push, plan_tuned

    _refuse_log_options_without_state(args)
    tuned = _read_file(args.tuned) if args.tuned is not None else None
    name = args.profile if args.profile is not None else tuned.profile if tuned is not None else ""
    if not name:
        raise ConfigError("--profile: required with --state or --from (ardupilot, px4 or a profile file)")
    profile = load_profile(name)
    policy = RetryPolicy(profile.params.timeout_s, profile.params.retries)
    if tuned is not None:

        def plan(link: Any, vehicle: Any, options: Any) -> Any:
            return _reading_params_of(
                "--tuned", args.tuned, lambda: plan_tuned(link, vehicle, tuned, profile, options)
            )

    else:
        gain_set = load_gains_file(args.from_file) if args.from_file is not None else _report(args).gain_set()

        def plan(link: Any, vehicle: Any, options: Any) -> Any:
            return plan_push(link, vehicle, gain_set, profile, options, print)

    def run(link: Any, vehicle: Any, options: Any) -> int:
        return execute(
            link,
            vehicle,
            plan(link, vehicle, options),
            options,
            reason="push",
            profile_name=profile.name,
            confirm=_confirm,
            out=print,
        )

    return _session(args, policy, profile.params.probe_timeout_s, run)


def _revert(args: argparse.Namespace) -> int:
    from a2cpid_mav.gains.backup import find_unfinished, mark_finished, reverts_of
    from a2cpid_mav.gains.profile import ParamIO
    from a2cpid_mav.gains.session import execute, plan_revert

    backup = _read_file(args.backup)
    io = ParamIO()

    def done(sysid: int) -> None:
        """The vehicle holds the backup's values again: its push is settled, and so is every earlier
        revert of it that was cut short."""
        if not backup.finished and mark_finished(args.backup, backup, print, what="--backup"):
            print(f"{args.backup}: marked finished (the vehicle holds its values again)")
        for path, earlier in reverts_of(find_unfinished(args.backup_dir, sysid), args.backup):
            if mark_finished(path, earlier, print):
                print(f"{path}: marked finished (the revert it backed up is now complete)")

    def run(link: Any, vehicle: Any, options: Any) -> int:
        return execute(
            link,
            vehicle,
            _reading_params_of("--backup", args.backup, lambda: plan_revert(link, vehicle, backup, options)),
            options,
            reason="revert",
            profile_name=backup.profile,
            confirm=_confirm,
            out=print,
            on_done=lambda: done(vehicle.sysid),
            restores=args.backup,
        )

    policy = RetryPolicy(io.timeout_s, io.retries)
    return _session(args, policy, io.probe_timeout_s, run, reverting=args.backup)
