"""Tune mode's pure parts: PID_TUNING samples, bounded writes, abort checks, the rate learner, restore."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from a2cpid_mav.config.model import TuneConfig
from a2cpid_mav.errors import ParamError, RollbackFailedError
from a2cpid_mav.gains.backup import BackupParam, read_backup
from a2cpid_mav.mavlink.params import ParamValue
from a2cpid_mav.mavlink.telemetry import Heartbeat
from a2cpid_mav.tune_mode.rate_model import RateFrame, RateSample, gain_params, rate_sample
from a2cpid_mav.tune_mode.restore import read_originals, restore_originals, write_param_file
from a2cpid_mav.tune_mode.safety import OscillationMonitor, attitude_error, is_autotune_off, pilot_abort
from a2cpid_mav.tune_mode.tuner import RateLoopTuner
from a2cpid_mav.tune_mode.writer import GainWriter

from ..gains.fakes import FakeLink

DEFAULTS = {
    "ATC_RAT_RLL_P": 0.135, "ATC_RAT_RLL_I": 0.135, "ATC_RAT_RLL_D": 0.0036,
    "ATC_RAT_PIT_P": 0.135, "ATC_RAT_PIT_I": 0.135, "ATC_RAT_PIT_D": 0.0036,
    "ATC_RAT_YAW_P": 0.18, "ATC_RAT_YAW_I": 0.018, "ATC_RAT_YAW_D": 0.0,
}  # fmt: skip


def _pid_tuning(axis: int, desired: float, achieved: float, p: float, i: float, d: float) -> object:
    return mavlink2.MAVLink_pid_tuning_message(axis, desired, achieved, 0.01, p, i, d)


def test_pid_tuning_becomes_a_rate_sample_in_rad_s_with_the_output_summed() -> None:
    s = rate_sample(_pid_tuning(2, 90.0, 45.0, 0.1, 0.02, -0.005))  # type: ignore[arg-type]
    assert s is not None and s.axis == 1
    assert s.desired_rad_s == pytest.approx(math.pi / 2) and s.error_rad_s == pytest.approx(math.pi / 4)
    assert s.output == pytest.approx(0.01 + 0.1 + 0.02 - 0.005)
    assert rate_sample(_pid_tuning(1, math.nan, 0.0, 0, 0, 0)) is None  # type: ignore[arg-type]
    assert rate_sample(_pid_tuning(7, 1.0, 0.0, 0, 0, 0)) is None  # type: ignore[arg-type]
    assert gain_params()[0] == "ATC_RAT_RLL_P" and gain_params()[-1] == "ATC_RAT_YAW_D"


def test_a_frame_is_complete_only_with_every_wanted_axis() -> None:
    frame = RateFrame(mask=3)
    frame.offer(RateSample(0, 1.0, 0.5, 0.1))
    assert not frame.complete
    frame.offer(RateSample(1, 1.0, 0.5, 0.1))
    assert frame.complete
    roll, _pitch, yaw = frame.take()
    assert roll.error_rad_s == 0.5 and yaw == RateSample(2, 0.0, 0.0, 0.0) and not frame.complete


def test_writes_are_bounded_in_step_band_and_rate() -> None:
    tune = TuneConfig(
        axes_mask=1, max_step_pct=5.0, domain_pct=20.0, max_decrease_pct=20.0, write_rate_hz=5.0
    )
    writer = GainWriter(DEFAULTS, tune)
    proposal = np.array([[10.0, 0.0, 0.0036], [1.0, 1.0, 1.0], [1.0, 1.0, 1.0]])
    sets = dict(writer.plan(proposal, now_s=0.0))
    assert set(sets) == {"ATC_RAT_RLL_P", "ATC_RAT_RLL_I"}  # pitch and yaw not tuned, D unchanged
    assert sets["ATC_RAT_RLL_P"] == pytest.approx(0.135 * 1.05)  # one 5 % step up
    assert sets["ATC_RAT_RLL_I"] == pytest.approx(0.135 * 0.95)  # one 5 % step down
    assert not writer.due(0.1) and writer.due(0.2)  # 5 Hz on vehicle time
    value = 0.135
    for k in range(20):
        writer.confirmed("ATC_RAT_RLL_P", value)
        value = dict(writer.plan(proposal, now_s=0.2 * (k + 1))).get("ATC_RAT_RLL_P", value)
    assert value == pytest.approx(0.135 * 1.2)  # the band: +20 % of the original at most
    writer.confirmed("ATC_RAT_RLL_P", value)
    assert "ATC_RAT_RLL_P" not in dict(writer.plan(proposal, now_s=10.0))  # at the bound: nothing to send
    nan = np.full((3, 3), math.nan)
    assert writer.plan(nan, now_s=20.0) == []


def test_a_param_value_neither_set_by_the_writer_nor_its_set_in_flight_is_a_foreign_change() -> None:
    writer = GainWriter(DEFAULTS, TuneConfig())
    assert writer.foreign_change("ATC_RAT_RLL_P", 0.135) is None  # the original, as read
    assert writer.foreign_change("ATC_RAT_RLL_P", float(np.float32(0.135))) is None  # float32 rounding
    assert writer.foreign_change("GCS_PID_MASK", 7.0) is None  # not a gain
    writer.sending("ATC_RAT_RLL_P", 0.14175)
    assert writer.foreign_change("ATC_RAT_RLL_P", 0.14175) is None  # the echo of our set in flight
    assert writer.foreign_change("ATC_RAT_RLL_P", 0.135) is None  # refused: the old value echoed
    writer.confirmed("ATC_RAT_RLL_P", 0.14175)
    assert writer.foreign_change("ATC_RAT_RLL_P", 0.14175) is None  # a duplicate echo
    reason = writer.foreign_change("ATC_RAT_RLL_P", 0.135)  # a ground station set it back
    assert reason == (
        "ATC_RAT_RLL_P changed by someone else: the tuner expected 0.14175, the vehicle reports 0.135"
    )
    assert writer.foreign_change("ATC_RAT_YAW_P", 0.2) is not None  # untuned gains are watched too


def test_the_slew_monitor_passes_a_step_and_trips_on_an_oscillation() -> None:
    tune = TuneConfig(max_error_slew_rad_s2=40.0, slew_filter_s=0.3)
    dt = 0.01
    step = OscillationMonitor(tune)
    reasons = [step.update(np.array([0.8 * math.exp(-k * dt / 0.1), 0.0, 0.0]), dt) for k in range(200)]
    assert all(r is None for r in reasons)  # a 0.8 rad/s error step that decays: no abort
    osc = OscillationMonitor(tune)
    t = np.arange(200) * dt
    reasons = [osc.update(np.array([0.0, 1.5 * math.sin(2 * math.pi * 8 * tk), 0.0]), dt) for tk in t]
    tripped = [r for r in reasons if r is not None]
    assert tripped and "pitch" in tripped[0]


def test_attitude_pilot_and_autotune_checks() -> None:
    assert attitude_error(0.1, 0.0, 0.0, 0.0, 0.35) is None
    assert attitude_error(0.5, 0.0, 0.0, 0.0, 0.35) is not None
    assert attitude_error(math.nan, 0.0, 0.0, 0.0, 0.35) is not None
    hb = Heartbeat(1, 1, 2, 3, 129, 20, 4, True)
    assert pilot_abort(hb, hb) is None
    assert "mode" in (pilot_abort(hb, dataclasses.replace(hb, custom_mode=2)) or "")
    assert "disarmed" in (pilot_abort(hb, dataclasses.replace(hb, armed=False)) or "")
    off = mavlink2.MAVLink_command_long_message(1, 191, 212, 0, 0.0, 0, 0, 0, 0, 0, 0)
    on = mavlink2.MAVLink_command_long_message(1, 191, 212, 0, 1.0, 0, 0, 0, 0, 0, 0)
    other = mavlink2.MAVLink_command_long_message(1, 1, 212, 0, 0.0, 0, 0, 0, 0, 0, 0)
    assert (
        is_autotune_off(off, 1, 191)
        and not is_autotune_off(on, 1, 191)
        and not is_autotune_off(other, 1, 191)
    )


def _gains() -> np.ndarray:
    return np.array([[DEFAULTS[n] for n in gain_params()[3 * a : 3 * a + 3]] for a in range(3)])


def test_the_rate_tuner_stays_in_its_domain_is_seeded_and_finite() -> None:
    tune = TuneConfig(axes_mask=3, domain_pct=50.0)

    def run(seed: int) -> np.ndarray:
        tuner = RateLoopTuner(_gains(), tune, seed=seed)
        rng = np.random.default_rng(0)
        out = []
        for k in range(300):
            desired = 0.5 * math.copysign(1.0, math.sin(k / 30))
            achieved = desired * 0.7 + 0.01 * rng.standard_normal()
            frame = tuple(RateSample(a, desired, achieved, 0.135 * (desired - achieved)) for a in range(3))
            step = tuner.step(frame, 0.01)  # type: ignore[arg-type]
            assert step.finite
            out.append(step.gains)
        return np.array(out)

    a, b, c = run(0), run(0), run(1)
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, c)
    base = _gains()
    assert np.all(a <= base * 1.5 + 1e-12) and np.all(a >= base * 0.5 - 1e-12)
    np.testing.assert_array_equal(a[:, 2], np.broadcast_to(base[2], a[:, 2].shape))  # yaw not tuned
    assert np.abs(a[-1, :2] - base[:2]).max() > 0  # roll and pitch move


def test_restore_retries_until_the_link_allows_and_verifies(tmp_path: Path) -> None:
    link = FakeLink(dict(DEFAULTS))
    originals = read_originals(link, list(DEFAULTS))
    path = write_param_file(tmp_path / "b.yaml", originals, sysid=1, compid=1, url="x", reason="tune")
    assert read_backup(path).params == tuple(originals)
    link.values["ATC_RAT_RLL_P"] = 0.2
    link.fail_sets = {"ATC_RAT_RLL_P"}  # the first restore's echo is lost
    restore_originals(link, originals, timeout_s=5.0, backup_path=path, wait=lambda _s: None)
    assert link.values == pytest.approx(DEFAULTS)
    assert [s for s in link.sets if s[0] == "ATC_RAT_RLL_P"] == [("ATC_RAT_RLL_P", 0.135)] * 1


def test_restore_that_cannot_be_confirmed_names_the_backup(tmp_path: Path) -> None:
    link = FakeLink(dict(DEFAULTS), refuse={"ATC_RAT_RLL_P"})  # never accepted: never confirmed
    originals = [BackupParam("ATC_RAT_RLL_P", 0.135, 9)]
    link.values["ATC_RAT_RLL_P"] = 0.2
    clock = iter(range(100))
    with pytest.raises(RollbackFailedError, match=r"b\.yaml"):
        restore_originals(
            link, originals, timeout_s=3.0, backup_path=tmp_path / "b.yaml",
            clock=lambda: float(next(clock)), wait=lambda _s: None,
        )  # fmt: skip


def test_restore_is_verified_by_a_fresh_read_not_by_its_echo(tmp_path: Path) -> None:
    # Every set is echoed as applied, yet a read still gives the tuned value: not restored.
    link = FakeLink(dict(DEFAULTS), stuck={"ATC_RAT_RLL_P"})
    link.values["ATC_RAT_RLL_P"] = 0.2
    originals = [BackupParam("ATC_RAT_RLL_P", 0.135, 9)]
    clock = iter(range(100))
    with pytest.raises(RollbackFailedError, match=r"ATC_RAT_RLL_P read back 0\.2.*b\.yaml"):
        restore_originals(
            link, originals, timeout_s=3.0, backup_path=tmp_path / "b.yaml",
            clock=lambda: float(next(clock)), wait=lambda _s: None,
        )  # fmt: skip
    assert ("ATC_RAT_RLL_P", 0.135) in link.sets


def test_the_restore_log_tells_restored_gains_from_unchanged_ones(tmp_path: Path) -> None:
    link = FakeLink(dict(DEFAULTS))
    originals = read_originals(link, list(DEFAULTS))
    link.values["ATC_RAT_RLL_P"] = 0.2
    link.fail_sets = {"ATC_RAT_RLL_P"}  # applied, echo lost: found in place on the retry, still "restored"
    lines: list[str] = []
    restore_originals(
        link, originals, timeout_s=5.0, backup_path=tmp_path / "b.yaml", log=lines.append,
        wait=lambda _s: None,
    )  # fmt: skip
    assert "restored ATC_RAT_RLL_P = 0.135, verified" in lines
    assert "ATC_RAT_YAW_P = 0.18 unchanged (already the original), verified" in lines
    assert not [line for line in lines if line.startswith("restored ATC_RAT_YAW_P")]


def test_a_restore_on_a_dead_link_gives_up_near_its_timeout_and_says_how_long_it_tried(
    tmp_path: Path,
) -> None:
    # Every read goes unanswered after its 1.2 s of tries: one pass over nine gains takes 11 s, so a
    # deadline checked only after each pass gave up at 22 s for a 5 s timeout and said "within 5 s".
    now = [0.0]

    class DeadLink(FakeLink):
        def read(self, name: str) -> ParamValue:
            now[0] += 1.2
            raise ParamError(f"parameter {name}: no PARAM_VALUE after 4 requests")

    originals = [BackupParam(name, value, 9) for name, value in DEFAULTS.items()]
    with pytest.raises(RollbackFailedError) as failed:
        restore_originals(
            DeadLink(dict(DEFAULTS)), originals, timeout_s=5.0, backup_path=tmp_path / "b.yaml",
            clock=lambda: now[0], wait=lambda _s: None,
        )  # fmt: skip
    assert now[0] <= 5.0 + 1.2, "the last read started before the deadline, none after it"
    assert "NOT confirmed restored (tried for 6.0 s, tune.restore_timeout_s 5)" in str(failed.value)
