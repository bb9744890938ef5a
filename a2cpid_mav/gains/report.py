"""What the daemon learned, per axis: static, current and averaged dynamic gains, effective gains, health.

Built from a learner state file (:func:`a2cpid_mav.state_file.load_state`) and optionally the per-step
log (docs/daemon.md), whose ``a_kp_d, a_ki_d, a_kd_d`` columns over the last ``window_s`` seconds of
vehicle time give the averaged increments; a log whose header records other static gains than the
state's (another run or config) is refused. Effective gains are what the daemon's PID multiplies the
errors by, max(static + increment, 0) per gain (:meth:`a2cpid_mav.control.pid.IncrementalPID.output`
cuts a negative total at zero): with a log the mean of that over the window's rows, else that of the
current increments. Gains are in the daemon's units for the mode flown (:data:`COMMAND_UNITS`).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from a2cpid_mav.config import AXIS_NAMES
from a2cpid_mav.daemon.steplog import read_step_log, read_step_log_static_gains, telling_read_errors
from a2cpid_mav.errors import ConfigError, StateFileError
from a2cpid_mav.gains.conversion import ATTITUDE_AXES, Gains
from a2cpid_mav.state_file import LearnerState

__all__ = [
    "COMMAND_UNITS",
    "AxisReport",
    "GainSet",
    "GainsReport",
    "build_report",
    "full_scales_from_config",
    "report_mapping",
    "report_table",
]

#: Command unit per axis and control mode (gains are this per rad, per rad s, per rad/s; z per m).
COMMAND_UNITS = {
    "torque": {"roll": "N", "pitch": "N", "yaw": "N m", "z": "m/s^2"},
    "rates": {"roll": "rad/s", "pitch": "rad/s", "yaw": "rad/s", "z": "m/s^2"},
}
_HEALTH = ("skipped_updates", "zeroed_gains", "rejected_inputs", "adam_steps")
_FULL_SCALE_KEYS = {
    "roll": "roll_torque_full_scale_n",
    "pitch": "pitch_torque_full_scale_n",
    "yaw": "yaw_torque_full_scale_nm",
}


@dataclass(frozen=True)
class AxisReport:
    """One axis; ``dynamic_mean`` is None without a step log (or with no finite rows in the window)."""

    axis: str
    static: Gains
    dynamic: Gains
    dynamic_mean: Gains | None
    effective: Gains
    sigma: float
    health: dict[str, int]


@dataclass(frozen=True)
class GainSet:
    """Gains to push: control mode flown, effective gains per axis, torque full scales known to the source;
    ``static``: the static gains per axis, when the source has them (the review tells what was learned)."""

    mode: str
    gains: dict[str, Gains]
    full_scales: dict[str, float]
    source: str
    static: dict[str, Gains] = field(default_factory=dict)


@dataclass(frozen=True)
class GainsReport:
    mode: str
    steps: int
    window_s: float  # averaged over (the whole log's span when --window is longer)
    log_rows: int  # step-log rows averaged (0 without a log)
    axes: tuple[AxisReport, ...]
    full_scales: dict[str, float]
    source: str

    def gain_set(self) -> GainSet:
        return GainSet(
            self.mode,
            {a.axis: a.effective for a in self.axes},
            dict(self.full_scales),
            self.source,
            {a.axis: a.static for a in self.axes},
        )


def full_scales_from_config(config: Mapping[str, Any]) -> dict[str, float]:
    """Torque full scales [N, N, N m] from a config mapping's ``vehicle`` section (empty if absent)."""
    vehicle = config.get("vehicle")
    if not isinstance(vehicle, Mapping):
        return {}
    out = {}
    for axis, key in _FULL_SCALE_KEYS.items():
        value = vehicle.get(key)
        if isinstance(value, int | float) and not isinstance(value, bool) and value > 0:
            out[axis] = float(value)
    return out


def build_report(
    state: LearnerState, *, source: str, log_path: Path | None = None, window_s: float = 10.0
) -> GainsReport:
    """The per-axis report of ``state``; ``log_path`` adds the increments averaged over ``window_s`` [s]."""
    if not window_s > 0:
        raise ConfigError(f"--window: expected a positive number of seconds, got {window_s!r}")
    try:
        mode = str(state.config["control"]["mode"])
        axes_cfg = state.config["axes"]
        static = {a: Gains(*(float(axes_cfg[a]["static"][k]) for k in Gains._fields)) for a in AXIS_NAMES}
    except (KeyError, TypeError, ValueError) as err:
        raise StateFileError(
            f"{source}: the saved config has no usable control mode / static gains ({err})"
        ) from err
    bad = [f"{a}.{k}" for a, g in static.items() for k, v in g._asdict().items() if not math.isfinite(v)]
    if bad:
        raise StateFileError(f"{source}: the saved config's static gains {', '.join(bad)} are not finite")
    if mode not in COMMAND_UNITS:
        raise StateFileError(f"{source}: saved control mode {mode!r} is neither 'rates' nor 'torque'")
    dynamic = np.asarray(state.arrays["last_dynamic_gains"], dtype=np.float64).reshape(len(AXIS_NAMES), 3)
    if log_path is not None:
        _check_log_static_gains(log_path, static, source)
    windows, rows = None, 0
    if log_path is not None:
        windows, rows, window_s = _log_windows(log_path, window_s)
    reports = []
    for i, axis in enumerate(AXIS_NAMES):
        dyn = Gains(*(float(v) for v in dynamic[i]))
        window = None if windows is None else windows[axis]
        mean = None if window is None else Gains(*(float(v) for v in window.mean(axis=0)))
        effective = _effective(static[axis], window if window is not None else dynamic[i])
        health = {name: int(np.asarray(state.arrays[name]).reshape(-1)[i]) for name in _HEALTH}
        sigma = float(np.asarray(state.arrays["last_sigma"]).reshape(-1)[i])
        reports.append(AxisReport(axis, static[axis], dyn, mean, effective, sigma, health))
    return GainsReport(
        mode, state.steps, window_s, rows, tuple(reports), full_scales_from_config(state.config), source
    )


def _effective(static: Gains, increments: np.ndarray) -> Gains:
    """The gains the daemon's PID applies, max(K_s + K_d, 0) per gain, for one row of increments (3,)
    or the mean of them over rows (n, 3): each row cut at zero first, as each step was flown."""
    gains = np.maximum(np.asarray(static, dtype=np.float64) + np.atleast_2d(increments), 0.0)
    return Gains(*(float(v) for v in gains.mean(axis=0)))


def _log_static_gains(path: Path) -> dict[str, Gains]:
    """The static gains a step log's first line records, per axis (as written, ``%g``)."""
    with telling_read_errors(path):
        parsed = read_step_log_static_gains(path)
    if parsed is None:
        raise ConfigError(
            f"{path}: its first line is not a step log's header (static gains kp, ki, kd for "
            f"{', '.join(AXIS_NAMES)}): cannot tell which run it is of"
        )
    return {axis: Gains(*gains) for axis, gains in parsed.items()}


def _check_log_static_gains(path: Path, static: Mapping[str, Gains], source: str) -> None:
    """Refuse a step log whose static gains are not the state's: a log of another run or config, whose
    increments were learned around other gains. Compared as the log writes them (``%g``)."""
    logged = _log_static_gains(path)
    for axis in AXIS_NAMES:
        for name, want, got in zip(Gains._fields, static[axis], logged[axis], strict=True):
            if float(f"{want:g}") != got:
                raise ConfigError(
                    f"--log {path}: static gain {axis} {name}={got:g} differs from the state's "
                    f"{axis} {name}={want:g} (--state {source}): a step log of another run or config"
                )


def _log_windows(path: Path, window_s: float) -> tuple[dict[str, np.ndarray | None], int, float]:
    """Per axis the finite increment rows (n, 3) of the last ``window_s`` [s] (None if none), the
    number of rows in the window and its length [s]: the log's span if ``window_s`` is longer."""
    with telling_read_errors(path):
        log = read_step_log(path)
    t = log.get("t_s")
    if t is None or t.size == 0 or not np.isfinite(t).any():
        raise ConfigError(f"{path}: step log has no rows with a time t_s")
    in_window = t >= np.nanmax(t) - window_s
    window_s = min(window_s, float(np.nanmax(t) - np.nanmin(t)))  # longer than the log: all of it
    out: dict[str, np.ndarray | None] = {}
    for axis in AXIS_NAMES:
        cols = [f"{axis}_{k}_d" for k in Gains._fields]
        missing = [c for c in cols if c not in log]
        if missing:
            raise ConfigError(f"{path}: step log lacks column(s) {', '.join(missing)}")
        values = np.stack([log[c][in_window] for c in cols], axis=1)  # (rows, 3)
        finite = np.isfinite(values).all(axis=1)
        out[axis] = values[finite] if finite.any() else None
    return out, int(in_window.sum()), window_s


def _gains_dict(g: Gains | None) -> dict[str, float] | None:
    return None if g is None else {"kp": g.kp, "ki": g.ki, "kd": g.kd}


def report_mapping(report: GainsReport) -> dict[str, dict[str, Any]]:
    """Plain data keyed by axis (``--format json`` / ``yaml``; also a valid ``push --from`` file)."""
    out: dict[str, dict[str, Any]] = {}
    for a in report.axes:
        unit = COMMAND_UNITS[report.mode][a.axis]
        unit = f"({unit})" if "/" in unit or " " in unit else unit
        entry: dict[str, Any] = {
            "static": _gains_dict(a.static),
            "dynamic": _gains_dict(a.dynamic),
            "dynamic_mean": _gains_dict(a.dynamic_mean),
            "effective": _gains_dict(a.effective),
            "sigma": a.sigma if math.isfinite(a.sigma) else None,  # None: the identifier has not learned yet
            "steps": report.steps,
            "health": dict(a.health),
            "mode": report.mode,
            "units": {
                "kp": f"{unit}/{'m' if a.axis == 'z' else 'rad'}",
                "ki": f"{unit}/({'m' if a.axis == 'z' else 'rad'} s)",
                "kd": f"{unit}/({'m' if a.axis == 'z' else 'rad'}/s)",
            },
            "window_s": report.window_s if report.log_rows else None,
            "log_rows": report.log_rows,
        }
        if report.mode == "torque" and a.axis in ATTITUDE_AXES and a.axis in report.full_scales:
            entry["full_scale"] = report.full_scales[a.axis]
        out[a.axis] = entry
    return out


_GROUPS = ("static", "dynamic (current)", "dynamic (mean)", "effective")


def _cells(g: Gains | None) -> list[str]:
    return ["-"] * len(Gains._fields) if g is None else [f"{v:.4g}" for v in g]


def _axis_cells(a: AxisReport) -> list[list[str]]:
    return [_cells(g) for g in (a.static, a.dynamic, a.dynamic_mean, a.effective)]


def _value_width(groups: list[list[list[str]]]) -> int:
    """One width for every value column: the widest value or name, and each group's title fits over its
    three columns."""
    widest = max(len(c) for row in groups for cells in row for c in cells)
    fitting_titles = (math.ceil((len(title) - 2) / 3) for title in _GROUPS)
    return max(widest, *(len(name) for name in Gains._fields), *fitting_titles)


def report_table(report: GainsReport) -> str:
    """A human-readable table: a column group (kp ki kd) per kind of gain, every column as wide as its
    widest value, so that any value lines up."""
    log = (
        f", dynamic mean over the last {report.window_s:g} s ({report.log_rows} rows)"
        if report.log_rows
        else ""
    )
    units = [COMMAND_UNITS[report.mode][a.axis] for a in report.axes]
    sigmas = [f"{a.sigma:.3g}" for a in report.axes]
    groups = [_axis_cells(a) for a in report.axes]
    width = _value_width(groups)
    group_width = 3 * width + 2
    unit_w = max(len("unit"), *(len(u) for u in units))
    sigma_w = max(len("sigma"), *(len(s) for s in sigmas))

    def line(axis: str, unit: str, row: list[str], sigma: str, health: str) -> str:
        return f"{axis:5} {unit:{unit_w}} {' | '.join(row)} | {sigma:>{sigma_w}}  {health}".rstrip()

    def group(cells: list[str]) -> str:
        return " ".join(f"{c:>{width}}" for c in cells)

    lines = [
        f"{report.source}: {report.mode} mode, {report.steps} control steps flown{log}",
        line("", "", [f"{t:^{group_width}}" for t in _GROUPS], "", ""),
        line("axis", "unit", [group(list(Gains._fields))] * len(_GROUPS), "sigma", "health"),
    ]
    for a, unit, sigma, row in zip(report.axes, units, sigmas, groups, strict=True):
        health = " ".join(f"{k}={v}" for k, v in a.health.items())
        lines.append(line(a.axis, unit, [group(cells) for cells in row], sigma, health))
    return "\n".join(lines)
