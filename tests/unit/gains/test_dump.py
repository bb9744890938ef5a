"""gains dump: the JSON shape from a real controller's saved state, the step-log average, the table."""

from __future__ import annotations

import dataclasses
import json
import math
import re
from pathlib import Path

import numpy as np
import pytest

from a2cpid_mav.cli import main
from a2cpid_mav.config import AXIS_NAMES, Config
from a2cpid_mav.control.controller import A2CPIDController
from a2cpid_mav.control.pid import PidErrors
from a2cpid_mav.daemon.steplog import StepLog, step_log_columns
from a2cpid_mav.gains.conversion import Gains
from a2cpid_mav.gains.gainsfile import load_gains_file
from a2cpid_mav.gains.report import AxisReport, GainsReport, build_report, report_table
from a2cpid_mav.state_file import capture, load_state, save_state


def make_state(path: Path, mode: str = "torque", steps: int = 40) -> A2CPIDController:
    base = Config()
    config = dataclasses.replace(base, control=dataclasses.replace(base.control, mode=mode)).for_mode()
    controller = A2CPIDController(config)
    y = np.zeros(4)
    for _ in range(steps):
        step = controller.step(np.array([0.1, -0.05, 0.1, 1.0]), y, 0.01, np.zeros(4))
        y = 0.9 * y + 0.02 * step.command
    save_state(path, capture(controller))
    return controller


def write_log(path: Path, static_gains: np.ndarray, increments: list[dict[str, str]]) -> Path:
    """A step log with the header the daemon writes for ``static_gains`` (axes, 3) and one row per
    entry of ``increments`` at t = 0, 1, 2 ... s, each giving the same ``{kp_d, ki_d, kd_d}`` to all axes."""
    StepLog(path, static_gains).close()
    columns = step_log_columns()
    rows = []
    for k, gains in enumerate(increments):
        row = {c: "" for c in columns} | {"t_s": str(float(k))}
        for axis in AXIS_NAMES:
            row |= {f"{axis}_{name}": value for name, value in gains.items()}
        rows.append(",".join(row[c] for c in columns) + "\n")
    with path.open("a", encoding="utf-8") as f:
        f.writelines(rows)
    return path


def _dump(capsys: pytest.CaptureFixture[str], *args: str) -> dict[str, dict[str, object]]:
    assert main(["gains", "dump", *args, "--format", "json"]) == 0
    data: dict[str, dict[str, object]] = json.loads(capsys.readouterr().out)
    return data


def test_json_shape_and_values(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    controller = make_state(tmp_path / "s.a2s")
    data = _dump(capsys, "--state", str(tmp_path / "s.a2s"))
    assert list(data) == list(AXIS_NAMES)
    for i, axis in enumerate(AXIS_NAMES):
        entry = data[axis]
        for key in ("static", "dynamic", "effective"):
            assert set(entry[key]) == {"kp", "ki", "kd"}  # type: ignore[arg-type]
        static = controller.config.axes.in_order()[i].static
        assert entry["static"] == {"kp": static.kp, "ki": static.ki, "kd": static.kd}
        dyn = controller.last_dynamic_gains[i]
        assert entry["dynamic"] == pytest.approx(dict(zip(("kp", "ki", "kd"), dyn, strict=True)))
        eff = entry["effective"]
        assert eff == pytest.approx(  # as the daemon's PID applies them: cut at zero
            {k: max(static.as_tuple()[j] + dyn[j], 0.0) for j, k in enumerate(("kp", "ki", "kd"))}
        )
        assert entry["steps"] == 40 and entry["mode"] == "torque" and entry["dynamic_mean"] is None
        assert entry["sigma"] == pytest.approx(float(controller.last_sigma[i]))
        assert set(entry["health"]) == {"skipped_updates", "zeroed_gains", "rejected_inputs", "adam_steps"}  # type: ignore[arg-type]
    assert data["roll"]["full_scale"] == pytest.approx(3.188)


def _strict_json(text: str) -> object:
    """JSON as other tools read it: NaN and Infinity are not JSON (json.loads would take them)."""
    return json.loads(text, parse_constant=lambda c: pytest.fail(f"{c} in the JSON output"))


def test_an_identifier_that_has_not_learned_yet_dumps_a_null_sigma(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    make_state(tmp_path / "s.a2s", steps=1)  # one step: the identifier's spread is still NaN
    assert main(["gains", "dump", "--state", str(tmp_path / "s.a2s"), "--format", "json"]) == 0
    data = _strict_json(capsys.readouterr().out)
    assert [entry["sigma"] for entry in data.values()] == [None] * 4  # type: ignore[attr-defined]
    assert main(["gains", "dump", "--state", str(tmp_path / "s.a2s"), "--format", "yaml"]) == 0
    assert "sigma: null" in capsys.readouterr().out


@pytest.mark.parametrize(
    ("log", "what"),
    [
        ("nothere.csv", "nothere.csv: cannot read step log: No such file or directory"),
        ("s.a2s", "not a step log"),
    ],
)
def test_a_log_that_is_missing_or_binary_is_one_clear_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], log: str, what: str
) -> None:
    make_state(tmp_path / "s.a2s")  # the state file itself given as --log: binary
    assert main(["gains", "dump", "--state", str(tmp_path / "s.a2s"), "--log", str(tmp_path / log)]) == 2
    err = capsys.readouterr().err
    assert what in err and "Errno" not in err and "codec" not in err


def test_a_saved_static_gain_that_is_not_finite_is_a_state_error(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    # Before: --format json was a ValueError traceback on it (allow_nan=False), and the table showed inf.
    make_state(tmp_path / "s.a2s")
    state = load_state(tmp_path / "s.a2s")
    config = {**state.config, "axes": {**state.config["axes"]}}
    config["axes"]["roll"] = {**config["axes"]["roll"], "static": {"kp": math.inf, "ki": 0.0, "kd": 0.0}}
    save_state(tmp_path / "s.a2s", dataclasses.replace(state, config=config))
    assert main(["gains", "dump", "--state", str(tmp_path / "s.a2s"), "--format", "json"]) == 3
    assert "the saved config's static gains roll.kp are not finite" in capsys.readouterr().err


def test_step_log_window_average(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    controller = make_state(tmp_path / "s.a2s")
    # t = 0..29 s; roll kp_d = t / 100, so the last 10 s (t >= 19) average 0.24
    increments = [{"kp_d": str(k / 100), "ki_d": "0", "kd_d": "0.01"} for k in range(30)]
    log = write_log(tmp_path / "steps.csv", controller.static_gains, increments)
    data = _dump(capsys, "--state", str(tmp_path / "s.a2s"), "--log", str(log), "--window", "10")
    roll = data["roll"]
    assert roll["log_rows"] == 11
    assert roll["dynamic_mean"] == pytest.approx({"kp": 0.24, "ki": 0.0, "kd": 0.01})
    assert roll["effective"] == pytest.approx({"kp": 0.5 + 0.24, "ki": 0.0, "kd": 0.2 + 0.01})
    assert roll["window_s"] == 10.0
    # A window longer than the log averages all of it, and says over how long (it said 1000 s).
    data = _dump(capsys, "--state", str(tmp_path / "s.a2s"), "--log", str(log), "--window", "1000")
    assert data["roll"]["log_rows"] == 30 and data["roll"]["window_s"] == 29.0
    assert (
        main(["gains", "dump", "--state", str(tmp_path / "s.a2s"), "--log", str(log), "--window", "1000"])
        == 0
    )
    assert "dynamic mean over the last 29 s (30 rows)" in capsys.readouterr().out


def test_a_negative_increment_on_a_zero_static_gain_is_cut_at_zero_as_the_pid_does(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    controller = make_state(tmp_path / "s.a2s")
    controller.last_dynamic_gains[0, 1] = -0.004  # roll Ki: static 0, a legitimate increment within +-0.1
    save_state(tmp_path / "s.a2s", capture(controller))
    roll = _dump(capsys, "--state", str(tmp_path / "s.a2s"))["roll"]
    assert roll["dynamic"]["ki"] == pytest.approx(-0.004)  # type: ignore[index]
    # What the daemon's PID multiplies each error by: a unit error on one term at a time gives the gain.
    for j, k in enumerate(("kp", "ki", "kd")):
        unit = np.zeros((4, 3))
        unit[0, j] = 0.01
        command = controller.pid.output(PidErrors(unit), controller.last_dynamic_gains).command
        assert roll["effective"][k] == pytest.approx(command[0] / 0.01)  # type: ignore[index]
    assert roll["effective"]["ki"] == 0.0  # type: ignore[index]  # max(0 - 0.004, 0), not -0.004


def test_the_window_average_is_of_the_gains_each_step_flew(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    controller = make_state(tmp_path / "s.a2s")
    # roll ki_d alternates -0.02, +0.02 on a static Ki of 0: the PID flew 0, 0.02, ...
    increments = [{"kp_d": "0", "ki_d": str(0.02 if k % 2 else -0.02), "kd_d": "0"} for k in range(10)]
    log = write_log(tmp_path / "steps.csv", controller.static_gains, increments)
    roll = _dump(capsys, "--state", str(tmp_path / "s.a2s"), "--log", str(log), "--window", "100")["roll"]
    assert roll["dynamic_mean"] == pytest.approx({"kp": 0.0, "ki": 0.0, "kd": 0.0})
    assert roll["effective"] == pytest.approx({"kp": 0.5, "ki": 0.01, "kd": 0.2})


def test_dump_output_is_a_gains_file(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    make_state(tmp_path / "s.a2s", mode="rates")
    assert main(["gains", "dump", "--state", str(tmp_path / "s.a2s"), "--format", "yaml"]) == 0
    (tmp_path / "g.yaml").write_text(capsys.readouterr().out)
    gain_set = load_gains_file(tmp_path / "g.yaml")
    assert gain_set.mode == "rates" and set(gain_set.gains) == set(AXIS_NAMES)


def test_the_static_gains_reach_the_push_review_from_a_state_and_from_its_dump(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    controller = make_state(tmp_path / "s.a2s", mode="rates")
    axes = zip(AXIS_NAMES, controller.config.axes.in_order(), strict=True)
    static = {name: Gains(*axis.static.as_tuple()) for name, axis in axes}
    assert main(["gains", "dump", "--state", str(tmp_path / "s.a2s"), "--format", "json"]) == 0
    (tmp_path / "g.json").write_text(capsys.readouterr().out)
    assert load_gains_file(tmp_path / "g.json").static == static
    assert build_report(load_state(tmp_path / "s.a2s"), source="s").gain_set().static == static


def test_table_and_state_errors(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    make_state(tmp_path / "s.a2s")
    assert main(["gains", "dump", "--state", str(tmp_path / "s.a2s")]) == 0
    out = capsys.readouterr().out
    assert "torque mode, 40 control steps flown" in out and "yaw" in out
    (tmp_path / "bad.a2s").write_bytes(b"junk")
    assert main(["gains", "dump", "--state", str(tmp_path / "bad.a2s")]) == 3
    assert "bad magic" in capsys.readouterr().err


def _extreme_report() -> GainsReport:
    health = {"skipped_updates": 0, "zeroed_gains": 12345, "rejected_inputs": 0, "adam_steps": 7}
    extremes = [
        AxisReport("roll", Gains(0.5, 0.0, 0.2), Gains(-0.0001123, -7.496e-07, 1.23456e12), None,
                   Gains(0.4999, 0.0, 1.23456e12), 0.086, health),
        AxisReport("pitch", Gains(1e-300, 2.0, 3.0), Gains(math.nan, math.inf, -math.inf),
                   Gains(-1.2345e-100, 0.0, 5.0), Gains(math.nan, math.inf, 0.0), 1.5e-9, health),
        AxisReport("yaw", Gains(3.0, 0.0, 0.3), Gains(0.0, 0.0, 0.0), Gains(1.0, 2.0, 3.0),
                   Gains(3.0, 0.0, 0.3), math.nan, health),
    ]  # fmt: skip
    return GainsReport("rates", 40, 10.0, 11, tuple(extremes), {}, "s.a2s")  # units of one word


def _right_edges(line: str) -> list[int]:
    """Where each blank-separated word of ``line`` ends."""
    return [m.end() for m in re.finditer(r"\S+", line)]


def test_the_table_lines_up_for_any_value() -> None:
    # Large, tiny, negative, NaN and infinite values: each column ends where its header does.
    _title, groups, header, *rows = report_table(_extreme_report()).splitlines()
    separators = {tuple(m.start() for m in re.finditer(r"\|", line)) for line in (groups, header, *rows)}
    assert len(separators) == 1, "the column groups do not line up"
    before_health = header.index("health")
    for row in rows:  # after axis and unit: every value and sigma ends where its header does
        assert _right_edges(row[:before_health])[2:] == _right_edges(header[:before_health])[2:], row
    for text in ("-0.0001123", "-7.496e-07", "1.235e+12", "nan", "-inf", "-1.234e-100", "1.5e-09"):
        assert text in "\n".join(rows)
    for title in ("static", "dynamic (current)", "dynamic (mean)", "effective"):
        assert title in groups


def test_a_step_log_of_other_static_gains_or_without_its_header_is_refused(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    controller = make_state(tmp_path / "s.a2s")
    state = str(tmp_path / "s.a2s")
    other = controller.static_gains.copy()
    other[1, 2] = 0.25  # pitch kd of another config (the state's is 0.2)
    log = write_log(tmp_path / "other.csv", other, [{"kp_d": "0", "ki_d": "0", "kd_d": "0"}])
    for command in (
        ["gains", "dump"],
        ["gains", "push", "--connect", "udpin:127.0.0.1:1", "--profile", "px4"],
    ):
        assert main([*command, "--state", state, "--log", str(log)]) == 2
        err = capsys.readouterr().err
        assert f"--log {log}" in err and f"--state {state}" in err
        assert "pitch kd=0.25 differs from the state's pitch kd=0.2" in err
    log.write_text(log.read_text().split("\n", 1)[1])  # the header comment cut off
    assert main(["gains", "dump", "--state", state, "--log", str(log)]) == 2
    assert f"{log}: its first line is not a step log's header" in capsys.readouterr().err
