"""``a2cpid-mav run --mode tune``: the command-line entry of a tune session."""

from __future__ import annotations

import argparse
import signal
import sys

from a2cpid_mav.config import Config
from a2cpid_mav.daemon.connect import open_connection
from a2cpid_mav.tune_mode.session import TuneSession

__all__ = ["run_tune"]


def run_tune(config: Config, args: argparse.Namespace) -> int:
    """Run one tune session: ``config`` with the ``run`` options applied; --duration, --log-dir, --quiet."""
    connection = open_connection(config, args.log_dir)
    try:
        session = TuneSession(
            config, connection, duration_s=args.duration, out=None if args.quiet else sys.stderr
        )
        for sig in (signal.SIGINT, signal.SIGTERM):
            signal.signal(sig, lambda *_: session.request_stop())
        summary = session.run()
    finally:
        connection.close()
    reason = summary.reason.value if summary.reason else "stopped"
    if summary.restored:
        outcome = f"original gains restored and verified; backup {summary.backup_path}"
    else:
        outcome = "no gain was read or changed"
    print(
        f"a2cpid-mav tune: {reason} ({summary.detail}); {summary.steps} steps, {summary.writes} gain writes; "
        + outcome
        + (f"; tuned gains in {summary.tuned_path}" if summary.tuned_path else "")
    )
    return 0
