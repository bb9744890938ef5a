"""One failed run of an experiment does not lose the others: they are written, and the error names it."""

from __future__ import annotations

import io
import json
from pathlib import Path
from typing import Any

import pytest

from a2cpid_mav.errors import ConfigError, LinkError, RunsFailedError
from a2cpid_mav.experiments import runner
from a2cpid_mav.experiments.runner import RunSpec
from a2cpid_mav.experiments.session import run_experiment


def _fake_run(spec: RunSpec) -> dict[str, Any]:
    if spec.seed == 2:
        raise LinkError("no heartbeat from the vehicle")
    return {
        "scenario": "gusts",
        "controller": spec.controller,
        "seed": spec.seed,
        "rmse_deg": {"roll": 4.0, "pitch": 4.5, "yaw": 2.5},
        "rmse_z_m": 0.02,
        "rmse_xy_m": 0.8,
        "sim_s": 100.0,
        "wall_s": 3.0,
        "handed_back": False,
    }


def test_the_runs_that_flew_are_written_and_the_failed_one_named(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setattr(runner, "run_one", _fake_run)
    log = io.StringIO()
    with pytest.raises(RunsFailedError) as failed:
        run_experiment(["gusts"], ["pid"], seeds=3, jobs=1, out_dir=tmp_path, figures=False, log=log)
    message = str(failed.value)
    assert "1 of 3 runs failed" in message and "gusts pid seed 2: no heartbeat from the vehicle" in message
    assert str(tmp_path) in message
    assert failed.value.exit_code == LinkError.exit_code
    assert [r["seed"] for r in json.loads((tmp_path / "results.json").read_text())] == [1, 3]
    assert "| gusts | pid | 2 |" in (tmp_path / "results.md").read_text()
    assert "[2/3] failed: gusts pid seed 2" in log.getvalue()


def test_a_bug_is_not_taken_for_a_failed_run(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    def broken(spec: RunSpec) -> dict[str, Any]:
        raise ZeroDivisionError("a bug")

    monkeypatch.setattr(runner, "run_one", broken)
    with pytest.raises(ZeroDivisionError):
        run_experiment(["gusts"], ["pid"], seeds=1, jobs=1, out_dir=tmp_path, figures=False)


def test_a_scenario_the_sitl_would_refuse_fails_before_any_run(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    def must_not_fly(spec: RunSpec) -> dict[str, Any]:
        raise AssertionError("flew a run of a bad scenario")

    monkeypatch.setattr(runner, "run_one", must_not_fly)
    bad = tmp_path / "bad.yaml"
    bad.write_text("name: bad\nairframe: no_such_airframe\nreference: {kind: hover}\n")
    with pytest.raises(ConfigError, match=r"bad\.yaml: .*no_such_airframe\.yaml"):
        run_experiment([str(bad)], ["pid"], seeds=1, jobs=1, out_dir=tmp_path / "out", figures=False)


def test_an_output_directory_that_cannot_be_made_is_a_config_error(tmp_path: Path) -> None:
    blocker = tmp_path / "a-file"
    blocker.write_text("not a directory")
    with pytest.raises(ConfigError, match=r"--out .*a-file/out: cannot create the directory"):
        run_experiment(["gusts"], ["pid"], seeds=1, jobs=1, out_dir=blocker / "out", figures=False)
