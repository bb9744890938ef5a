"""``a2cpid-mav plot``: the figure and the table of one flight, from a step log the daemon's writer made."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from a2cpid_mav.cli import main
from a2cpid_mav.config import Config
from a2cpid_mav.control.controller import A2CPIDController
from a2cpid_mav.daemon.steplog import StepLog

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
REFERENCE = np.array([0.1, -0.05, 0.0, 1.0])  # rad, rad, rad, m


def _fly(path: Path, steps: int = 200) -> tuple[np.ndarray, np.ndarray]:
    """A short closed loop on a toy plant, logged by the daemon's StepLog; the errors flown (steps, 4)
    and the last dynamic gains (4, 3)."""
    controller = A2CPIDController(Config())
    log = StepLog(path, controller.static_gains)
    y, rate = np.zeros(4), np.zeros(4)
    errors = []
    for k in range(steps):
        step = controller.step(REFERENCE, y, 0.01, rate)
        learned = controller.learn_pending()
        log.write(k * 0.01, (0.0, 0.0), (0.0, 0.0), 0.5, REFERENCE, y, step, learned)
        errors.append(REFERENCE - y)
        rate = 0.95 * rate + 0.05 * step.command
        y = y + 0.01 * rate
    log.close()
    return np.array(errors), step.dynamic_gains


def test_the_table_measures_the_flight_and_the_figure_is_a_png(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    errors, last_gains = _fly(tmp_path / "steps.csv")
    assert main(["plot", str(tmp_path / "steps.csv"), "--from", "1.0"]) == 0
    out = capsys.readouterr().out
    figure = tmp_path / "steps.png"
    assert f"wrote {figure}" in out
    assert figure.read_bytes()[:8] == PNG_MAGIC and figure.stat().st_size > 20_000
    assert "1.99 s flown, 200 control steps (199 with learning)" in out
    kept = errors[100:]  # t >= 1.0 s
    rows = {line.split()[0]: line.split() for line in out.splitlines()[3:7]}
    roll_rmse = math.degrees(float(np.sqrt(np.mean(kept[:, 0] ** 2))))
    assert float(rows["roll"][1]) == pytest.approx(roll_rmse, abs=5e-4)
    assert float(rows["z"][1]) == pytest.approx(float(np.sqrt(np.mean(kept[:, 3] ** 2))), abs=5e-4)
    assert float(rows["z"][3]) == pytest.approx(float(np.abs(kept[:, 3]).max()), abs=5e-4)
    assert [float(g.rstrip(",")) for g in rows["pitch"][5:8]] == pytest.approx(last_gains[1], abs=5e-5)


def test_a_log_cut_short_by_a_crash_still_plots(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    _fly(tmp_path / "steps.csv", steps=50)
    text = (tmp_path / "steps.csv").read_text()
    (tmp_path / "steps.csv").write_text(text[: len(text) - 40])  # the last row torn mid-number
    assert main(["plot", str(tmp_path / "steps.csv"), "--out", str(tmp_path / "crash.png")]) == 0
    assert "49 control steps" in capsys.readouterr().out
    assert (tmp_path / "crash.png").read_bytes()[:8] == PNG_MAGIC


@pytest.mark.parametrize(
    ("content", "what"),
    [
        (None, "cannot read step log: No such file or directory"),
        ("link:\n  connect: udpin:127.0.0.1:1\n", "line 1: not a step log header"),
        ("t_s,roll\n0.0,0.1\n", "not a step log of a2cpid-mav run (no column 'x_m')"),
        (b"\xff\xfe\x00garbage", "not a step log (binary data at byte 0; a step log is the CSV steps-*.csv"),
    ],
)
def test_what_is_no_step_log_is_refused_naming_the_file(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], content: str | bytes | None, what: str
) -> None:
    path = tmp_path / "flight.csv"
    if isinstance(content, bytes):
        path.write_bytes(content)
    elif content is not None:
        path.write_text(content)
    assert main(["plot", str(path)]) == 2
    err = capsys.readouterr().err
    assert str(path) in err and what in err
    assert not (tmp_path / "flight.png").exists()


def test_a_run_stopped_before_its_first_step_has_nothing_to_plot(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    StepLog(tmp_path / "steps.csv", A2CPIDController(Config()).static_gains).close()
    assert main(["plot", str(tmp_path / "steps.csv")]) == 2
    assert "step log has no rows" in capsys.readouterr().err


def test_an_unwritable_figure_is_an_error_naming_the_option(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    _fly(tmp_path / "steps.csv", steps=20)
    target = tmp_path / "no-such-dir" / "f.png"
    assert main(["plot", str(tmp_path / "steps.csv"), "--out", str(target)]) == 2
    assert f"--out {target}: cannot write the figure" in capsys.readouterr().err


@pytest.mark.parametrize("bad", ["-1", "nan", "inf", "soon"])
def test_a_start_that_is_no_time_after_the_first_step_is_a_bad_command_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], bad: str
) -> None:
    with pytest.raises(SystemExit) as stop:
        main(["plot", str(tmp_path / "steps.csv"), "--from", bad])
    assert stop.value.code == 2
    assert "--from" in capsys.readouterr().err


@pytest.mark.parametrize("name", ["flight.csv", "flight", "steps.csv"])
def test_a_figure_name_without_an_image_format_or_the_log_itself_is_refused(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], name: str
) -> None:
    _fly(tmp_path / "steps.csv", steps=20)
    before = (tmp_path / "steps.csv").read_bytes()
    assert main(["plot", str(tmp_path / "steps.csv"), "--out", str(tmp_path / name)]) == 2
    assert f"--out {tmp_path / name}: " in capsys.readouterr().err
    assert (tmp_path / "steps.csv").read_bytes() == before


def test_a_start_past_the_end_of_the_flight_is_said_and_everything_measured(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    _fly(tmp_path / "steps.csv", steps=100)
    assert main(["plot", str(tmp_path / "steps.csv"), "--from", "50"]) == 0
    assert "--from 50 s is past the end of the flight: measured over all of it" in capsys.readouterr().out


def test_a_row_without_its_time_is_named_not_called_no_rows(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    _fly(tmp_path / "steps.csv", steps=50)
    lines = (tmp_path / "steps.csv").read_text().splitlines(keepends=True)
    header = next(i for i, line in enumerate(lines) if line.startswith("t_s,"))
    lines[header + 10] = "," + lines[header + 10].split(",", 1)[1]  # row 10's t_s blanked
    (tmp_path / "steps.csv").write_text("".join(lines))
    assert main(["plot", str(tmp_path / "steps.csv")]) == 2
    assert "step log row 10 has no time (t_s): damaged or edited" in capsys.readouterr().err
