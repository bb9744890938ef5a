"""push --from: the simple mapping, and its errors naming file and key."""

from __future__ import annotations

from pathlib import Path

import pytest

from a2cpid_mav.errors import ConfigError
from a2cpid_mav.gains.conversion import Gains
from a2cpid_mav.gains.gainsfile import load_gains_file


def test_simple_mapping(tmp_path: Path) -> None:
    path = tmp_path / "g.yaml"
    path.write_text("mode: torque\nroll: {kp: 0.5, ki: 0, kd: 0.2}\nfull_scale: {roll_n: 3.0}\n")
    gain_set = load_gains_file(path)
    assert gain_set.mode == "torque"
    assert gain_set.gains == {"roll": Gains(0.5, 0.0, 0.2)}
    assert gain_set.full_scales == {"roll": 3.0}


@pytest.mark.parametrize(
    ("text", "expected"),
    [
        ("roll: {kp: 1, ki: 0, kd: 0}\n", "mode: missing"),
        ("mode: fast\nroll: {kp: 1, ki: 0, kd: 0}\n", "mode: expected 'rates' or 'torque'"),
        ("mode: rates\nroll: {kp: 1, kd: 0}\n", "roll: expected a mapping with exactly kp, ki, kd"),
        ("mode: rates\nroll: {kp: x, ki: 0, kd: 0}\n", "roll.kp: expected a finite number"),
        ("mode: rates\nrol: {kp: 1, ki: 0, kd: 0}\n", "rol: unknown key"),
        ("mode: rates\n", "no axis gains"),
        ("mode: torque\nroll: {kp: 1, ki: 0, kd: 1}\nfull_scale: {roll_n: -1}\n", "full_scale.roll_n"),
        (f"mode: rates\nroll: {{kp: {'9' * 400}, ki: 0, kd: 0}}\n", "roll.kp: expected a finite number"),
    ],
)
def test_errors(tmp_path: Path, text: str, expected: str) -> None:
    path = tmp_path / "g.yaml"
    path.write_text(text)
    with pytest.raises(ConfigError) as err:
        load_gains_file(path)
    assert str(path) in str(err.value) and expected in str(err.value)


def test_numbers_as_json_writes_them_are_numbers(tmp_path: Path) -> None:
    # json.dumps writes 1e-05 (no dot): YAML 1.1 would read it as a string, YAML 1.2 and JSON as a number.
    path = tmp_path / "g.json"
    path.write_text(
        '{"mode": "rates", "roll": {"kp": 2e-1, "ki": 1e-05, "kd": -0E+0}, "pitch": '
        '{"kp": 1E2, "ki": 0, "kd": 5e0}}'
    )
    gains = load_gains_file(path).gains
    assert gains == {"roll": Gains(0.2, 1e-05, 0.0), "pitch": Gains(100.0, 0.0, 5.0)}


def test_each_fault_of_a_gains_file_names_its_line(tmp_path: Path) -> None:
    path = tmp_path / "g.yaml"
    path.write_text("mode: rates\nroll:\n  kp: 1\n  ki: .nan\n  kd: 0\nfull_scale: {roll_n: -1}\nbogus: 1\n")
    with pytest.raises(ConfigError) as info:
        load_gains_file(path)
    faults = str(info.value).splitlines()
    assert f"{path}: roll.ki: expected a finite number, got nan (line 4)" in faults
    assert f"{path}: full_scale.roll_n: expected a positive number, got -1 (line 6)" in faults
    assert any(f.startswith(f"{path}: bogus: unknown key") and f.endswith("(line 7)") for f in faults)
