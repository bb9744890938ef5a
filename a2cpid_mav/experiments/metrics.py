"""Tracking metrics of one run, from the daemon's per-step log."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from a2cpid_mav.config import AXIS_NAMES

__all__ = ["run_metrics"]

_ATTITUDE = ("roll", "pitch", "yaw")


def run_metrics(log: dict[str, np.ndarray], from_s: float) -> dict[str, Any]:
    """RMSE and max error per axis (degrees for roll, pitch, yaw; metres for z) and RMS command per axis.

    Only steps at or after ``from_s`` of vehicle time since the first step count; a run no longer than
    ``from_s`` (handed back during the take-off, or a --duration that short) is measured over every step
    it flew, not over its last step alone.
    """
    t = log["t_s"] - log["t_s"][0]
    keep = t >= from_s if t[-1] > from_s else np.ones_like(t, dtype=bool)
    rmse: dict[str, float] = {}
    worst: dict[str, float] = {}
    for axis in AXIS_NAMES:
        error = log[f"{axis}_ref"][keep] - log[axis][keep]
        scale = math.degrees(1.0) if axis in _ATTITUDE else 1.0
        rmse[axis] = float(np.sqrt(np.mean(error**2)) * scale)
        worst[axis] = float(np.max(np.abs(error)) * scale)
    effort = {axis: float(np.sqrt(np.mean(log[f"{axis}_u"][keep] ** 2))) for axis in AXIS_NAMES}
    xy = np.hypot(log["x_ref_m"][keep] - log["x_m"][keep], log["y_ref_m"][keep] - log["y_m"][keep])
    return {
        "rmse_deg": {axis: rmse[axis] for axis in _ATTITUDE},
        "rmse_z_m": rmse["z"],
        "max_error_deg": {axis: worst[axis] for axis in _ATTITUDE},
        "max_error_z_m": worst["z"],
        "rmse_xy_m": float(np.sqrt(np.mean(xy**2))),
        "control_rms": effort,
        "sim_s": float(t[-1]),
    }
