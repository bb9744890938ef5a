"""``a2cpid-mav plot``: one flight at a glance, from the step log ``run`` wrote in its --log-dir.

One PNG, a row per axis (roll, pitch, yaw, z): on the left the reference and the measurement over the
identifier's estimate s_m and its ±3 sigma band, on the right the dynamic gain increments K_d. And a
table on stdout: RMSE and maximum error per axis, and the last K_d the learner applied.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from a2cpid_mav.config import AXIS_NAMES
from a2cpid_mav.daemon.steplog import read_step_log, step_log_columns, telling_read_errors
from a2cpid_mav.errors import ConfigError
from a2cpid_mav.experiments.figures import plot_dynamic_gains, plot_tracking
from a2cpid_mav.experiments.metrics import run_metrics

__all__ = ["FlightPlot", "plot_flight"]

_FIGURE_FORMATS = (".png", ".pdf", ".svg")


@dataclass(frozen=True)
class FlightPlot:
    """What :func:`plot_flight` drew and measured."""

    figure: Path
    flown_s: float
    steps: int
    learning_steps: int  # steps with an identifier estimate (learning on, the transition complete)
    metrics: dict[str, Any]  # run_metrics() of the steps from ``from_s`` on
    last_dynamic_gains: dict[str, tuple[float, float, float]]  # per axis, the last finite K_d row
    from_s: float = 0.0

    def summary_lines(self) -> list[str]:
        lines = [
            f"{self.flown_s:.2f} s flown, {self.steps} control steps ({self.learning_steps} with learning)",
            f"{'axis':<6} {'RMSE':>10} {'max error':>10}   last K_d (kp, ki, kd)",
        ]
        if self.from_s > self.flown_s:
            lines.insert(
                1, f"--from {self.from_s:g} s is past the end of the flight: measured over all of it"
            )
        for axis in AXIS_NAMES:
            if axis == "z":
                rmse, worst, unit = self.metrics["rmse_z_m"], self.metrics["max_error_z_m"], "m"
            else:
                rmse, worst = self.metrics["rmse_deg"][axis], self.metrics["max_error_deg"][axis]
                unit = "deg"
            gains = ", ".join(f"{g:+.4f}" for g in self.last_dynamic_gains[axis])
            lines.append(f"{axis:<6} {rmse:>6.3f} {unit:<3} {worst:>6.3f} {unit:<3}   {gains}")
        return lines


def plot_flight(step_log: Path, out: Path | None = None, from_s: float = 0.0) -> FlightPlot:
    """Draw ``step_log`` into ``out`` (default: the log's name with .png) and measure it from ``from_s``
    [s] of vehicle time after its first step. A ConfigError names the file if it is no step log."""
    figure = out if out is not None else step_log.with_suffix(".png")
    if figure.suffix.lower() not in _FIGURE_FORMATS:
        raise ConfigError(
            f"--out {figure}: the figure's format comes from its name: end it in .png, .pdf or .svg"
        )
    if figure.resolve() == step_log.resolve():
        raise ConfigError(f"--out {figure}: that is the step log itself")
    log = _read(step_log)
    t = log["t_s"] - log["t_s"][0]
    _draw(figure, step_log.name, t, log)
    last: dict[str, tuple[float, float, float]] = {}
    for axis in AXIS_NAMES:
        rows = np.stack([log[f"{axis}_{g}_d"] for g in ("kp", "ki", "kd")], axis=1)
        finite = rows[np.isfinite(rows).all(axis=1)]
        last[axis] = (math.nan,) * 3 if len(finite) == 0 else (finite[-1][0], finite[-1][1], finite[-1][2])
    return FlightPlot(
        figure=figure,
        flown_s=float(t[-1]),
        steps=len(t),
        learning_steps=int(np.isfinite(log["roll_sm"]).sum()),
        metrics=run_metrics(log, from_s),
        last_dynamic_gains=last,
        from_s=from_s,
    )


def _read(path: Path) -> dict[str, np.ndarray]:
    with telling_read_errors(path):
        log = read_step_log(path)
    missing = [c for c in step_log_columns() if c not in log]
    if missing:
        raise ConfigError(f"{path}: not a step log of a2cpid-mav run (no column {missing[0]!r})")
    if len(log["t_s"]) == 0:
        raise ConfigError(f"{path}: step log has no rows (the run stopped before its first control step)")
    if not np.isfinite(log["t_s"]).all():
        row = int(np.flatnonzero(~np.isfinite(log["t_s"]))[0]) + 1
        raise ConfigError(f"{path}: step log row {row} has no time (t_s): damaged or edited")
    return log


def _draw(path: Path, title: str, t: np.ndarray, log: dict[str, np.ndarray]) -> None:
    try:
        import matplotlib
    except ImportError:
        raise ConfigError("plotting needs matplotlib: pip install 'a2cpid_mav[plots]'") from None
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(len(AXIS_NAMES), 2, figsize=(13, 10), sharex=True, width_ratios=(3, 2))
    for row, axis in enumerate(AXIS_NAMES):
        plot_tracking(axes[row, 0], t, log, axis)
        plot_dynamic_gains(axes[row, 1], t, log, axis)
    for ax in axes[-1]:
        ax.set_xlabel("t [s]")
    fig.suptitle(f"{title}: tracking with the identifier's s_m ± 3σ (left), dynamic gains (right)")
    fig.tight_layout()
    try:
        fig.savefig(path, dpi=100)
    except OSError as err:
        raise ConfigError(f"--out {path}: cannot write the figure: {err.strerror or err}") from None
    finally:
        plt.close(fig)
