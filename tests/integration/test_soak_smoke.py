"""`a2cpid-mav bench soak` runs and reports per-window memory and latency (no timing is asserted)."""

from __future__ import annotations

import json

import pytest

from a2cpid_mav.cli import main

pytestmark = pytest.mark.slow


def test_soak_command_reports_windows(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["bench", "soak", "--minutes", "0.3", "--window", "0.1", "--json"]) == 0
    result = json.loads(capsys.readouterr().out)
    assert result["minutes_simulated"] >= 0.3
    assert len(result["windows"]) >= 2
    for window in result["windows"]:
        assert window["rss_mb"] > 0 and window["steps"] > 0
        assert 0 < window["latency_us"]["median"] <= window["latency_us"]["p99"]
    assert result["learner_finite"] is True
