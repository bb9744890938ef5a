"""An experiment session checks everything before the first run: scenario names unique (runs and
results are kept by name), controllers, the duration; and the copies made for --duration are distinct."""

from __future__ import annotations

import io
import json
import math
from pathlib import Path
from typing import Any

import pytest

from a2cpid_mav.errors import ConfigError
from a2cpid_mav.experiments import runner, session
from a2cpid_mav.experiments.runner import RunSpec
from a2cpid_mav.experiments.scenario import SCENARIO_DIR, load_scenario, resolve_scenario
from a2cpid_mav.experiments.session import run_experiment

GUSTS = SCENARIO_DIR / "gusts.yaml"


def _must_not_fly(spec: RunSpec) -> dict[str, Any]:
    raise AssertionError(f"flew {spec}")


def _fake_run(spec: RunSpec) -> dict[str, Any]:
    """A result with the scenario's name and duration as the run would read them from its file."""
    scenario = load_scenario(spec.scenario_path)
    return {
        "scenario": scenario.name,
        "controller": spec.controller,
        "seed": spec.seed,
        "rmse_deg": {"roll": 1.0, "pitch": 1.0, "yaw": 1.0},
        "rmse_z_m": 0.0,
        "rmse_xy_m": 0.0,
        "sim_s": scenario.duration_s,
        "wall_s": 0.1,
        "handed_back": False,
        "scenario_file": str(spec.scenario_path),
    }


def _user_gusts(tmp_path: Path, name: str) -> Path:
    """A user's scenario with the bundled one's base name, its own ``name:`` and no gusts."""
    text = GUSTS.read_text().replace("name: gusts", f"name: {name}")
    path = tmp_path / "mine" / "gusts.yaml"
    path.parent.mkdir()
    path.write_text(text.replace("preset: authors_code", "preset: none"))
    return path


@pytest.mark.parametrize("duration", [None, 3.0])
def test_two_files_of_one_name_are_refused_naming_both(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, duration: float | None
) -> None:
    monkeypatch.setattr(runner, "run_one", _must_not_fly)
    mine = _user_gusts(tmp_path, "gusts")
    with pytest.raises(ConfigError) as info:
        run_experiment(
            ["gusts", str(mine)], ["pid"], seeds=1, jobs=1, out_dir=tmp_path / "out", duration_s=duration
        )
    message = str(info.value)
    assert str(GUSTS) in message and str(mine) in message and "both scenarios are named 'gusts'" in message


def test_one_file_given_twice_is_refused(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(runner, "run_one", _must_not_fly)
    with pytest.raises(ConfigError, match="scenario given twice"):
        run_experiment(["gusts", str(GUSTS)], ["pid"], seeds=1, jobs=1, out_dir=tmp_path)


def test_files_of_one_base_name_get_their_own_copy_with_duration(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setattr(runner, "run_one", _fake_run)
    mine = _user_gusts(tmp_path, "calm")
    out = tmp_path / "out"
    results = run_experiment(
        ["gusts", str(mine)], ["pid"], seeds=1, jobs=1, out_dir=out, duration_s=3.0, figures=False
    )
    assert [r["scenario"] for r in results] == ["gusts", "calm"]
    copies = [Path(r["scenario_file"]) for r in results]
    assert [c.name for c in copies] == ["gusts.yaml", "calm.yaml"] and all(
        c.is_relative_to(out) for c in copies
    )
    assert "preset: authors_code" in copies[0].read_text() and "preset: none" in copies[1].read_text()
    assert all(r["sim_s"] == 3.0 for r in results)
    assert [r["seeds"] for r in _summary(out)] == [1, 1]


def test_a_copy_keeps_a_name_that_came_from_the_file_name(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setattr(runner, "run_one", _fake_run)
    unnamed = tmp_path / "windy.yaml"
    unnamed.write_text("reference: {kind: hover}\nduration_s: 5.0\n")
    results = run_experiment([str(unnamed)], ["pid"], seeds=1, jobs=1, out_dir=tmp_path / "o", duration_s=1.0)
    assert results[0]["scenario"] == "windy"


def _summary(out: Path) -> list[dict[str, Any]]:
    from a2cpid_mav.experiments.report import summarise

    return summarise(json.loads((out / "results.json").read_text()))


@pytest.mark.parametrize("duration", [math.nan, math.inf, 0.0, -1.0, 0.05, 2e6])
def test_a_duration_that_no_scenario_could_have_names_the_option(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, duration: float
) -> None:
    monkeypatch.setattr(runner, "run_one", _must_not_fly)
    with pytest.raises(ConfigError, match=r"^--duration .*: expected a finite number of seconds >= 0\.1"):
        run_experiment(["gusts"], ["pid"], seeds=1, jobs=1, out_dir=tmp_path, duration_s=duration)


@pytest.mark.parametrize(
    ("controllers", "expected"),
    [([], "--controller: no controller given"), (["pid", "pid"], "pid given twice")],
)
def test_no_controller_or_one_twice_is_refused(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, controllers: list[str], expected: str
) -> None:
    monkeypatch.setattr(runner, "run_one", _must_not_fly)
    with pytest.raises(ConfigError, match=expected):
        run_experiment(["gusts"], controllers, seeds=1, jobs=1, out_dir=tmp_path)


def test_a_scenario_error_of_the_sitl_names_the_file_once(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setattr(runner, "run_one", _must_not_fly)
    bad = tmp_path / "bad.yaml"
    bad.write_text("reference: {kind: hover}\ndisturbances:\n  gusts: {preset: bogus}\n")
    with pytest.raises(ConfigError) as info:
        run_experiment([str(bad)], ["pid"], seeds=1, jobs=1, out_dir=tmp_path / "out")
    assert str(info.value).count(str(bad)) == 1 and "disturbances.gusts.preset" in str(info.value)


def test_a_scenario_error_names_the_line_of_its_key(tmp_path: Path) -> None:
    path = tmp_path / "s.yaml"
    path.write_text("reference: {kind: hover}\nseed: -1\n")
    with pytest.raises(ConfigError, match=r"seed: expected a non-negative integer, got -1 \(line 2\)$"):
        load_scenario(path)
    path.write_text("reference: {kind: hover}\n\nwind: 3\n")
    with pytest.raises(ConfigError, match=r"wind: unknown key .*\(line 3\)$"):
        load_scenario(path)
    path.write_text("reference: {kind: hover}\ncontroller:\n  axes:\n    roll:\n      static: {kp: -3}\n")
    with pytest.raises(ConfigError, match=rf"^{path} \(controller\): axes.roll.static.kp: .* \(line 5\)$"):
        load_scenario(path)


def test_a_scenario_copied_next_to_its_runs_is_plain_yaml(tmp_path: Path) -> None:
    """Loaded mappings know their lines; written back out they are the plain mappings they are."""
    import yaml

    from a2cpid_mav.config.schema import load_yaml_mapping

    data = load_yaml_mapping(SCENARIO_DIR / "gusts.yaml")
    text = yaml.safe_dump(data, sort_keys=False)
    assert yaml.safe_load(text) == data and "!!python" not in text


@pytest.mark.parametrize(
    ("line", "key"),
    [
        ("metrics_from_s: .nan", "metrics_from_s"),
        ("metrics_from_s: .inf", "metrics_from_s"),
        ("duration_s: .nan", "duration_s"),
        ("duration_s: .inf", "duration_s"),
    ],
)
def test_a_non_finite_number_in_a_scenario_is_refused_naming_file_and_key(
    tmp_path: Path, line: str, key: str
) -> None:
    path = tmp_path / "s.yaml"
    path.write_text(f"reference: {{kind: hover}}\n{line}\n")
    with pytest.raises(ConfigError, match=rf"^{path}: {key}: expected a finite number"):
        load_scenario(path)


@pytest.mark.parametrize(
    "value", ["../../escaped", "a/b", "[x, y]", "null", '""', "'.hidden'", "7", "'two words'"]
)
def test_a_name_that_is_not_a_plain_file_name_is_refused(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, value: str
) -> None:
    monkeypatch.setattr(runner, "run_one", _must_not_fly)
    path = tmp_path / "s.yaml"
    path.write_text(f"name: {value}\nreference: {{kind: hover}}\n")
    with pytest.raises(ConfigError, match=rf"^{path}: name: expected letters, digits"):
        run_experiment([str(path)], ["pid"], seeds=1, jobs=1, out_dir=tmp_path / "out")
    assert not (tmp_path / "out").exists()


def test_a_name_of_letters_digits_dashes_underscores_and_dots_is_taken(tmp_path: Path) -> None:
    path = tmp_path / "s.yaml"
    path.write_text("name: Gusts_2-v1.5\nreference: {kind: hover}\n")
    assert load_scenario(path).name == "Gusts_2-v1.5"


def test_a_scenario_without_step_log_is_refused_before_any_run(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setattr(runner, "run_one", _must_not_fly)
    path = tmp_path / "s.yaml"
    path.write_text("reference: {kind: hover}\ncontroller: {logging: {step_log: false}}\n")
    with pytest.raises(ConfigError, match=rf"^{path}: controller\.logging\.step_log: must stay true"):
        run_experiment([str(path)], ["pid"], seeds=1, jobs=1, out_dir=tmp_path / "out")


@pytest.mark.parametrize("text", ["", "# nothing but a comment\n", "{}\n"])
def test_an_empty_scenario_file_is_refused(tmp_path: Path, text: str) -> None:
    path = tmp_path / "s.yaml"
    path.write_text(text)
    with pytest.raises(ConfigError, match=rf"^{path}: empty scenario file$"):
        load_scenario(path)


def _airframe_of_run(spec: RunSpec) -> dict[str, Any]:
    """A result recording the airframe the SITL of the run would load."""
    from sitl.airframe import load_airframe
    from sitl.scenario import load_scenario as load_sitl_scenario

    airframe = load_sitl_scenario(spec.scenario_path).airframe
    return {**_fake_run(spec), "airframe": airframe, "mass_kg": load_airframe(airframe).mass_kg}


@pytest.mark.parametrize("duration", [None, 2.0])
def test_an_airframe_path_is_relative_to_the_scenario_file_also_in_the_copy(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, duration: float | None
) -> None:
    monkeypatch.setattr(runner, "run_one", _airframe_of_run)
    mine = tmp_path / "mine"
    (mine / "frames").mkdir(parents=True)
    frame = mine / "frames" / "heavy.yaml"
    frame.write_text((SCENARIO_DIR.parent / "airframes" / "paper.yaml").read_text().replace("0.65", "0.9"))
    (mine / "s.yaml").write_text("reference: {kind: hover}\nairframe: frames/heavy.yaml\n")
    monkeypatch.chdir(tmp_path)  # neither the scenario's directory nor the output's
    (result,) = run_experiment(
        ["mine/s.yaml"], ["pid"], seeds=1, jobs=1, out_dir=Path("out"), duration_s=duration, figures=False
    )
    assert Path(result["airframe"]) == frame.resolve() and result["mass_kg"] == 0.9


def test_a_duration_within_the_take_off_warns_once_per_scenario(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setattr(runner, "run_one", _fake_run)
    log = io.StringIO()
    run_experiment(
        ["gusts", "square"], ["pid", "a2cpid"], seeds=2, jobs=1, out_dir=tmp_path, duration_s=2.0,
        figures=False, log=log,
    )  # fmt: skip
    warnings = [line for line in log.getvalue().splitlines() if line.startswith("warning:")]
    assert len(warnings) == 2 and "gusts" in warnings[0] and "square" in warnings[1]
    assert "--duration 2 s" in warnings[0] and "the metrics cover every step" in warnings[0]
    log = io.StringIO()
    run_experiment(["gusts"], ["pid"], seeds=1, jobs=1, out_dir=tmp_path, duration_s=30.0, log=log)
    assert "warning" not in log.getvalue()


def test_an_interrupt_while_the_figures_are_drawn_leaves_this_experiments_table(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    # --out held an older experiment: its results.md must not be left beside this one's results.json.
    monkeypatch.setattr(runner, "run_one", _fake_run)
    out = tmp_path / "out"
    (out / "figures").mkdir(parents=True)
    (out / "figures" / "helix_xy.png").write_bytes(b"an older experiment's figure")
    (out / "results.md").write_text("# Results\n\nthe older experiment's table (helix)\n")

    def interrupted(*_: object) -> list[Path]:
        raise KeyboardInterrupt

    monkeypatch.setattr(session, "make_figures", interrupted)
    log = io.StringIO()
    with pytest.raises(KeyboardInterrupt):
        run_experiment(["gusts"], ["pid"], seeds=1, jobs=1, out_dir=out, duration_s=1.0, log=log)
    md = (out / "results.md").read_text()
    assert "**The experiment was interrupted** while its figures were drawn: every run flew" in md
    assert "| gusts | pid |" in md and "helix" not in md
    assert list((out / "figures").glob("*.png")) == []
    assert json.loads((out / "results.json").read_text())[0]["scenario"] == "gusts"
    assert "interrupted while drawing the figures" in log.getvalue()


def test_a_bundled_name_is_the_bundled_scenario_whatever_the_current_directory_holds(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    # An earlier `--out gusts` left a directory of that name here; an empty file is named helix.
    monkeypatch.chdir(tmp_path)
    (tmp_path / "gusts").mkdir()
    (tmp_path / "helix").write_text("")
    assert resolve_scenario("gusts") == GUSTS
    assert resolve_scenario("helix") == SCENARIO_DIR / "helix.yaml"
    assert resolve_scenario("./helix") == Path("./helix"), "a file of that name, asked for as one"
