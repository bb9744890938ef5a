"""``a2cpid-mav run --mode tune``: the command-line entry of a tune session."""

from __future__ import annotations

import argparse

from a2cpid_mav.config import Config
from a2cpid_mav.daemon.connect import open_connection
from a2cpid_mav.errors import ConfigError
from a2cpid_mav.signals import on_stop_signals
from a2cpid_mav.tune_mode.session import TuneSession

__all__ = ["check_tune_options", "run_tune"]

# The ``run`` options tune mode has no use for (argparse dest: option, why), refused rather than ignored.
_NO_EFFECT_IN_TUNE_MODE = {
    "state": (
        "--state",
        "tune mode learns no state file; what it keeps is the originals' backup and the tuned-gains "
        "file in tune.backup_dir",
    ),
    "no_learn": (
        "--no-learn",
        "tune mode always learns: adapting the autopilot's rate gains is what it does",
    ),
    "take_control": (
        "--take-control",
        "tune mode never takes control: the flight controller keeps flying in the pilot's mode",
    ),
    "arm": ("--arm", "tune mode never arms the vehicle: it starts tuning once the pilot has armed it"),
}


def check_tune_options(args: argparse.Namespace) -> None:
    """Refuse every ``run`` option given that has no effect with --mode tune (a ConfigError, exit 2,
    naming each and saying why), before anything is opened."""
    given = [reason for dest, reason in _NO_EFFECT_IN_TUNE_MODE.items() if getattr(args, dest)]
    if len(given) == 1:
        ((option, why),) = given
        raise ConfigError(f"{option} has no effect with --mode tune ({why}); leave it out")
    if given:
        options = [option for option, _ in given]
        whys = "; ".join(f"{option}: {why}" for option, why in given)
        raise ConfigError(
            f"{', '.join(options[:-1])} and {options[-1]} have no effect with --mode tune ({whys}); "
            "leave them out"
        )


def run_tune(config: Config, args: argparse.Namespace) -> int:
    """Run one tune session: ``config`` with the ``run`` options applied; --duration, --log-dir, --quiet
    (and the link options) act, the options of :func:`check_tune_options` are refused."""
    check_tune_options(args)
    connection = open_connection(config, args.log_dir)
    try:
        session = TuneSession(config, connection, duration_s=args.duration)  # --quiet: no status line
        on_stop_signals(session.request_stop)
        summary = session.run()
    finally:
        connection.close()
    reason = summary.reason.value if summary.reason else "stopped"
    if summary.detail and summary.detail != reason:
        reason += f" ({summary.detail})"
    if summary.restored:
        outcome = f"original gains restored and verified; backup {summary.backup_path}"
    else:
        outcome = "no gain was read or changed"
    print(
        f"a2cpid-mav tune: {reason}; {summary.steps} steps, {summary.writes} gain writes; "
        + outcome
        + (f"; tuned gains in {summary.tuned_path}" if summary.tuned_path else "")
    )
    return 0
