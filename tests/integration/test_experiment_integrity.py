"""An experiment records only what was flown: a run that stopped short is a failure, a telemetry
latency does not stall a lock-step run, and the scenario's control rate is the SITL's period too."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from a2cpid_mav.daemon import DaemonExit, RunSummary
from a2cpid_mav.errors import ConfigError, LinkError, RunsFailedError
from a2cpid_mav.experiments.runner import _check_flown
from a2cpid_mav.experiments.session import run_experiment

pytestmark = pytest.mark.slow

BASE = """\
name: {name}
airframe: paper_code
seed: 1
duration_s: 2.0
disturbances:
  gusts: {{preset: none}}
{disturbances}reference: {{kind: hover, altitude_m: 1.0}}
controller: {{control: {{mode: torque, rate_hz: {rate_hz}}}}}
"""


def _scenario(tmp_path: Path, name: str, *, rate_hz: float = 100, latency: int | None = None) -> str:
    extra = f"  telemetry_latency_periods: {latency}\n" if latency is not None else ""
    path = tmp_path / f"{name}.yaml"
    path.write_text(BASE.format(name=name, disturbances=extra, rate_hz=rate_hz))
    return str(path)


def _results(out: Path) -> dict[str, dict[str, object]]:
    return {r["scenario"]: r for r in json.loads((out / "results.json").read_text())}


def test_a_telemetry_latency_and_another_control_rate_fly_their_whole_duration(tmp_path: Path) -> None:
    scenarios = [_scenario(tmp_path, "latency3", latency=3), _scenario(tmp_path, "rate50", rate_hz=50)]
    run_experiment(scenarios, ["pid"], seeds=1, jobs=1, out_dir=tmp_path / "out", figures=False)
    results = _results(tmp_path / "out")
    # The first samples of a latent link repeat: the held command goes again, so the vehicle moves on.
    assert results["latency3"]["steps"] >= 199 and results["latency3"]["sim_s"] == pytest.approx(
        2.0, abs=0.02
    )
    assert results["rate50"]["steps"] in (100, 101), "50 Hz of vehicle time, not 100 Hz at half the speed"
    assert results["rate50"]["sim_s"] == pytest.approx(2.0, abs=0.04)


def test_a_control_rate_the_lock_step_cannot_keep_is_refused_before_any_run(tmp_path: Path) -> None:
    with pytest.raises(ConfigError) as refused:
        run_experiment(
            [_scenario(tmp_path, "rate300", rate_hz=300)],
            ["pid"],
            seeds=1,
            jobs=1,
            out_dir=tmp_path,
            figures=False,
        )
    assert "controller.control.rate_hz 300 Hz: a lock-step run needs a period of whole milliseconds" in str(
        refused.value
    )
    assert not (tmp_path / "runs").exists()


def _summary(reason: DaemonExit) -> RunSummary:
    summary = RunSummary()
    summary.reason = reason
    return summary


def test_a_run_that_stopped_short_is_a_failure_and_a_hand_back_is_a_result(tmp_path: Path) -> None:
    _check_flown(_summary(DaemonExit.DURATION), 99.99, 100.0, 100.0, tmp_path)  # the last period
    _check_flown(_summary(DaemonExit.HANDED_BACK), 12.0, 100.0, 100.0, tmp_path)  # recorded as handed back
    with pytest.raises(LinkError, match=r"flew 41\.86 s of 100 s: the vehicle stopped answering"):
        _check_flown(_summary(DaemonExit.DURATION), 41.86, 100.0, 100.0, tmp_path)
    with pytest.raises(LinkError, match=r"flew 99\.99 s of 100 s"):
        _check_flown(_summary(DaemonExit.VEHICLE_LOST), 99.99, 100.0, 100.0, tmp_path)


def test_a_sitl_that_exits_at_once_fails_its_run_at_once_saying_why(tmp_path: Path) -> None:
    """The SITL refuses its params file and exits: the run fails with its words, without waiting out
    the heartbeat wait (10 s) for a vehicle that cannot come."""
    import time

    run_dir = tmp_path / "runs" / "quick-pid-seed1"
    run_dir.mkdir(parents=True)
    (run_dir / "eeprom.params").write_text("GARBAGE 1\n")
    started = time.monotonic()
    with pytest.raises(RunsFailedError) as failed:
        run_experiment(
            [_scenario(tmp_path, "quick")], ["pid"], seeds=1, jobs=1, out_dir=tmp_path, figures=False
        )
    assert time.monotonic() - started < 6.0
    assert "unknown parameter 'GARBAGE'" in str(failed.value)
