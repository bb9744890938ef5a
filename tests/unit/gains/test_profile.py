"""Profile files: the bundled ones load; each fault is one error naming file, key and expectation."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml

from a2cpid_mav.errors import ConfigError
from a2cpid_mav.gains.profile import PROFILE_DIR, load_profile


@pytest.mark.parametrize("name", ["ardupilot", "px4"])
def test_bundled_profiles_load(name: str) -> None:
    profile = load_profile(name)
    assert profile.name == name
    assert profile.max_change_pct == 50.0
    assert profile.rates.roll.angle_p.param is not None
    assert profile.torque.yaw.rate_p.conversion == "kd/full_scale"


def test_ardupilot_profile_has_autotune_bounds() -> None:
    t = load_profile("ardupilot").torque.roll
    assert (t.angle_p.min, t.angle_p.max) == (0.5, 40.0)
    assert (t.rate_p.min, t.rate_p.max) == (0.01, 2.0)


def _write(tmp_path: Path, change: dict[str, object]) -> Path:
    data = yaml.safe_load((PROFILE_DIR / "ardupilot.yaml").read_text())
    for dotted, value in change.items():
        node = data
        *parents, leaf = dotted.split(".")
        for p in parents:
            node = node.setdefault(p, {})
        node[leaf] = value
    path = tmp_path / "profile.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


@pytest.mark.parametrize(
    ("change", "expected"),
    [
        ({"colour": "red"}, "colour: unknown key"),
        ({"max_change_pct": -5.0}, "max_change_pct: -5.0 is out of range"),
        ({"max_change_pct": "lots"}, "max_change_pct: expected a number"),
        ({"rates.roll.angle_p.conversion": "kd/full_scale"}, "rates.roll.angle_p.conversion"),
        ({"torque.roll.rate_p.conversion": "kp"}, "torque.roll.rate_p.conversion"),
        ({"torque.roll.rate_p.conversion": "kp*2"}, "expected one of"),
        ({"rates.roll.angle_p.param": "A_VERY_LONG_PARAM_NAME"}, "rates.roll.angle_p.param"),
        ({"torque.roll.rate_p.min": 3.0}, "torque.roll.rate_p: min 3.0 is above max"),
        ({"torque.pitch.rate_p.param": "ATC_RAT_RLL_P"}, "already fed by torque.roll.rate_p"),
        ({"full_scale.roll_n": 0.0}, "full_scale.roll_n"),
        ({"params.retries": 1.5}, "params.retries: expected an integer"),
        ({"rates.roll.angle_p.tilt": 1}, "rates.roll.angle_p.tilt: unknown key"),
    ],
)
def test_profile_errors(tmp_path: Path, change: dict[str, object], expected: str) -> None:
    path = _write(tmp_path, change)
    with pytest.raises(ConfigError) as err:
        load_profile(str(path))
    assert str(path) in str(err.value)
    assert expected in str(err.value)


def test_unknown_profile_name_lists_the_known_ones() -> None:
    with pytest.raises(ConfigError, match="ardupilot, px4"):
        load_profile("betaflight")
