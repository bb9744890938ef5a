"""The per-step log: one CSV row per control period, columns documented in docs/daemon.md.

Columns: ``t_s`` (vehicle time since boot), ``x_m, y_m, x_ref_m, y_ref_m`` (paper frame), ``thrust``
(normalised), then for each axis a in roll, pitch, yaw, z: ``a_ref, a, a_ep, a_ei, a_ed`` (reference,
state, P / I / D errors, axis units), ``a_kp_d, a_ki_d, a_kd_d`` (dynamic gain increments), ``a_u``
(command), ``a_sigma, a_sm, a_reward, a_td`` (identifier spread and estimate, reward and TD error;
empty on steps without learning). Static gains are constant and written once, in the header comment.
"""

from __future__ import annotations

import contextlib
import math
import re
from collections.abc import Iterator
from pathlib import Path
from typing import TextIO

import numpy as np

from a2cpid_mav.config import AXIS_NAMES
from a2cpid_mav.control.controller import ControlStep
from a2cpid_mav.control.learner import LearnStats
from a2cpid_mav.errors import ConfigError

__all__ = [
    "StepLog",
    "read_step_log",
    "read_step_log_static_gains",
    "step_log_columns",
    "telling_read_errors",
]

_HEADER = "# a2cpid_mav step log; static gains: "  # then per axis "roll kp=%g ki=%g kd=%g", "; " apart
_NUMBER = r"([-+]?(?:\d+(?:\.\d*)?(?:e[-+]?\d+)?|inf|nan))"  # as %g writes one
_AXIS_GAINS = re.compile(rf"(\w+) kp={_NUMBER} ki={_NUMBER} kd={_NUMBER}")
_PER_AXIS = ("ref", "", "ep", "ei", "ed", "kp_d", "ki_d", "kd_d", "u", "sigma", "sm", "reward", "td")


def step_log_columns() -> list[str]:
    columns = ["t_s", "x_m", "y_m", "x_ref_m", "y_ref_m", "thrust"]
    for axis in AXIS_NAMES:
        columns += [axis if not name else f"{axis}_{name}" for name in _PER_AXIS]
    return columns


class StepLog:
    """Buffered CSV writer; flushes at most once per ``flush_every`` rows (and on close).

    A write that fails (a full disk, an SD card remounted read-only) stops the log, never the flight:
    :attr:`error` keeps the failure, later rows are dropped, and the rows written before stay readable.
    """

    def __init__(self, path: Path, static_gains: np.ndarray, flush_every: int = 100) -> None:
        self.path = path
        self._file: TextIO = path.open("w", encoding="utf-8", newline="")
        gains = "; ".join(
            f"{axis} kp={g[0]:g} ki={g[1]:g} kd={g[2]:g}"
            for axis, g in zip(AXIS_NAMES, static_gains, strict=True)
        )
        self._file.write(f"{_HEADER}{gains}\n")
        self._file.write(",".join(step_log_columns()) + "\n")
        self._file.flush()  # a run killed before its first rows still leaves a log that says what it is
        self._rows = 0
        self._flush_every = flush_every
        self._per_axis = np.empty((len(AXIS_NAMES), len(_PER_AXIS)))
        self._row = ",".join(["%.6g"] * len(step_log_columns())) + "\n"  # one %-format per row: a C loop
        self.error: OSError | None = None

    def write(
        self,
        t_s: float,
        xy: tuple[float, float],
        xy_ref: tuple[float, float],
        thrust: float,
        reference: np.ndarray,
        state: np.ndarray,
        step: ControlStep,
        learned: LearnStats | None,
    ) -> None:
        if self.error is not None:
            return
        table = self._per_axis  # (axes, columns per axis), filled in place: no per-row allocation
        table[:, 0] = reference
        table[:, 1] = state
        table[:, 2:5] = step.errors
        table[:, 5:8] = step.dynamic_gains
        table[:, 8] = step.command
        if learned is None:
            table[:, 9:] = math.nan
        else:
            table[:, 9] = learned.sigma
            table[:, 10] = learned.estimate
            table[:, 11] = learned.reward
            table[:, 12] = learned.td_error
        values = [t_s, xy[0], xy[1], xy_ref[0], xy_ref[1], thrust, *table.ravel().tolist()]
        row = self._row % tuple(values)
        if not math.isfinite(sum(values)):  # a non-finite value is an empty cell ("nan" is no number's text)
            row = row.replace("-inf", "").replace("inf", "").replace("nan", "")
        try:
            self._file.write(row)
            self._rows += 1
            if self._rows % self._flush_every == 0:
                self._file.flush()
        except OSError as err:
            self._stop(err)

    def close(self) -> None:
        if self.error is None:
            try:
                self._file.close()
            except OSError as err:  # the last rows could not be flushed
                self.error = err

    def _stop(self, err: OSError) -> None:
        self.error = err
        with contextlib.suppress(OSError):  # what it still holds cannot be written either
            self._file.close()


def read_step_log(path: Path) -> dict[str, np.ndarray]:
    """A step log as one float array per column (empty cells are NaN).

    Every row the writer finished ends in a newline; a last line without one (the writer killed, or the
    power lost, between two flushes) is left out, even if its cut happens to leave a number. Any other
    row that does not fit the header is a ValueError naming its line.
    """
    lines = _text(path).split("\n")
    lines.pop()  # what follows the last newline: "" for a log that ends cleanly, else a torn row
    numbered = [(n, line) for n, line in enumerate(lines, start=1) if line and not line.startswith("#")]
    if not numbered:
        raise ValueError(f"{path}: empty step log")
    header = numbered[0][1].split(",")
    if header[0] != "t_s":
        raise ValueError(f"{path}: line {numbered[0][0]}: not a step log header (it starts with t_s)")
    values: list[list[float]] = []
    for n, line in numbered[1:]:
        cells = line.split(",")
        try:
            if len(cells) != len(header):
                raise ValueError(f"{len(cells)} fields where the header has {len(header)}")
            values.append([float(v) if v else np.nan for v in cells])
        except ValueError as err:
            raise ValueError(f"{path}: line {n}: {err}") from None
    table = np.array(values, dtype=np.float64).reshape(len(values), len(header))
    return {name: table[:, i] for i, name in enumerate(header)}


def read_step_log_static_gains(path: Path) -> dict[str, tuple[float, float, float]] | None:
    """The static gains (kp, ki, kd) per axis that a step log's first line records, as written (%g);
    None if its first line is not that header. OSError if it cannot be read, ValueError if it is no text."""
    first = _text(path, first_line=True).rstrip("\n")
    if not first.startswith(_HEADER):
        return None
    parsed = {}
    for part in first[len(_HEADER) :].split("; "):
        match = _AXIS_GAINS.fullmatch(part)
        if match is not None:
            kp, ki, kd = (float(v) for v in match.groups()[1:])
            parsed[match[1]] = (kp, ki, kd)
    return parsed if set(parsed) == set(AXIS_NAMES) else None


def _text(path: Path, *, first_line: bool = False) -> str:
    """The file's text (or its first line); a file that is not UTF-8 text (a .tlog, a state file) is a
    ValueError saying what a step log is, not the decoder's complaint."""
    try:
        with path.open(encoding="utf-8") as f:
            return f.readline() if first_line else f.read()
    except UnicodeDecodeError as err:
        raise ValueError(
            f"{path}: not a step log (binary data at byte {err.start}; a step log is the CSV "
            "steps-*.csv that a run writes in its --log-dir)"
        ) from None


@contextlib.contextmanager
def telling_read_errors(path: Path) -> Iterator[None]:
    """A step log given on a command line (plot, gains dump --log) that cannot be read is one ConfigError
    line: the system's reason, or what the reader found wrong (which names the file)."""
    try:
        yield
    except OSError as err:
        raise ConfigError(f"{path}: cannot read step log: {err.strerror or err}") from None
    except ValueError as err:
        raise ConfigError(f"cannot read step log: {err}") from None
