"""Output directories: made when missing, a clear error naming the option when they cannot be."""

from __future__ import annotations

import tempfile
from pathlib import Path

import pytest

from a2cpid_mav.config import Config
from a2cpid_mav.daemon.connect import open_connection
from a2cpid_mav.errors import ConfigError
from a2cpid_mav.experiments import tuning
from a2cpid_mav.experiments.runner import RunSpec
from a2cpid_mav.fileio import make_output_dir


def test_missing_directories_are_made(tmp_path: Path) -> None:
    target = tmp_path / "a" / "b"
    assert make_output_dir(target, "--out") == target and target.is_dir()
    assert make_output_dir(target, "--out") == target  # already there: fine


def test_a_file_in_the_way_names_the_option(tmp_path: Path) -> None:
    (tmp_path / "a-file").write_text("")
    with pytest.raises(ConfigError, match=r"^--out .*a-file/logs: cannot create the directory"):
        make_output_dir(tmp_path / "a-file" / "logs", "--out")


def test_the_daemon_refuses_a_log_directory_before_opening_the_link(tmp_path: Path) -> None:
    (tmp_path / "a-file").write_text("")
    config = Config()
    assert config.logging.tlog
    with pytest.raises(ConfigError, match="log directory"):
        open_connection(config, tmp_path / "a-file" / "logs")


@pytest.fixture
def no_evaluation_flown(monkeypatch: pytest.MonkeyPatch) -> None:
    """Flying an evaluation fails the test: what is refused must be refused before the first one."""

    def must_not_fly(*_: object) -> dict[str, object]:
        raise AssertionError("an evaluation was flown")

    monkeypatch.setattr(tuning, "run_one", must_not_fly)


@pytest.mark.usefixtures("no_evaluation_flown")
def test_tune_refuses_its_output_file_before_the_first_evaluation(tmp_path: Path) -> None:
    (tmp_path / "a-file").write_text("")
    with pytest.raises(ConfigError, match="--out"):
        tuning.tune_pid(tmp_path / "a-file" / "tuned.yaml", log=lambda _: None)


@pytest.mark.usefixtures("no_evaluation_flown")
def test_tune_refuses_a_directory_as_its_output_file_before_the_first_evaluation(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match=rf"^--out {tmp_path}: cannot write the file: Is a directory"):
        tuning.tune_pid(tmp_path, log=lambda _: None)


def test_tune_removes_the_runs_of_its_evaluations_and_keeps_the_overlay(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    temp = tmp_path / "tmp"
    temp.mkdir()
    monkeypatch.setattr(tempfile, "tempdir", str(temp))
    work: list[Path] = []

    def fake_run(spec: RunSpec) -> dict[str, object]:
        work.append(spec.out_dir)
        (spec.out_dir / "runs").mkdir(exist_ok=True)
        return {"handed_back": False, "rmse_deg": {"roll": 1.0, "pitch": 1.0, "yaw": 1.0}, "rmse_z_m": 0.0}

    monkeypatch.setattr(tuning, "run_one", fake_run)
    out = tmp_path / "tuned.yaml"
    summary = tuning.tune_pid(out, duration_s=1.0, max_evaluations=3, log=lambda _: None)
    assert summary["evaluations"] >= 1 and work and all(w.parent == temp for w in work)
    assert list(temp.iterdir()) == [] and "axes:" in out.read_text()


@pytest.mark.usefixtures("no_evaluation_flown")
def test_tune_refuses_a_scenario_whose_sitl_part_is_bad_before_the_first_evaluation(tmp_path: Path) -> None:
    scenario = tmp_path / "bad.yaml"
    scenario.write_text("name: bad\nairframe: no_such_frame.yaml\n")
    with pytest.raises(ConfigError, match=rf"^{scenario}: key 'airframe': no airframe file"):
        tuning.tune_pid(tmp_path / "tuned.yaml", scenario=str(scenario), log=lambda _: None)
