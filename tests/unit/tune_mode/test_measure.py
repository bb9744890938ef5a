"""The tune-mode measuring script reads its YAML as the product does: a key given twice is refused."""

from __future__ import annotations

from pathlib import Path

import pytest

from a2cpid_mav.config.schema import load_yaml_mapping
from a2cpid_mav.errors import ConfigError
from a2cpid_mav.tune_mode import measure


def test_a_tuner_config_with_a_key_given_twice_is_refused(tmp_path: Path) -> None:
    config = tmp_path / "tune.overlay.yaml"
    config.write_text("tune:\n  duration_s: 10\n  duration_s: 20\n")
    with pytest.raises(ConfigError) as err:
        measure._tuner_overlay(tmp_path, config)
    assert str(err.value).startswith(f"{config}: not valid YAML (line 3, column 3)")
    assert "key 'duration_s' given twice (first on line 2)" in str(err.value)


def test_a_scenario_with_a_key_given_twice_is_refused_before_any_flight(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    scenario = tmp_path / "tune_mass.yaml"
    scenario.write_text("seed: 1\nseed: 2\n")
    monkeypatch.setattr(measure, "SCENARIO", scenario)
    with pytest.raises(ConfigError, match=r"key 'seed' given twice \(first on line 1\)") as err:
        measure.fly_once(1, tune=False, duration_s=1.0, speed=1.0)
    assert str(err.value).startswith(f"{scenario}: not valid YAML (line 2, column 1)")


def test_a_tuner_config_is_merged_with_the_run_settings(tmp_path: Path) -> None:
    config = tmp_path / "tune.overlay.yaml"
    config.write_text("tune:\n  duration_s: 10\nlink:\n  heartbeat_timeout_s: 5.0\n")
    overlay = load_yaml_mapping(measure._tuner_overlay(tmp_path, config))
    assert overlay["tune"] == {"duration_s": 10, "backup_dir": str(tmp_path)}
    assert overlay["link"] == {"heartbeat_timeout_s": 5.0, "telemetry_timeout_s": 1.0}
