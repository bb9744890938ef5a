"""The tuned-PID overlay file: roll and pitch share gains but are written out in full, no YAML alias."""

from __future__ import annotations

import numpy as np
import yaml

from a2cpid_mav.experiments.tuning import _overlay


def test_overlay_writes_roll_and_pitch_in_full() -> None:
    text = yaml.safe_dump(_overlay(np.array([0.9, 0.04, 0.15, 3.5, 0.2])), sort_keys=True)
    assert "&" not in text and "*" not in text
    axes = yaml.safe_load(text)["axes"]
    assert axes["roll"] == axes["pitch"] == {"static": {"kp": 0.9, "ki": 0.04, "kd": 0.15}}
    assert axes["yaw"] == {"static": {"kp": 3.5, "ki": 0.0, "kd": 0.2}}
