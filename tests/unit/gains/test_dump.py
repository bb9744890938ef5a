"""gains dump: the JSON shape from a real controller's saved state, the step-log average, the table."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest

from a2cpid_mav.cli import main
from a2cpid_mav.config import AXIS_NAMES, Config
from a2cpid_mav.control.controller import A2CPIDController
from a2cpid_mav.control.pid import PidErrors
from a2cpid_mav.daemon.steplog import step_log_columns
from a2cpid_mav.gains.gainsfile import load_gains_file
from a2cpid_mav.state_file import capture, save_state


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


def test_step_log_window_average(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    make_state(tmp_path / "s.a2s")
    columns = step_log_columns()
    log = tmp_path / "steps.csv"
    rows = []
    for k in range(30):  # t = 0..29 s; roll kp_d = t / 100, so the last 10 s (t >= 19) average 0.24
        row = {c: "" for c in columns} | {"t_s": str(float(k))}
        for axis in AXIS_NAMES:
            row |= {f"{axis}_kp_d": str(k / 100), f"{axis}_ki_d": "0", f"{axis}_kd_d": "0.01"}
        rows.append(",".join(row[c] for c in columns))
    log.write_text(
        "# a2cpid_mav step log; static gains: ...\n" + ",".join(columns) + "\n" + "\n".join(rows) + "\n"
    )
    data = _dump(capsys, "--state", str(tmp_path / "s.a2s"), "--log", str(log), "--window", "10")
    roll = data["roll"]
    assert roll["log_rows"] == 11
    assert roll["dynamic_mean"] == pytest.approx({"kp": 0.24, "ki": 0.0, "kd": 0.01})
    assert roll["effective"] == pytest.approx({"kp": 0.5 + 0.24, "ki": 0.0, "kd": 0.2 + 0.01})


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
    make_state(tmp_path / "s.a2s")
    columns = step_log_columns()
    log = tmp_path / "steps.csv"
    rows = []
    for k in range(10):  # roll ki_d alternates -0.02, +0.02 on a static Ki of 0: the PID flew 0, 0.02, ...
        row = {c: "" for c in columns} | {"t_s": str(float(k))}
        for axis in AXIS_NAMES:
            row |= {f"{axis}_kp_d": "0", f"{axis}_ki_d": str(0.02 if k % 2 else -0.02), f"{axis}_kd_d": "0"}
        rows.append(",".join(row[c] for c in columns))
    log.write_text("# a2cpid_mav step log\n" + ",".join(columns) + "\n" + "\n".join(rows) + "\n")
    roll = _dump(capsys, "--state", str(tmp_path / "s.a2s"), "--log", str(log), "--window", "100")["roll"]
    assert roll["dynamic_mean"] == pytest.approx({"kp": 0.0, "ki": 0.0, "kd": 0.0})
    assert roll["effective"] == pytest.approx({"kp": 0.5, "ki": 0.01, "kd": 0.2})


def test_dump_output_is_a_gains_file(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    make_state(tmp_path / "s.a2s", mode="rates")
    assert main(["gains", "dump", "--state", str(tmp_path / "s.a2s"), "--format", "yaml"]) == 0
    (tmp_path / "g.yaml").write_text(capsys.readouterr().out)
    gain_set = load_gains_file(tmp_path / "g.yaml")
    assert gain_set.mode == "rates" and set(gain_set.gains) == set(AXIS_NAMES)


def test_table_and_state_errors(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    make_state(tmp_path / "s.a2s")
    assert main(["gains", "dump", "--state", str(tmp_path / "s.a2s")]) == 0
    out = capsys.readouterr().out
    assert "torque mode, 40 learning steps" in out and "yaw" in out
    (tmp_path / "bad.a2s").write_bytes(b"junk")
    assert main(["gains", "dump", "--state", str(tmp_path / "bad.a2s")]) == 3
    assert "bad magic" in capsys.readouterr().err
