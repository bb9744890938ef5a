"""Polish of the experiment outputs: a single seed has no spread to print, the attitude figure draws the
measurement on top, and docs/experiments.md's synopsis of `experiment tune` has every option."""

from __future__ import annotations

import io
import re
from pathlib import Path
from typing import Any

import matplotlib.figure
import numpy as np
import pytest

from a2cpid_mav.cli import main
from a2cpid_mav.daemon.steplog import step_log_columns
from a2cpid_mav.experiments import runner
from a2cpid_mav.experiments.figures import make_figures
from a2cpid_mav.experiments.runner import RunSpec
from a2cpid_mav.experiments.scenario import load_scenario
from a2cpid_mav.experiments.session import run_experiment

ROOT = Path(__file__).resolve().parents[2]


def _fake_run(spec: RunSpec) -> dict[str, Any]:
    """A result whose RMSE differs from seed to seed (so more seeds have a spread)."""
    scenario = load_scenario(spec.scenario_path)
    rmse = 1.0 + 0.5 * spec.seed
    return {
        "scenario": scenario.name,
        "controller": spec.controller,
        "seed": spec.seed,
        "rmse_deg": {"roll": rmse, "pitch": rmse, "yaw": rmse},
        "rmse_z_m": 0.01 * rmse,
        "rmse_xy_m": 0.1 * rmse,
        "sim_s": scenario.duration_s,
        "wall_s": 0.1,
        "handed_back": False,
    }


def _experiment(tmp_path: Path, monkeypatch: pytest.MonkeyPatch, seeds: int) -> tuple[str, str]:
    """The table printed and results.md of a faked square experiment with ``seeds`` seeds."""
    monkeypatch.setattr(runner, "run_one", _fake_run)
    log, out = io.StringIO(), tmp_path / "out"
    run_experiment(["square"], ["a2cpid"], seeds=seeds, jobs=1, out_dir=out, figures=False, log=log)
    return log.getvalue(), (out / "results.md").read_text()


def test_one_seed_prints_the_values_alone_and_says_there_is_no_spread(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    printed, md = _experiment(tmp_path, monkeypatch, seeds=1)
    assert "±" not in printed and "±" not in md
    row = next(line for line in md.splitlines() if line.startswith("| square | a2cpid |"))
    assert "| 1.50 | 1.50 | 1.50 | 0.015 | 0.150 |" in row
    assert "one seed per row, so no spread" in printed and "one seed per row, so no spread" in md


def test_several_seeds_print_mean_and_sample_standard_deviation(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    printed, md = _experiment(tmp_path, monkeypatch, seeds=3)  # seeds 1..3: 1.5, 2.0, 2.5
    assert "2.00 ± 0.50" in printed and "| 2.00 ± 0.50 |" in md
    assert "mean ± sample standard deviation over seeds" in md and "one seed" not in md


def _step_log(path: Path, rows: int = 50, moving: tuple[str, ...] = ("roll", "pitch")) -> Path:
    columns = step_log_columns()
    t = np.linspace(0.0, 0.49, rows)
    table = np.zeros((rows, len(columns)))
    table[:, columns.index("t_s")] = t
    for axis in moving:
        table[:, columns.index(axis)] = 0.1 * np.sin(t)
        table[:, columns.index(f"{axis}_sm")] = 0.1 * np.sin(t) + 0.01
        table[:, columns.index(f"{axis}_sigma")] = 0.02
    lines = [",".join(columns)] + [",".join(f"{v:g}" for v in row) for row in table]
    path.write_text("\n".join(lines) + "\n")
    return path


def _drawn(tmp_path: Path, monkeypatch: pytest.MonkeyPatch, step_log: Path) -> dict[str, list[Any]]:
    """The axes of each figure make_figures draws for one a2cpid run, by figure name."""
    drawn: dict[str, list[Any]] = {}

    def keep(fig: Any, path: Any, **kwargs: Any) -> None:
        drawn[Path(path).stem] = fig.axes

    monkeypatch.setattr(matplotlib.figure.Figure, "savefig", keep)
    run = {"scenario": "hover", "controller": "a2cpid", "seed": 1, "step_log": str(step_log)}
    make_figures(tmp_path, [run])
    return drawn


def _attitude_axes(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> list[Any]:
    """The roll and pitch tracking axes of the attitude figure make_figures draws for one a2cpid run."""
    axes = _drawn(tmp_path, monkeypatch, _step_log(tmp_path / "s.csv"))["hover_attitude"]
    return [axes[0], axes[2]]


def test_a_flight_whose_attitude_never_moved_draws_the_altitude_tracking_instead(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    drawn = _drawn(tmp_path, monkeypatch, _step_log(tmp_path / "s.csv", moving=("z",)))
    assert "hover_attitude" not in drawn
    tracking, gains = drawn["hover_altitude"]
    assert tracking.get_ylabel() == "z [m]" and gains.get_ylabel() == "z K_d"
    assert {line.get_label() for line in tracking.get_lines()} >= {"z (measured)", "s_m", "reference"}


def test_the_attitude_figure_draws_the_measurement_on_top_of_the_estimate_and_its_band(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    for ax, axis in zip(_attitude_axes(tmp_path, monkeypatch), ("roll", "pitch"), strict=True):
        lines = {line.get_label(): line for line in ax.get_lines()}
        measured = next(line for label, line in lines.items() if label.startswith(axis))
        estimate = lines["s_m"]
        (band,) = ax.collections
        assert measured.get_linestyle() == "-"
        assert estimate.get_linestyle() != "-", "s_m is told apart from the measurement by its dashes"
        assert measured.get_zorder() > max(
            line.get_zorder() for line in lines.values() if line is not measured
        )
        assert measured.get_zorder() > band.get_zorder()
        assert band.get_alpha() is not None and band.get_alpha() < 0.5


def _tune_options(capsys: pytest.CaptureFixture[str]) -> set[str]:
    with pytest.raises(SystemExit):
        main(["experiment", "tune", "--help"])
    return set(re.findall(r"--[a-z][a-z-]+", capsys.readouterr().out)) - {"--help"}


def test_the_synopsis_of_experiment_tune_has_every_option_and_its_default(
    capsys: pytest.CaptureFixture[str],
) -> None:
    text = (ROOT / "docs" / "experiments.md").read_text()
    synopsis = text[text.index("a2cpid-mav experiment tune") : text.index("a2cpid-mav demo")]
    for option in sorted(_tune_options(capsys)):
        assert option in synopsis, f"{option} missing from the synopsis of `experiment tune`"
    assert "[--seed 0]" in synopsis and "[--out configs/tuned_pid.yaml]" in synopsis


@pytest.mark.parametrize("figures", [True, False])
def test_figures_of_an_earlier_experiment_are_removed(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, figures: bool
) -> None:
    monkeypatch.setattr(runner, "run_one", _fake_run)
    old = tmp_path / "figures" / "helix_attitude.png"
    old.parent.mkdir()
    old.write_bytes(b"an earlier experiment's figure")
    # pid alone draws no figure: figures/ must then hold none, as results.md lists none
    run_experiment(["square"], ["pid"], seeds=1, jobs=1, out_dir=tmp_path, figures=figures)
    assert list((tmp_path / "figures").glob("*.png")) == []
    assert ".png" not in (tmp_path / "results.md").read_text()


def test_the_help_of_experiment_run_names_both_transports(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit):
        main(["experiment", "run", "--help"])
    text = " ".join(capsys.readouterr().out.split())
    assert "over MAVLink on UDP." not in text
    assert "over MAVLink: on UDP" in text and "--transport memory in this process" in text


def test_hand_backs_show_on_the_progress_line_and_in_the_summary(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    def handed_back_on_seed_2(spec: RunSpec) -> dict[str, Any]:
        return {**_fake_run(spec), "handed_back": spec.seed == 2}

    monkeypatch.setattr(runner, "run_one", handed_back_on_seed_2)
    log = io.StringIO()
    run_experiment(["square"], ["pid"], seeds=3, jobs=1, out_dir=tmp_path, figures=False, log=log)
    lines = log.getvalue().splitlines()
    progress = [line for line in lines if line.startswith("[")]
    assert ["handed back" in line for line in progress] == [False, True, False]
    header = next(line for line in lines if line.startswith("scenario"))
    row = next(line for line in lines if line.startswith("square"))
    assert header.endswith("hand-backs") and row.split()[-1] == "1"


def test_without_figures_the_last_line_names_no_figures_directory(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    import io

    monkeypatch.setattr(runner, "run_one", _fake_run)
    log = io.StringIO()
    run_experiment(["square"], ["a2cpid"], seeds=1, jobs=1, out_dir=tmp_path, figures=False, log=log)
    assert log.getvalue().splitlines()[-1].endswith("results.json (no figures)")
    assert not (tmp_path / "figures").exists()
