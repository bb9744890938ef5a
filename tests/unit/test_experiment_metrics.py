"""Run metrics from a step log: the take-off is left out, unless the run ended during it."""

from __future__ import annotations

import math

import numpy as np
import pytest

from a2cpid_mav.config import AXIS_NAMES
from a2cpid_mav.experiments.metrics import run_metrics


def _log(t_s: np.ndarray, roll_error_rad: np.ndarray) -> dict[str, np.ndarray]:
    zeros = np.zeros_like(t_s)
    log = {"t_s": t_s, "x_m": zeros, "y_m": zeros, "x_ref_m": zeros, "y_ref_m": zeros}
    for axis in AXIS_NAMES:
        log[axis], log[f"{axis}_ref"], log[f"{axis}_u"] = zeros, zeros, zeros
    log["roll_ref"] = roll_error_rad
    return log


def test_steps_before_metrics_from_s_do_not_count() -> None:
    t = np.arange(0.0, 10.0, 0.01)
    error = np.where(t < 3.0, 1.0, 0.01)  # a large take-off transient, then 0.01 rad
    metrics = run_metrics(_log(t + 50.0, error), from_s=3.0)  # times count from the first step
    assert metrics["rmse_deg"]["roll"] == pytest.approx(math.degrees(0.01))
    assert metrics["max_error_deg"]["roll"] == pytest.approx(math.degrees(0.01))


def test_a_run_that_ended_during_the_take_off_is_measured_over_all_it_flew() -> None:
    t = np.arange(0.0, 1.4, 0.01)  # handed back at 1.4 s, before metrics_from_s
    error = np.full_like(t, 0.2)
    metrics = run_metrics(_log(t, error), from_s=3.0)
    assert metrics["rmse_deg"]["roll"] == pytest.approx(math.degrees(0.2))
    assert all(math.isfinite(v) for v in metrics["rmse_deg"].values())


def test_a_run_that_ends_exactly_at_metrics_from_s_is_measured_over_all_it_flew() -> None:
    # --duration 3 with metrics_from_s 3: the last step is at 3.0 s. Its one sample is no measure, and
    # the warning the experiment prints says every step counts.
    t = np.round(np.arange(0.0, 3.001, 0.01), 2)
    error = np.where(t < 3.0, 0.1, 0.3)
    metrics = run_metrics(_log(t, error), from_s=3.0)
    assert metrics["max_error_deg"]["roll"] == pytest.approx(math.degrees(0.3))
    assert metrics["rmse_deg"]["roll"] < 0.5 * math.degrees(0.3)
