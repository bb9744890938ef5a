"""Telemetry log (.tlog) files: per message a big-endian uint64 Unix time [us] and the raw MAVLink frame.

This is the format MAVProxy writes and ``pymavlink.mavutil.mavlink_connection(path)`` / mavlogdump read.
The writer flushes at least every ``flush_interval_us`` of record time, so a crash loses at most that
much; the reader stops cleanly at a truncated last record. A file closed with nothing in it is removed.
"""

from __future__ import annotations

import contextlib
import struct
from collections.abc import Iterator
from pathlib import Path
from types import TracebackType
from typing import BinaryIO

from a2cpid_mav.mavlink.codec import Codec, MavMessage, frame_length

__all__ = ["TlogReader", "TlogWriter", "frame_length"]

_STAMP = struct.Struct(">Q")


class TlogWriter:
    """Append ``(time_us, frame)`` records to a .tlog file.

    Records are flushed to the operating system once at least ``flush_interval_us`` of record time has
    passed since the last flush (0 = every record), so a control loop does not pay a system call per
    message; a process killed at any moment leaves a file readable up to its last flushed record (a
    torn last record is skipped by :class:`TlogReader` and by mavlogdump). A write that fails (a full
    disk) stops the log, not its caller: :attr:`error` keeps the failure and later records are dropped.

    Parameters
    ----------
    path:
        File to write; created (parents must exist), truncated unless ``append``.
    flush_interval_us:
        Longest stretch of record time [us] kept in the write buffer.
    """

    def __init__(self, path: str | Path, *, append: bool = False, flush_interval_us: int = 0) -> None:
        self.path = Path(path)
        self._file: BinaryIO = open(self.path, "ab" if append else "wb")  # noqa: SIM115  closed in close()
        self._start = self._file.tell()  # in append mode, where this writer's records begin
        self.records = 0
        self.flush_interval_us = flush_interval_us
        self._flushed_us: int | None = None
        self.error: OSError | None = None

    def write_frame(self, frame: bytes, time_us: int) -> None:
        """Write one raw MAVLink frame stamped ``time_us`` [us since the Unix epoch]."""
        if self.error is not None:
            return
        stamp = int(time_us)
        try:
            self._file.write(_STAMP.pack(stamp) + bytes(frame))
            self.records += 1
            if self._flushed_us is None or stamp - self._flushed_us >= self.flush_interval_us:
                self._file.flush()
                self._flushed_us = stamp
        except OSError as err:
            self._stop(err)

    def flush(self) -> None:
        """Hand everything written so far to the operating system."""
        if self.error is not None:
            return
        try:
            self._file.flush()
        except OSError as err:
            self._stop(err)

    def _stop(self, err: OSError) -> None:
        self.error = err
        with contextlib.suppress(OSError):  # what it still holds cannot be written either
            self._file.close()

    def write(self, msg: MavMessage, time_us: int) -> None:
        """Write an encoded or decoded pymavlink message (its ``get_msgbuf()``) at ``time_us`` [us]."""
        self.write_frame(bytes(msg.get_msgbuf()), time_us)

    def close(self) -> None:
        """Flush and close the file (idempotent). A file in which nothing was ever written is removed:
        a run that never heard its vehicle leaves no empty log behind."""
        if self._file.closed:
            return
        empty = self._file.tell() == 0  # in append mode: nothing before and nothing since
        try:
            self._file.close()
        except OSError as err:  # the last records could not be flushed
            self.error = err
        if empty:
            self.path.unlink(missing_ok=True)

    def discard(self) -> None:
        """Take back every record this writer wrote, then :meth:`close` (so a file left empty is removed
        and one appended to is as it was)."""
        if self._file.closed:
            return
        try:
            self._file.flush()
            self._file.truncate(self._start)
            self._file.seek(self._start)
        except OSError as err:  # the file cannot be written: it is closed as it is
            self.error = err
        self.records = 0
        self.close()

    def __enter__(self) -> TlogWriter:
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        self.close()


class TlogReader:
    """Iterate ``(time_us, message)`` over a .tlog; bad frames are skipped and counted by the codec.

    Reads the whole file into memory: tlogs of a flight are megabytes, not gigabytes.
    """

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self.codec = Codec(255, 190)  # ids unused: decoding only
        self.truncated = False

    def __iter__(self) -> Iterator[tuple[int, MavMessage]]:
        data = self.path.read_bytes()
        pos = 0
        while pos + _STAMP.size + 3 <= len(data):
            (time_us,) = _STAMP.unpack_from(data, pos)
            pos += _STAMP.size
            length = frame_length(data[pos : pos + 3])
            if length is None or pos + length > len(data):
                self.truncated = length is not None
                return
            self.codec.reset()
            for msg in self.codec.decode(data[pos : pos + length]):
                yield time_us, msg
            pos += length
        self.truncated = pos != len(data)
