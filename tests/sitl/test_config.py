"""Params table and file, airframe and scenario validation, and the CLI's error handling."""

from __future__ import annotations

import dataclasses
import json
import subprocess
import sys
from pathlib import Path

import pytest

from sitl.airframe import load_airframe
from sitl.cli import main
from sitl.errors import ConfigError, ParamFileError, SitlError
from sitl.params import ParamStore
from sitl.scenario import load_scenario, paper_mass_schedule

ROOT = Path(__file__).resolve().parents[2]


def test_param_store_ranges_types_and_read_only(tmp_path: Path) -> None:
    p = ParamStore(tmp_path / "e.params")
    assert p.set("ATC_RAT_RLL_P", 0.3).ok
    bad = p.set("ATC_RAT_RLL_P", 2.5)
    assert not bad.ok and bad.value == pytest.approx(0.3) and "outside" in bad.reason
    assert not p.set("ATC_RAT_RLL_P", float("nan")).ok
    assert not p.set("GUID_OPTIONS", 8.5).ok and p.set("GUID_OPTIONS", 8.0).ok
    assert not p.set("SIM_ACT_THR_N", 3.0).ok
    assert not p.set("NOPE", 1.0).ok
    p.force("SIM_GUST_RHO", 5.0)  # session override: not persisted
    p.save()
    q = ParamStore(tmp_path / "e.params")
    q.load()
    assert q["ATC_RAT_RLL_P"] == pytest.approx(0.3) and q["GUID_OPTIONS"] == 8.0
    assert q["SIM_GUST_RHO"] == 0.0


def test_a_param_file_behind_a_link_is_saved_to_its_target_and_a_read_only_one_is_kept(
    tmp_path: Path,
) -> None:
    real = tmp_path / "real.params"
    real.write_text("ATC_RAT_RLL_P 0.2\n")
    real.chmod(0o640)
    (tmp_path / "link.params").symlink_to("real.params")
    p = ParamStore(tmp_path / "link.params")
    p.load()
    assert p.set("ATC_RAT_RLL_P", 0.3).ok
    p.save()
    assert (tmp_path / "link.params").is_symlink(), "the link stays a link"
    assert "ATC_RAT_RLL_P 0.3" in real.read_text() and real.stat().st_mode & 0o777 == 0o640
    real.chmod(0o444)  # refused, also for root, whom the permission bits do not stop
    with pytest.raises(PermissionError, match="read-only"):
        p.save()
    assert "ATC_RAT_RLL_P 0.3" in real.read_text() and real.stat().st_mode & 0o777 == 0o444


@pytest.mark.parametrize(
    "text", ["ATC_RAT_RLL_P\n", "NOT_A_PARAM 1\n", "ATC_RAT_RLL_P abc\n", "ATC_RAT_RLL_P 99\n"]
)
def test_corrupt_param_file_is_a_clear_error(tmp_path: Path, text: str) -> None:
    f = tmp_path / "e.params"
    f.write_text("# header\n" + text)
    with pytest.raises(ParamFileError, match=r"e\.params:2"):
        ParamStore(f).load()


def test_airframes_load_with_units() -> None:
    paper = load_airframe("paper")
    assert paper.drag_coeff_n_m_s2 == 7.5e-7 and paper.mass_kg == 0.65
    luk = load_airframe("luukkonen")
    assert luk.thrust_coeff_n_s2 == 2.980e-6 and luk.jz_kg_m2 == 8.801e-3
    for path in sorted((ROOT / "configs" / "airframes").glob("*.yaml")):
        for line in path.read_text().splitlines():
            if ":" in line and not line.startswith("#") and not line.startswith("name"):
                assert "#" in line and "[" in line, f"{path.name}: no unit comment on {line!r}"


def test_paper_code_airframe_is_the_paper_one_with_the_drag_of_the_authors_code() -> None:
    paper, code = load_airframe("paper"), load_airframe("paper_code")
    assert code.drag_coeff_n_m_s2 == 7.5e-5
    assert dataclasses.replace(code, name=paper.name, drag_coeff_n_m_s2=paper.drag_coeff_n_m_s2) == paper
    assert code.full_yaw_n_m == pytest.approx(100.0 * paper.full_yaw_n_m)


def test_airframe_errors_name_file_and_key(tmp_path: Path) -> None:
    f = tmp_path / "af.yaml"
    f.write_text((ROOT / "configs/airframes/paper.yaml").read_text() + "wingspan_m: 3\n")
    with pytest.raises(ConfigError, match=r"af\.yaml: key 'wingspan_m': unknown key"):
        load_airframe(str(f))
    f.write_text(
        (ROOT / "configs/airframes/paper.yaml").read_text().replace("mass_kg: 0.65", "mass_kg: heavy")
    )
    with pytest.raises(ConfigError, match=r"key 'mass_kg': expected a number"):
        load_airframe(str(f))


def test_example_scenario_and_presets() -> None:
    sc = load_scenario(ROOT / "configs/scenarios/sitl_example.yaml")
    assert sc.seed == 7 and sc.gusts is not None and sc.gusts.k_yaw == 5.0
    assert sc.mass_schedule == paper_mass_schedule(100.0)
    assert [sc.mass_schedule.factor(t) for t in (0, 19.9, 20, 45, 70, 99)] == [1, 1, 2, 3, 2, 1]


@pytest.mark.parametrize(("body", "match"), [
    ("seed: -1\n", "key 'seed': expected an integer"),
    ("colour: red\n", "key 'colour': unknown key"),
    ("disturbances: {gusts: {preset: hurricane}}\n", "key 'disturbances.gusts.preset': expected one of"),
    ("disturbances: {gusts: {rho: -1}}\n", "key 'disturbances.gusts.rho'"),
    ("disturbances: {mass_schedule: [[0, 1], [0, 2]]}\n", "key 'disturbances.mass_schedule'"),
    ("disturbances: {mass_schedule: {steps: [[0, 2]], scale_inertia: 1}}\n", "mass_schedule.scale_inertia"),
    ("disturbances: {mass_schedule: {steps: [[0, 0]]}}\n", "key 'disturbances.mass_schedule.steps'"),
    ("disturbances: {mass_schedule: [[.nan, 3.0]]}\n", r"key 'disturbances.mass_schedule': .*finite"),
    ("disturbances: {mass_schedule: [[0, 1], [.nan, 3], [1, 2]]}\n", r"key 'disturbances.mass_schedule'"),
    ("disturbances: {mass_schedule: [[0, 1], [.inf, 3]]}\n", r"key 'disturbances.mass_schedule'"),
    ("disturbances: {mass_schedule: [[0, .nan]]}\n", r"key 'disturbances.mass_schedule'"),
    ("seed: 1\nseed: 2\n", r"s\.yaml: not valid YAML: key 'seed' given twice \(first on line 1\)"),
    ("disturbances: {gusts: {rho: 1, rho: 2}}\n", r"key 'rho' given twice"),
    ("disturbances: {mass_schedule: {step: [[0, 2]]}}\n", "key 'disturbances.mass_schedule.step': unknown"),
    ("disturbances: {sensor_noise: {attitude_deg: 1}}\n", "key 'disturbances.sensor_noise.attitude_deg'"),
    ("disturbances: {telemetry_latency_periods: 2.5}\n", "key 'disturbances.telemetry_latency_periods'"),
    ("- a\n- b\n", "expected a mapping"),
    ("seed: 1\n\x00\n", r"s\.yaml: not valid YAML \(line 2\): character #x0000 is not allowed$"),
    ("disturbances: {gusts: {rho: -1e1}}\n", r"key 'disturbances.gusts.rho'.*-10"),  # 1e1 is a number
])  # fmt: skip
def test_scenario_errors(tmp_path: Path, body: str, match: str) -> None:
    f = tmp_path / "s.yaml"
    f.write_text(body)
    with pytest.raises(ConfigError, match=match):
        load_scenario(f)


@pytest.mark.parametrize(("body", "match"), [
    ("seed: 1\n\ncolour: red\n", r"key 'colour': unknown key \(line 3\)$"),
    ("disturbances:\n  gusts:\n    preset: hurricane\n", r"key 'disturbances.gusts.preset': .* \(line 3\)$"),
    ("disturbances:\n  mass_schedule: [[0, 1], [5, -2]]\n", r"mass_schedule.: .* \(line 2\)$"),
    ("disturbances: &d {seed: 1}\nairframe: *d\n", r"key 'airframe': expected a string, .* \(line 2\)$"),
])  # fmt: skip
def test_a_scenario_error_names_the_line_of_its_key(tmp_path: Path, body: str, match: str) -> None:
    f = tmp_path / "s.yaml"
    f.write_text(body)
    with pytest.raises(ConfigError, match=match):
        load_scenario(f)


def test_a_scenario_that_is_not_utf8_is_a_clear_error(tmp_path: Path) -> None:
    f = tmp_path / "s.yaml"
    f.write_bytes(b"\xff\xfe")
    with pytest.raises(ConfigError, match=r"s\.yaml: not UTF-8 text \(byte 0"):
        load_scenario(f)


def test_a_merged_key_may_be_overridden(tmp_path: Path) -> None:
    f = tmp_path / "s.yaml"
    f.write_text("<<: {seed: 1}\nseed: 2\n")
    assert load_scenario(f).seed == 2


@pytest.mark.parametrize(
    "argv",
    [["--speedup", "inf"], ["--speedup", "0"], ["bench", "--seconds", "inf"], ["bench", "--seconds", "nan"]],
)
def test_cli_refuses_a_float_option_that_is_not_positive_and_finite(
    argv: list[str], capsys: pytest.CaptureFixture[str]
) -> None:
    with pytest.raises(SystemExit) as info:
        main(argv)
    assert info.value.code == 2 and "expected a positive finite number" in capsys.readouterr().err


def test_a_speedup_beyond_what_can_run_is_refused(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as info:
        main(["--speedup", "1e308"])  # it was an OverflowError traceback, exit 1
    assert info.value.code == 2 and "--speedup: at most 10000, got '1e308'" in capsys.readouterr().err


def test_mass_schedule_mapping_form_and_tune_mass_scales_inertia(tmp_path: Path) -> None:
    f = tmp_path / "s.yaml"
    f.write_text("disturbances: {mass_schedule: {steps: paper, scale_inertia: true}}\n")
    sc = load_scenario(f).mass_schedule
    assert sc.scale_inertia and sc.times_s == paper_mass_schedule(100.0).times_s
    assert not load_scenario(ROOT / "configs/scenarios/mass.yaml").mass_schedule.scale_inertia
    tune = load_scenario(ROOT / "configs/scenarios/tune_mass.yaml").mass_schedule
    assert tune.scale_inertia and tune.factor(0.0) == 2.0


def test_companion_sections_ignored(tmp_path: Path) -> None:
    f = tmp_path / "s.yaml"
    f.write_text("name: x\ndescription: y\nreference: {kind: square}\ncontroller: {kp: 1}\nseed: 3\n")
    assert load_scenario(f).seed == 3


def test_cli_bad_scenario_exits_2(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    f = tmp_path / "s.yaml"
    f.write_text("seed: 1\nbogus: 2\n")
    assert main(["--scenario", str(f), "--params", str(tmp_path / "p")]) == 2
    err = capsys.readouterr().err
    assert "s.yaml" in err and "bogus" in err and err.count("\n") == 1
    (tmp_path / "p").write_text("garbage line here\n")
    assert main(["--params", str(tmp_path / "p"), "--out", "udpout:127.0.0.1:9"]) == 2
    assert main(["--params", str(tmp_path / "q"), "--out", "tcp:1.2.3.4:5"]) == 2


def test_cli_help_and_bench_json() -> None:
    out = subprocess.run(
        [sys.executable, "-m", "sitl.cli", "--help"], capture_output=True, text=True, check=True, cwd=ROOT
    ).stdout
    for word in ("--lockstep", "--speedup", "--out", "--params", "GUID_OPTIONS", "SIM_ACT_YAW_NM", "bench"):
        assert word in out
    res = subprocess.run(
        [sys.executable, "-m", "sitl.cli", "bench", "--seconds", "1", "--json"],
        capture_output=True, text=True, check=True, cwd=ROOT,
    )  # fmt: skip
    data = json.loads(res.stdout)
    assert data["realtime_factor"] > 1.0 and data["physics_steps_per_s"] > 1000.0
    assert data["final_altitude_m"] > 0.5


def test_an_airframe_path_in_a_scenario_is_relative_to_the_scenario_file(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    frames = tmp_path / "scenarios" / "frames"
    frames.mkdir(parents=True)
    (frames / "mine.yaml").write_text((ROOT / "configs" / "airframes" / "paper.yaml").read_text())
    scenario = tmp_path / "scenarios" / "s.yaml"
    scenario.write_text("airframe: frames/mine.yaml\n")
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    monkeypatch.chdir(elsewhere)
    airframe = load_scenario(Path("..") / "scenarios" / "s.yaml").airframe
    assert Path(airframe) == (frames / "mine.yaml").resolve()  # absolute: it holds from a copy too
    assert load_airframe(airframe).mass_kg == load_airframe("paper").mass_kg
    assert load_scenario(scenario).airframe == airframe
    scenario.write_text("airframe: paper_code\n")  # a name stays a name
    assert load_scenario(scenario).airframe == "paper_code"


def test_the_lockstep_period_is_checked_against_the_physics_step_in_lockstep_only(tmp_path: Path) -> None:
    from sitl.cli import build_sitl, run_parser

    base = ["--out", "udpout:127.0.0.1:9", "--params", str(tmp_path / "p.params"), "--physics-hz", "50"]
    sitl = build_sitl(run_parser().parse_args(base))  # real time: the 10 ms period is not used
    sitl.t.close()
    with pytest.raises(SitlError, match=r"--lockstep-period-ms 10: .* \(20000 us at --physics-hz 50\)"):
        build_sitl(run_parser().parse_args([*base, "--lockstep"]))
