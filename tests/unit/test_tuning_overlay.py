"""The tuned-PID overlay file: roll and pitch share gains but are written out in full, no YAML alias."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import yaml

from a2cpid_mav.experiments.tuning import _overlay


def test_overlay_writes_roll_and_pitch_in_full() -> None:
    text = yaml.safe_dump(_overlay(np.array([0.9, 0.04, 0.15, 3.5, 0.2])), sort_keys=True)
    assert "&" not in text and "*" not in text
    axes = yaml.safe_load(text)["axes"]
    assert axes["roll"] == axes["pitch"] == {"static": {"kp": 0.9, "ki": 0.04, "kd": 0.15}}
    assert axes["yaw"] == {"static": {"kp": 3.5, "ki": 0.0, "kd": 0.2}}


def test_tuning_flies_each_point_once_with_every_disturbance_taken_out(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    from a2cpid_mav.config.schema import load_yaml_mapping
    from a2cpid_mav.experiments import tuning
    from a2cpid_mav.experiments.runner import RunSpec

    flown: list[tuple[float, ...]] = []
    disturbances: list[object] = []

    def fake_run(spec: RunSpec) -> dict[str, object]:
        assert spec.overrides is not None
        gains, yaw = spec.overrides["axes"]["roll"]["static"], spec.overrides["axes"]["yaw"]["static"]
        flown.append((gains["kp"], gains["ki"], gains["kd"], yaw["kp"], yaw["kd"]))
        disturbances.append(load_yaml_mapping(spec.scenario_path)["disturbances"])
        roll = (gains["kp"] - 0.9) ** 2 + (gains["kd"] - 0.15) ** 2 + 1.0
        return {"handed_back": False, "rmse_deg": {"roll": roll, "pitch": roll, "yaw": 1.0}, "rmse_z_m": 0.0}

    monkeypatch.setattr(tuning, "run_one", fake_run)
    out = tmp_path / "tuned.yaml"
    summary = tuning.tune_pid(out, scenario="mass", duration_s=1.0, max_evaluations=8, log=lambda _: None)
    assert len(flown) == len(set(flown)) == summary["evaluations"] == 8, "8 points, none flown twice"
    assert all(d == {"gusts": {"preset": "none"}} for d in disturbances), "no mass schedule, noise or latency"
    assert flown[0][1] == pytest.approx(0.05)
    header = out.read_text()
    assert "at the start (the static defaults, roll/pitch K_i 0.05 for the log search)" in header
