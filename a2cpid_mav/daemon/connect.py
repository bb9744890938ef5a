"""Open the MAVLink connection a daemon run uses: transport from the URL, codec, optional .tlog."""

from __future__ import annotations

import time
from pathlib import Path

from a2cpid_mav.config import Config
from a2cpid_mav.errors import ConfigError
from a2cpid_mav.fileio import make_output_dir
from a2cpid_mav.mavlink.codec import Codec, SigningConfig, signing_key_from_passphrase, signing_timestamp_10us
from a2cpid_mav.mavlink.connection import Connection
from a2cpid_mav.mavlink.messages import COMPANION_COMPONENT_ID
from a2cpid_mav.mavlink.tlog import TlogWriter
from a2cpid_mav.transport import Transport, check_connection_string, open_transport

__all__ = ["companion_codec", "new_log_path", "open_connection", "read_signing_key"]

# At most this much of the .tlog [us of traffic] waits in the buffer: one flush per 0.2 s instead of
# one system call per message in the control loop.
_TLOG_FLUSH_US = 200_000


def new_log_path(log_dir: Path, prefix: str, suffix: str) -> Path:
    """``log_dir/PREFIX-YYYYmmdd-HHMMSS.SUFFIX`` that does not exist yet (``-1``, ``-2``, ... appended
    when needed): a run restarted within the same second must not overwrite the previous run's log."""
    stem = f"{prefix}-{time.strftime('%Y%m%d-%H%M%S')}"
    path = log_dir / f"{stem}{suffix}"
    n = 0
    while path.exists():
        n += 1
        path = log_dir / f"{stem}-{n}{suffix}"
    return path


def read_signing_key(path: Path) -> bytes:
    """The MAVLink 2 signing key of a passphrase file: sha256 of its one line, as MAVProxy's
    ``signing setup PASSPHRASE``. A missing, unreadable, empty or multi-line file is a ConfigError."""
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise ConfigError(f"signing key file {path}: cannot read: {exc.strerror or exc}") from None
    except UnicodeDecodeError:
        raise ConfigError(f"signing key file {path}: not UTF-8 text (expected one passphrase line)") from None
    lines = [line.strip() for line in text.splitlines() if line.strip()]
    if len(lines) != 1:
        found = "empty" if not lines else f"{len(lines)} lines"
        raise ConfigError(f"signing key file {path}: {found} (expected one passphrase line)")
    return signing_key_from_passphrase(lines[0])


def companion_codec(signing_key_file: Path | None) -> Codec:
    """The companion's codec: system id 1 until the vehicle's heartbeat tells its own, component 191;
    with a key file it signs everything and drops every unsigned or badly signed frame."""
    signing = None
    if signing_key_file is not None:
        signing = SigningConfig(
            read_signing_key(signing_key_file), initial_timestamp_10us=signing_timestamp_10us(time.time())
        )
    return Codec(1, COMPANION_COMPONENT_ID, signing=signing)


def open_connection(config: Config, log_dir: Path | None, transport: Transport | None = None) -> Connection:
    """A Connection to ``config.link.connect`` (or over ``transport`` if given, e.g. an in-memory link);
    records a .tlog in ``log_dir`` when logging.tlog is on (removed at close if nothing was recorded).
    A malformed URL is a ConfigError naming ``--connect (link.connect)``."""
    source = "--connect (link.connect)"
    if transport is None:
        check_connection_string(config.link.connect, source)  # before anything is made
    key_file = config.link.signing_key_file
    codec = companion_codec(Path(key_file) if key_file else None)  # before any socket is opened
    tlog_dir = log_dir if config.logging.tlog else None
    if tlog_dir is not None:
        make_output_dir(tlog_dir, "log directory")
    if transport is None:
        transport = open_transport(
            config.link.connect,
            allow_remote=config.link.allow_remote,
            spin_s=config.link.spin_wait_s,
            source=source,
        )
    tlog = None
    if tlog_dir is not None:
        tlog = TlogWriter(new_log_path(tlog_dir, "a2cpid", ".tlog"), flush_interval_us=_TLOG_FLUSH_US)
    return Connection(transport, codec, tlog=tlog)
