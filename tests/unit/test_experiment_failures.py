"""One failed run of an experiment does not lose the others: they are written, and the error names it."""

from __future__ import annotations

import errno
import io
import json
import os
import re
from pathlib import Path
from typing import Any

import pytest

from a2cpid_mav.cli import main
from a2cpid_mav.errors import ConfigError, LinkError, RunsFailedError
from a2cpid_mav.experiments import runner, session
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
    assert "The paper's table under gusts" in (tmp_path / "results.md").read_text()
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


def test_results_md_lists_the_failed_runs(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(runner, "run_one", _fake_run)
    with pytest.raises(RunsFailedError):
        run_experiment(["gusts"], ["pid"], seeds=3, jobs=1, out_dir=tmp_path, figures=False)
    md = (tmp_path / "results.md").read_text()
    assert "## Failed runs" in md and "- gusts pid seed 2: no heartbeat from the vehicle" in md
    assert [r["seed"] for r in json.loads((tmp_path / "results.json").read_text())] == [1, 3]


def _no_vehicle(spec: RunSpec) -> dict[str, Any]:
    raise LinkError("no heartbeat from the vehicle")


def test_when_every_run_fails_the_outputs_say_so(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(runner, "run_one", _no_vehicle)
    (tmp_path / "results.json").write_text('[{"an earlier": "experiment"}]')
    with pytest.raises(RunsFailedError, match="no run flew"):
        run_experiment(["gusts"], ["pid"], seeds=1, jobs=1, out_dir=tmp_path, figures=False)
    assert json.loads((tmp_path / "results.json").read_text()) == []
    md = (tmp_path / "results.md").read_text()
    assert "No run succeeded." in md and "- gusts pid seed 1: no heartbeat from the vehicle" in md
    assert "The paper's table" not in md  # quoted beside gusts runs only


def test_the_papers_gusts_table_is_quoted_only_beside_gusts_runs(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setattr(runner, "run_one", lambda spec: {**_fake_run(spec), "scenario": "square"})
    run_experiment(["square"], ["pid"], seeds=1, jobs=1, out_dir=tmp_path, figures=False)
    md = (tmp_path / "results.md").read_text()
    assert "| square | pid | 1 |" in md and "gusts" not in md


def test_json_lists_the_runs_that_flew_even_when_one_failed(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    monkeypatch.setattr(runner, "run_one", _fake_run)
    args = ["experiment", "run", "gusts", "--controller", "pid", "--seeds", "3", "--out", str(tmp_path)]
    assert main([*args, "--no-figures", "--json"]) == LinkError.exit_code
    assert [r["seed"] for r in json.loads(capsys.readouterr().out)] == [1, 3]


def test_a_failed_run_is_named_by_the_scenario_name_not_the_file_name(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setattr(runner, "run_one", _no_vehicle)
    mine = tmp_path / "gusts.yaml"
    mine.write_text("name: calm\nreference: {kind: hover}\n")
    log = io.StringIO()
    with pytest.raises(RunsFailedError) as failed:
        run_experiment([str(mine)], ["pid"], seeds=1, jobs=1, out_dir=tmp_path / "o", figures=False, log=log)
    assert "calm pid seed 0: no heartbeat" in str(failed.value) and "gusts" not in str(failed.value)
    assert "[1/1] failed: calm pid seed 0" in log.getvalue()


def _interrupted_at_seed_3(spec: RunSpec) -> dict[str, Any]:
    if spec.seed == 3:
        raise KeyboardInterrupt
    return _fake_run(spec)


def test_an_interrupt_writes_the_runs_that_finished_and_propagates(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setattr(runner, "run_one", _interrupted_at_seed_3)
    (tmp_path / "figures").mkdir()
    (tmp_path / "figures" / "old.png").write_bytes(b"an earlier experiment's")
    with pytest.raises(KeyboardInterrupt):
        run_experiment(["gusts"], ["pid"], seeds=4, jobs=1, out_dir=tmp_path)
    assert [r["seed"] for r in json.loads((tmp_path / "results.json").read_text())] == [1]
    md = (tmp_path / "results.md").read_text()
    assert "**The experiment was interrupted** after 2 of 4 runs" in md
    assert "- gusts pid seed 3\n- gusts pid seed 4\n" in md  # did not fly
    assert "- gusts pid seed 2: no heartbeat from the vehicle" in md  # failed
    assert "| gusts | pid | 1 |" in md
    assert not (tmp_path / "figures" / "old.png").exists()


def test_ctrl_c_exits_130_with_the_results_written(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    monkeypatch.setattr(runner, "run_one", _interrupted_at_seed_3)
    args = ["experiment", "run", "gusts", "--controller", "pid", "--seeds", "4", "--out", str(tmp_path)]
    assert main([*args, "--json"]) == 130
    assert capsys.readouterr().err.endswith("a2cpid-mav: interrupted (SIGINT)\n")
    assert [r["seed"] for r in json.loads((tmp_path / "results.json").read_text())] == [1]


@pytest.mark.parametrize(
    ("blocked", "as_dir"), [("results.json", True), ("results.md", True), ("runs", False), ("figures", False)]
)
def test_an_output_path_that_cannot_be_written_is_refused_before_any_run(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, blocked: str, as_dir: bool
) -> None:
    monkeypatch.setattr(runner, "run_one", _must_not_fly)
    path = tmp_path / blocked
    if as_dir:
        path.mkdir()
    else:
        path.write_text("in the way")
    with pytest.raises(ConfigError, match=re.escape(str(path))):
        run_experiment(["gusts"], ["pid"], seeds=1, jobs=1, out_dir=tmp_path)


def test_a_figures_file_is_no_obstacle_without_figures(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setattr(runner, "run_one", _fake_run)
    (tmp_path / "figures").write_text("in the way")
    assert len(run_experiment(["gusts"], ["pid"], seeds=1, jobs=1, out_dir=tmp_path, figures=False)) == 1


def _disk_full(*args: Any) -> Any:
    raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))


@pytest.mark.parametrize("step", ["make_figures", "write_results_md"])
def test_a_write_that_fails_after_the_runs_names_the_file_and_keeps_results_json(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, step: str
) -> None:
    monkeypatch.setattr(runner, "run_one", _fake_run)
    monkeypatch.setattr(session, step, _disk_full)
    expected = tmp_path / ("figures" if step == "make_figures" else "results.md")
    with pytest.raises(ConfigError, match=rf"^{re.escape(str(expected))}: cannot write: No space left"):
        run_experiment(["gusts"], ["pid"], seeds=1, jobs=1, out_dir=tmp_path)
    assert [r["seed"] for r in json.loads((tmp_path / "results.json").read_text())] == [1]


def _must_not_fly(spec: RunSpec) -> dict[str, Any]:
    raise AssertionError(f"flew {spec}")
