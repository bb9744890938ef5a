"""A YAML integer too large for a float (YAML integers have no bound) given for a number is a
configuration error naming the file and key, in the companion's config, in a scenario file and in the
SITL's: never an OverflowError. An integer field takes it as the integer it is."""

from __future__ import annotations

from pathlib import Path

import pytest

import sitl.errors
from a2cpid_mav.config import load_config
from a2cpid_mav.errors import ConfigError
from a2cpid_mav.experiments.scenario import load_scenario
from sitl.scenario import load_scenario as load_sitl_scenario

HUGE = "1" + "0" * 400


def test_in_the_companion_config(tmp_path: Path) -> None:
    path = tmp_path / "huge.yaml"
    path.write_text(f"learner:\n  init_range: {HUGE}\n")
    with pytest.raises(ConfigError, match=r"huge\.yaml: learner\.init_range: expected a finite number"):
        load_config(path)


def test_an_integer_field_takes_it_as_the_integer_it_is(tmp_path: Path) -> None:
    path = tmp_path / "huge-seed.yaml"
    path.write_text(f"learner:\n  seed: {HUGE}\n")
    assert load_config(path).learner.seed == int(HUGE)


def test_in_a_scenario_file(tmp_path: Path) -> None:
    path = tmp_path / "huge.yaml"
    path.write_text(f"name: huge\nduration_s: {HUGE}\n")
    with pytest.raises(ConfigError, match=r"huge\.yaml: duration_s: expected a finite number >= 0\.1"):
        load_scenario(path)
    with pytest.raises(
        sitl.errors.ConfigError, match=r"key 'duration_s': expected a number in \[0\.1, 1e\+06\]"
    ):
        load_sitl_scenario(path)


@pytest.mark.parametrize(
    ("text", "what"),
    [
        ("control:\n  rate_hz: " + "9" * 5000 + "\n", "cannot be read (Exceeds the limit (4300 digits)"),
        ("x: " + "[" * 1000 + "]" * 1000 + "\n", "nested too deeply to read"),
        ("a: " + "{a: " * 3000 + "1" + "}" * 3000 + "\n", "nested too deeply to read"),
    ],
    ids=["5000-digit integer", "1000 nested lists", "3000 nested mappings"],
)
def test_what_python_cannot_hold_is_a_config_error_of_the_file_in_both_readers(
    tmp_path: Path, text: str, what: str
) -> None:
    path = tmp_path / "odd.yaml"
    path.write_text(text)
    with pytest.raises(ConfigError, match=r"odd\.yaml: ") as companion:
        load_config(path)
    assert what in str(companion.value)
    with pytest.raises(sitl.errors.ConfigError) as sitl_side:
        load_sitl_scenario(path)
    assert what in str(sitl_side.value)
