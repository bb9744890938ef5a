"""Reading a step log back: a last row cut short by a crash is left out, any other bad row is named."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from a2cpid_mav.daemon.steplog import read_step_log

HEADER = "# a2cpid_mav step log; static gains: ...\nt_s,roll,roll_sigma\n"


def _log(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "steps.csv"
    path.write_text(text, encoding="utf-8")
    return path


def test_a_log_that_ends_cleanly_reads_every_row_and_empty_cells_are_nan(tmp_path: Path) -> None:
    log = read_step_log(_log(tmp_path, HEADER + "0.01,0.5,\n0.02,0.25,0.001\n"))
    assert list(log) == ["t_s", "roll", "roll_sigma"]
    np.testing.assert_array_equal(log["t_s"], [0.01, 0.02])
    assert np.isnan(log["roll_sigma"][0]) and log["roll_sigma"][1] == 0.001


@pytest.mark.parametrize("torn", ["0.03,0.1", "0.03,0.125,0.00", "0.0", "0.03,0.1,0.002,9"])
def test_a_last_row_without_its_newline_is_left_out_even_when_it_would_parse(
    tmp_path: Path, torn: str
) -> None:
    log = read_step_log(_log(tmp_path, HEADER + "0.01,0.5,\n0.02,0.25,0.001\n" + torn))
    np.testing.assert_array_equal(log["t_s"], [0.01, 0.02])


def test_a_log_torn_inside_its_header_is_empty(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="empty step log"):
        read_step_log(_log(tmp_path, "# a2cpid_mav step log\nt_s,ro"))


@pytest.mark.parametrize(
    ("row", "what"),
    [("0.02,0.25", "line 4: 2 fields where the header has 3"), ("0.02,abc,0.1", "line 4: could not convert")],
)
def test_a_bad_row_before_the_end_is_an_error_naming_its_line(tmp_path: Path, row: str, what: str) -> None:
    path = _log(tmp_path, HEADER + "0.01,0.5,\n" + row + "\n0.03,0.1,0.2\n")
    with pytest.raises(ValueError, match=what) as err:
        read_step_log(path)
    assert str(path) in str(err.value)


def test_the_static_gains_of_the_header_read_back_as_the_writer_wrote_them(tmp_path: Path) -> None:
    from a2cpid_mav.daemon.steplog import StepLog, read_step_log_static_gains

    gains = np.array([[0.5, 0.0, 0.2], [0.5, 1e-7, 0.2], [3.0, 0.0, 0.3], [15.0, 2.0, -1.5]])
    StepLog(tmp_path / "steps.csv", gains).close()
    read = read_step_log_static_gains(tmp_path / "steps.csv")
    assert read is not None and list(read) == ["roll", "pitch", "yaw", "z"]
    np.testing.assert_array_equal(np.array(list(read.values())), gains)
    assert read_step_log_static_gains(_log(tmp_path, HEADER + "0.01,0.5,\n")) is None  # not our header
