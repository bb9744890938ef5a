"""The config tree: defaults documented and equal to configs/default.yaml; a bad file is one clear error."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import pytest
import yaml

from a2cpid_mav.config import Config, default_yaml, field_docs, load_config, to_mapping
from a2cpid_mav.errors import ConfigError

ROOT = Path(__file__).resolve().parents[2]


def test_default_yaml_file_is_the_builtin_defaults() -> None:
    text = (ROOT / "configs" / "default.yaml").read_text()
    assert text == default_yaml(), "regenerate with: a2cpid-mav config doc --yaml > configs/default.yaml"
    assert load_config(ROOT / "configs" / "default.yaml") == Config()


def test_every_key_has_unit_and_documentation() -> None:
    docs = field_docs()
    assert len(docs) > 50
    for d in docs:
        assert d.unit and d.unit != "?", d.key
        assert len(d.doc) > 5, d.key


def test_partial_file_keeps_other_defaults(tmp_path: Path) -> None:
    path = tmp_path / "c.yaml"
    path.write_text("axes:\n  z:\n    learning_rate: 0.02\ncontrol:\n  rate_hz: 200\n")
    config = load_config(path)
    assert config.axes.z.learning_rate == 0.02
    assert config.control.rate_hz == 200.0 and isinstance(config.control.rate_hz, float)
    assert config.axes.roll == Config().axes.roll


@pytest.mark.parametrize(
    ("text", "expected"),
    [
        ("control:\n  rate_hz: 1000\n", "control.rate_hz: 1000 is out of range, expected [1.0, 400.0] (Hz)"),
        ("control:\n  rate_hz: fast\n", "control.rate_hz: expected a number (Hz), got str 'fast'"),
        ("control:\n  rate_hz: .nan\n", "control.rate_hz: expected a finite number (Hz)"),
        ("control:\n  rate_hz: true\n", "control.rate_hz: expected a number (Hz), got bool True"),
        ("contrl:\n  rate_hz: 100\n", "contrl: unknown key (known keys here: control, learner"),
        ("axes:\n  roll:\n    kp: 1\n", "axes.roll.kp: unknown key"),
        ("axes:\n  pitch:\n    static:\n      kd: -0.1\n", "axes.pitch.static.kd: -0.1 is out of range"),
        ("axes:\n  yaw: 3\n", "axes.yaw: expected a mapping of keys, got int 3"),
        ("learner:\n  seed: 1.5\n", "learner.seed: expected an integer, got float 1.5"),
        ("learner:\n  learn: 'yes'\n", "learner.learn: expected true or false, got str 'yes'"),
        ("control:\n  rate_hz: '100'\n", "YAML reads 100 as text: write the number without quotes"),
        ("learner:\n  adam_epsilon: '1e-8'\n", "YAML reads 1e-8 as text: write the number without quotes"),
        ("learner:\n  adam_epsilon: 0.0\n", "learner.adam_epsilon: 0.0 is out of range, expected (0.0, inf]"),
        ("- 1\n- 2\n", "top level must be a mapping of keys, got list"),
        ("control: [1\n", "not valid YAML (line 2"),
        (
            "control:\n  rate_hz: 1\n",
            "link.telemetry_timeout_s: 0.5 s is less than two periods of control.rate_hz 1 Hz (2 s)",
        ),
        (
            "learner:\n  tuner_hidden: 100000\n",
            "learner.tuner_hidden: 100000 is out of range, expected [1, 256]",
        ),
    ],
)
def test_invalid_file_is_one_clear_error_naming_file_key_and_expectation(
    tmp_path: Path, text: str, expected: str
) -> None:
    path = tmp_path / "bad.yaml"
    path.write_text(text)
    with pytest.raises(ConfigError) as info:
        load_config(path)
    message = str(info.value)
    assert str(path) in message
    assert expected in message


def test_all_faults_of_a_file_are_reported_together(tmp_path: Path) -> None:
    path = tmp_path / "bad.yaml"
    path.write_text("control:\n  rate_hz: 0\nlearner:\n  seed: -3\n  nope: 1\n")
    with pytest.raises(ConfigError) as info:
        load_config(path)
    lines = str(info.value).splitlines()
    assert len(lines) == 3 and all(line.startswith(str(path)) for line in lines)


def test_missing_file(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="cannot read"):
        load_config(tmp_path / "absent.yaml")


@pytest.mark.parametrize(
    ("text", "value"),
    [
        ("1.0e+2", 100.0),  # YAML 1.1's own spellings
        ("1.e+2", 100.0),
        ("1.0E-3", 0.001),
        ("1e-3", 0.001),  # and YAML 1.2's and JSON's, which YAML 1.1 reads as text
        ("1.0e2", 100.0),
        ("2E+3", 2000.0),
        (".5", 0.5),
        ("-.5", -0.5),
    ],
)
def test_every_way_of_writing_a_number_is_read_as_one(tmp_path: Path, text: str, value: float) -> None:
    path = tmp_path / "c.yaml"
    path.write_text(f"reference:\n  center_x_m: {text}\n")
    assert load_config(path).reference.center_x_m == value


def test_a_damaged_file_is_one_clear_error_naming_where(tmp_path: Path) -> None:
    path = tmp_path / "c.yaml"
    path.write_bytes(b"control:\n  rate_hz: 1\x000\n")  # a NUL byte, as a bad SD card leaves
    with pytest.raises(ConfigError) as info:
        load_config(path)
    assert str(info.value) == (
        f"{path}: not valid YAML (line 2, column 13): character #x0000 is not allowed "
        "(the file may be damaged)"
    )


def test_a_file_that_is_not_utf8_is_one_clear_error(tmp_path: Path) -> None:
    path = tmp_path / "b.yaml"
    path.write_bytes(b"\xff\xfe")
    with pytest.raises(ConfigError, match=r"b\.yaml: not UTF-8 text \(byte 0"):
        load_config(path)


@pytest.mark.parametrize(
    ("text", "where"),
    [
        (
            "control:\n  rate_hz: 100\n  rate_hz: 200\n",
            "(line 3, column 3): key 'rate_hz' given twice (first on line 2)",
        ),
        (
            "control: {}\nlearner: {}\ncontrol: {}\n",
            "(line 3, column 1): key 'control' given twice (first on line 1)",
        ),
        ("control: {rate_hz: 1, rate_hz: 2}\n", "key 'rate_hz' given twice (first on line 1)"),
    ],
)
def test_a_key_given_twice_is_an_error_naming_file_key_and_line(
    tmp_path: Path, text: str, where: str
) -> None:
    path = tmp_path / "dup.yaml"
    path.write_text(text)
    with pytest.raises(ConfigError) as info:
        load_config(path)
    assert str(info.value).startswith(f"{path}: not valid YAML") and where in str(info.value)


def test_a_merged_key_may_be_overridden(tmp_path: Path) -> None:
    path = tmp_path / "merge.yaml"
    path.write_text(
        "axes:\n  roll: &a {learning_rate: 0.01}\n  pitch:\n    <<: *a\n    learning_rate: 0.02\n"
    )
    config = load_config(path)
    assert config.axes.roll.learning_rate == 0.01 and config.axes.pitch.learning_rate == 0.02


def test_each_fault_names_the_line_its_key_is_written_on(tmp_path: Path) -> None:
    path = tmp_path / "bad.yaml"
    path.write_text(
        "control:\n  rate_hz: fast\naxes:\n  roll:\n    static: {kp: -1}\n  pitch: 3\nnope: 1\n"
        "link:\n\n  connect: 'udp:nothing'\n"
    )
    with pytest.raises(ConfigError) as info:
        load_config(path)
    faults = {line.split(": ")[1]: line for line in str(info.value).splitlines()}
    assert faults["nope"].endswith("(line 7)")
    assert faults["control.rate_hz"].endswith("got str 'fast' (line 2)")
    assert faults["axes.roll.static.kp"].endswith("(line 5)")
    assert faults["axes.pitch"].endswith("expected a mapping of keys, got int 3 (line 6)")
    assert faults["link.connect"].endswith("(line 10)")


def test_a_key_brought_in_by_a_merge_names_the_line_of_its_anchor(tmp_path: Path) -> None:
    path = tmp_path / "merge.yaml"
    path.write_text("axes:\n  roll: &a\n    learning_rate: -1\n  pitch:\n    <<: *a\n    output_limit: 2.0\n")
    with pytest.raises(ConfigError) as info:
        load_config(path)
    faults = str(info.value).splitlines()
    assert any("axes.pitch.learning_rate" in f and f.endswith("(line 3)") for f in faults)
    assert any("axes.roll.learning_rate" in f and f.endswith("(line 3)") for f in faults)


def test_a_merge_of_two_files_names_the_file_each_faulty_key_came_from(tmp_path: Path) -> None:
    import pickle

    from a2cpid_mav.config.schema import deep_merge, from_mapping, load_yaml_mapping

    base, over = tmp_path / "base.yaml", tmp_path / "over.yaml"
    base.write_text("control:\n  rate_hz: -5\nlearner: {seed: 1}\n")
    over.write_text("learner:\n\n  seed: -1\n")
    merged = pickle.loads(pickle.dumps(deep_merge(load_yaml_mapping(base), load_yaml_mapping(over))))
    with pytest.raises(ConfigError) as info:
        from_mapping(Config, merged, source=str(base))
    assert str(info.value).splitlines() == [
        f"{base}: control.rate_hz: -5 is out of range, expected [1.0, 400.0] (Hz) (line 2)",
        f"{base}: learner.seed: -1 is out of range, expected [0, inf] ({over}, line 3)",
    ]


def _leaves(
    mapping: dict[str, object], prefix: tuple[str, ...] = ()
) -> Iterator[tuple[tuple[str, ...], object]]:
    for key, value in mapping.items():
        if isinstance(value, dict):
            yield from _leaves(value, (*prefix, key))
        else:
            yield (*prefix, key), value


def test_a_file_that_restates_one_default_is_the_defaults(tmp_path: Path) -> None:
    # "A file needs only the keys it changes": a key given alone must leave its section's other keys at
    # their defaults, the section's own (axes.z's gains are not roll's), not its class's.
    defaults = Config()
    path = tmp_path / "one.yaml"
    for keys, value in _leaves(to_mapping(defaults)):
        nested: object = value
        for key in reversed(keys):
            nested = {key: nested}
        path.write_text(yaml.safe_dump(nested))
        assert load_config(path) == defaults, ".".join(keys)


def test_the_errors_of_a_file_are_listed_in_the_order_of_its_lines(tmp_path: Path) -> None:
    path = tmp_path / "bad.yaml"
    path.write_text("learner:\n  tuner_hidden: -1\ncontrol:\n  rate_hz: 9999\nlink:\n  connectt: x\n")
    with pytest.raises(ConfigError) as refused:
        load_config(path)
    lines = str(refused.value).splitlines()
    assert [line.rsplit("(line ", 1)[1] for line in lines] == ["2)", "4)", "6)"], lines
