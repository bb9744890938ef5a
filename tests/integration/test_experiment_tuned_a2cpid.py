"""tuned-a2cpid through the real system: A2CPID learning on the tuned PID's static gains."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from a2cpid_mav.config.schema import load_yaml_mapping
from a2cpid_mav.daemon.steplog import read_step_log
from a2cpid_mav.experiments.runner import TUNED_PID_FILE
from a2cpid_mav.experiments.session import run_experiment

pytestmark = pytest.mark.slow


def test_tuned_a2cpid_learns_around_the_tuned_static_gains(tmp_path: Path) -> None:
    results = run_experiment(
        ["gusts"], ["tuned-a2cpid", "tuned-pid"], seeds=1, jobs=2, out_dir=tmp_path, duration_s=5.0
    )
    (run,) = [r for r in results if r["controller"] == "tuned-a2cpid"]
    assert not run["handed_back"]
    figure = tmp_path / "figures" / "gusts_tuned_a2cpid_vs_tuned_pid.png"
    assert figure.stat().st_size > 10_000
    assert all(math.isfinite(v) for v in run["rmse_deg"].values())
    roll = load_yaml_mapping(TUNED_PID_FILE)["axes"]["roll"]["static"]
    log_path = Path(run["step_log"])
    header = log_path.read_text(encoding="utf-8").splitlines()[0]
    assert f"roll kp={roll['kp']:g} ki={roll['ki']:g} kd={roll['kd']:g}" in header, header
    kp_increment = read_step_log(log_path)["roll_kp_d"]
    # Learning moved the P increment, and only within half the tuned P gain (the scaled domain).
    assert np.ptp(kp_increment) > 1e-3
    assert np.max(np.abs(kp_increment)) <= 0.5 * roll["kp"]
