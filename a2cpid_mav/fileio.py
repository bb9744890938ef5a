"""Output directories that say why they cannot be made, atomic file writes (a reader sees the old
file or the new one, never a torn one), and the logs that stopped on a failed write, told once."""

from __future__ import annotations

import contextlib
import errno
import glob
import os
import re
import secrets
import stat
from collections.abc import Iterable, Iterator
from pathlib import Path
from typing import Protocol

from a2cpid_mav.errors import ConfigError

__all__ = [
    "StoppableLog",
    "check_writable",
    "make_output_dir",
    "newly_stopped_logs",
    "removed_if_left_empty",
    "write_atomic",
    "write_target",
]


class StoppableLog(Protocol):
    """A log that stops on a failed write (the step log, the .tlog): ``error`` keeps the failure."""

    @property
    def path(self) -> Path: ...

    @property
    def error(self) -> OSError | None: ...


def newly_stopped_logs(logs: Iterable[StoppableLog | None], told: set[Path]) -> list[str]:
    """``log PATH stopped: WHY`` for each of ``logs`` whose writing failed and whose path is not in
    ``told`` yet (it is added): a log that stops is told once, its flight or session goes on."""
    stopped = []
    for log in logs:
        if log is not None and log.error is not None and log.path not in told:
            told.add(log.path)
            stopped.append(f"log {log.path} stopped: {log.error.strerror or log.error}")
    return stopped


def make_output_dir(path: Path, what: str) -> Path:
    """Create ``path`` (and its parents) if needed; a ConfigError naming ``what`` (the option or key,
    e.g. ``--out``) if it cannot be made, is not a directory, or no file can be written in it (read-only,
    no permission, a full disk): told before the work whose output it is, not after."""
    if path.exists() and not path.is_dir():
        raise ConfigError(f"{what} {path}: exists and is not a directory")
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise ConfigError(f"{what} {path}: cannot create the directory: {err.strerror or err}") from None
    try:
        check_writable(path / ".a2cpid-write-check")  # a temporary file beside that name, removed
    except OSError as err:
        raise ConfigError(f"{what} {path}: cannot write in it: {err.strerror or err}") from None
    return path


@contextlib.contextmanager
def removed_if_left_empty(path: Path) -> Iterator[None]:
    """On leaving, remove the directories of ``path`` that did not exist on entering and are empty
    (deepest first): a run that failed before it recorded anything leaves no empty log directory."""
    absolute = path.absolute()
    missing = [d for d in (absolute, *absolute.parents) if not d.exists()]
    try:
        yield
    finally:
        for directory in missing:
            try:
                directory.rmdir()
            except FileNotFoundError:
                continue
            except OSError:  # not empty (something was recorded), or not ours to remove
                break


def write_atomic(path: Path, data: bytes) -> None:
    """Write ``data`` to ``path`` via a temporary file in the same directory: fsync, rename, fsync the dir.

    The directory is created if needed. A writer killed at any moment leaves the previous file (or
    none) plus at most a stray ``.NAME.*.tmp``; the next write of the same file removes such strays
    (a file has one writer, so any temporary of it found here belongs to a writer that died).
    A failure is the OSError of the step that failed (callers wrap it in their own typed error); one
    before the rename leaves the previous file unchanged and removes the temporary file. A ``path``
    that is a symbolic link is written through: its target gets the new content, the link stays.
    The file keeps the permissions it had; a new one gets those of any new file (the umask's).
    """
    path = write_target(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    for stray in path.parent.glob(f".{glob.escape(path.name)}.*.tmp"):
        if _TEMPORARY_PART.fullmatch(stray.name[len(path.name) + 2 : -len(".tmp")]):  # not NAME.x's
            stray.unlink(missing_ok=True)
    fd, tmp_name = _temporary(path)
    try:
        with os.fdopen(fd, "wb") as tmp:
            tmp.write(data)
            tmp.flush()
            os.fsync(tmp.fileno())
        os.replace(tmp_name, path)
    except BaseException:
        Path(tmp_name).unlink(missing_ok=True)
        raise
    dir_fd = os.open(path.parent, os.O_RDONLY)
    try:
        os.fsync(dir_fd)
    finally:
        os.close(dir_fd)


def check_writable(path: Path) -> None:
    """Raise an OSError if :func:`write_atomic` could not write ``path``; meant for start-up, so that a
    file that could never be written is refused before anything depends on it.

    Creates the directory if needed, then creates and removes a temporary file there (named like
    write_atomic's, so one left by a kill is removed by the next write); a directory at ``path`` is an
    IsADirectoryError. It cannot foresee a disk that fills up later.
    """
    path = write_target(path)
    if path.is_dir():
        raise IsADirectoryError(errno.EISDIR, os.strerror(errno.EISDIR), str(path))
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp_name = _temporary(path)
    os.close(fd)
    Path(tmp_name).unlink()


def write_target(path: Path) -> Path:
    """The file a write of ``path`` changes: ``path``, or the end of the symbolic links it is. A loop
    of links is an OSError (ELOOP) naming ``path``, as the system's own calls report it."""
    if not path.is_symlink():
        return path
    try:
        return path.resolve()
    except RuntimeError:  # Python 3.11's resolve() on a loop of links
        raise OSError(errno.ELOOP, os.strerror(errno.ELOOP), str(path)) from None


# The random part of a temporary file's name: mkstemp's characters (earlier versions made them) and
# token_hex's; no dot, so the temporaries of ``NAME.b`` are never taken for those of ``NAME``.
_TEMPORARY_PART = re.compile(r"[a-z0-9_]{8}")


def _temporary(path: Path) -> tuple[int, str]:
    """A new temporary file ``.NAME.XXXXXXXX.tmp`` next to ``path``: its descriptor and name. It has
    the permissions of ``path`` if that exists, else those of a new file (0666 less the umask); an
    error names the directory it could not be made in."""
    try:
        mode = stat.S_IMODE(path.stat().st_mode)
    except OSError:
        mode = None
    for _ in range(100):
        name = str(path.parent / f".{path.name}.{secrets.token_hex(4)}.tmp")
        try:
            fd = os.open(name, os.O_WRONLY | os.O_CREAT | os.O_EXCL | os.O_CLOEXEC, 0o666)
        except FileExistsError:
            continue
        except OSError as err:
            raise OSError(err.errno, err.strerror, str(path.parent)) from None
        if mode is not None:
            os.fchmod(fd, mode)
        return fd, name
    raise FileExistsError(errno.EEXIST, "no free temporary file name", str(path.parent))
