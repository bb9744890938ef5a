"""The command line: exit codes, one-line errors, JSON output of the learner benchmark."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from a2cpid_mav.cli import main

ROOT = Path(__file__).resolve().parents[2]


def test_config_check_ok(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["config", "check", str(ROOT / "configs" / "default.yaml")]) == 0
    assert capsys.readouterr().out.strip() == "ok"


def test_config_check_error_exit_code_and_message(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    bad = tmp_path / "bad.yaml"
    bad.write_text("learner:\n  seed: -1\n")
    assert main(["config", "check", str(bad)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("a2cpid-mav: error: ") and "learner.seed" in err and str(bad) in err


def test_config_doc_yaml_round_trips(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["config", "doc", "--yaml"]) == 0
    out = tmp_path / "d.yaml"
    out.write_text(capsys.readouterr().out)
    assert main(["config", "check", str(out)]) == 0


def test_bench_learner_json(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["bench", "learner", "--steps", "300", "--json"]) == 0
    result = json.loads(capsys.readouterr().out)
    step = result["learner_step_us"]
    assert 0 < step["median"] <= step["p99"] <= step["max"]
    assert 0 < result["command_us"]["median"] < step["median"]  # the command is part of the period
    assert result["steps_per_s"] > 0 and result["steps"] == 300 and result["health_ok"] is True


def test_bad_arguments_exit_2(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as info:
        main(["bench", "learner", "--steps", "0"])
    assert info.value.code == 2
    assert "positive integer" in capsys.readouterr().err
