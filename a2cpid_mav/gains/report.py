"""What the daemon learned, per axis: static, current and averaged dynamic gains, effective gains, health.

Built from a learner state file (:func:`a2cpid_mav.state_file.load_state`) and optionally the per-step
log (docs/daemon.md), whose ``a_kp_d, a_ki_d, a_kd_d`` columns over the last ``window_s`` seconds of
vehicle time give the averaged increments. Effective gains are what the daemon's PID multiplies the
errors by, max(static + increment, 0) per gain (:meth:`a2cpid_mav.control.pid.IncrementalPID.output`
cuts a negative total at zero): with a log the mean of that over the window's rows, else that of the
current increments. Gains are in the daemon's units for the mode flown (:data:`COMMAND_UNITS`).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from a2cpid_mav.config import AXIS_NAMES
from a2cpid_mav.daemon.steplog import read_step_log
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
    """Gains to push: control mode flown, effective gains per axis, torque full scales known to the source."""

    mode: str
    gains: dict[str, Gains]
    full_scales: dict[str, float]
    source: str


@dataclass(frozen=True)
class GainsReport:
    mode: str
    steps: int
    window_s: float
    log_rows: int  # step-log rows averaged (0 without a log)
    axes: tuple[AxisReport, ...]
    full_scales: dict[str, float]
    source: str

    def gain_set(self) -> GainSet:
        return GainSet(
            self.mode, {a.axis: a.effective for a in self.axes}, dict(self.full_scales), self.source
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
    if mode not in COMMAND_UNITS:
        raise StateFileError(f"{source}: saved control mode {mode!r} is neither 'rates' nor 'torque'")
    dynamic = np.asarray(state.arrays["last_dynamic_gains"], dtype=np.float64).reshape(len(AXIS_NAMES), 3)
    windows, rows = (None, 0) if log_path is None else _log_windows(log_path, window_s)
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


def _log_windows(path: Path, window_s: float) -> tuple[dict[str, np.ndarray | None], int]:
    """Per axis the finite increment rows (n, 3) of the last ``window_s`` [s] (None if none), and the
    number of rows in the window."""
    try:
        log = read_step_log(path)
    except (OSError, ValueError) as err:
        raise ConfigError(f"{path}: cannot read step log: {err}") from err
    t = log.get("t_s")
    if t is None or t.size == 0 or not np.isfinite(t).any():
        raise ConfigError(f"{path}: step log has no rows with a time t_s")
    in_window = t >= np.nanmax(t) - window_s
    out: dict[str, np.ndarray | None] = {}
    for axis in AXIS_NAMES:
        cols = [f"{axis}_{k}_d" for k in Gains._fields]
        missing = [c for c in cols if c not in log]
        if missing:
            raise ConfigError(f"{path}: step log lacks column(s) {', '.join(missing)}")
        values = np.stack([log[c][in_window] for c in cols], axis=1)  # (rows, 3)
        finite = np.isfinite(values).all(axis=1)
        out[axis] = values[finite] if finite.any() else None
    return out, int(in_window.sum())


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
            "sigma": a.sigma,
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


def _fmt(g: Gains | None) -> str:
    if g is None:
        return f"{'-':>29}"
    return " ".join(f"{v:9.4g}" if math.isfinite(v) else f"{v!s:>9}" for v in g)


def report_table(report: GainsReport) -> str:
    """A human-readable table (kp ki kd per column group)."""
    log = (
        f", dynamic mean over the last {report.window_s:g} s ({report.log_rows} rows)"
        if report.log_rows
        else ""
    )
    lines = [
        f"{report.source}: {report.mode} mode, {report.steps} learning steps{log}",
        f"{'axis':5} {'unit':6} {'static kp ki kd':>29} | {'dynamic (current)':>29} | "
        f"{'dynamic (mean)':>29} | {'effective':>29} | {'sigma':>8}  health",
    ]
    for a in report.axes:
        health = " ".join(f"{k}={v}" for k, v in a.health.items())
        lines.append(
            f"{a.axis:5} {COMMAND_UNITS[report.mode][a.axis]:6} {_fmt(a.static)} | {_fmt(a.dynamic)} | "
            f"{_fmt(a.dynamic_mean)} | {_fmt(a.effective)} | {a.sigma:8.3g}  {health}"
        )
    return "\n".join(lines)
