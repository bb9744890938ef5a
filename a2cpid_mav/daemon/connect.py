"""Open the MAVLink connection a daemon run uses: transport from the URL, codec, optional .tlog."""

from __future__ import annotations

import time
from pathlib import Path

from a2cpid_mav.config import Config
from a2cpid_mav.mavlink.codec import Codec
from a2cpid_mav.mavlink.connection import Connection
from a2cpid_mav.mavlink.messages import COMPANION_COMPONENT_ID
from a2cpid_mav.mavlink.tlog import TlogWriter
from a2cpid_mav.transport import open_transport

__all__ = ["open_connection"]

# At most this much of the .tlog [us of traffic] waits in the buffer: one flush per 0.2 s instead of
# one system call per message in the control loop.
_TLOG_FLUSH_US = 200_000


def open_connection(config: Config, log_dir: Path | None) -> Connection:
    """A Connection to ``config.link.connect``; records a .tlog in ``log_dir`` when logging.tlog is on."""
    transport = open_transport(config.link.connect, allow_remote=config.link.allow_remote)
    tlog = None
    if log_dir is not None and config.logging.tlog:
        log_dir.mkdir(parents=True, exist_ok=True)
        tlog = TlogWriter(
            log_dir / f"a2cpid-{time.strftime('%Y%m%d-%H%M%S')}.tlog", flush_interval_us=_TLOG_FLUSH_US
        )
    # System id 1 until the vehicle's heartbeat tells its own (a companion shares the vehicle's id).
    return Connection(transport, Codec(1, COMPANION_COMPONENT_ID), tlog=tlog)
