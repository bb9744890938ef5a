"""The performance guard: normalised tracking error per window against the originals' baseline."""

from __future__ import annotations

import numpy as np
import pytest

from a2cpid_mav.config.model import TuneConfig
from a2cpid_mav.tune_mode.guard import PerformanceGuard
from a2cpid_mav.tune_mode.writer import GainWriter

from .test_tune_parts import DEFAULTS

ORIGINALS = np.array([[0.135, 0.135, 0.0036], [0.135, 0.135, 0.0036], [0.18, 0.018, 0.0]])
DT = 0.01


def _window(
    guard: PerformanceGuard, error_ratio: tuple[float, float, float], at_originals: tuple[bool, ...]
) -> list[str]:
    """One 1 s window of desired rates +-0.5 rad/s and errors ``error_ratio`` times the desired."""
    events: list[str] = []
    for k in range(100):
        desired = np.full(3, 0.5 if k % 2 else -0.5)
        events += guard.update(np.array(error_ratio) * desired, desired, DT, np.array(at_originals))
    return events


def test_baseline_then_worse_halves_trust_and_better_recovers() -> None:
    guard = PerformanceGuard(TuneConfig(guard_window_s=1.0))
    proposals = ORIGINALS * 1.4
    assert np.allclose(guard.blend(proposals, ORIGINALS), ORIGINALS), "no baseline yet: originals"
    assert _window(guard, (0.2, 0.2, 0.2), (True, True, True)) == []
    assert guard.baseline(0) == pytest.approx(0.04)  # J = (0.2 d)^2 / d^2
    assert np.allclose(guard.blend(proposals, ORIGINALS), proposals)
    events = _window(guard, (0.3, 0.1, 0.2), (False, False, True))
    assert len(events) == 1 and "roll tracks worse" in events[0] and "J 0.09 vs 0.04" in events[0]
    assert guard.trust.tolist() == [0.5, 1.0, 1.0]
    assert guard.baseline(2) == pytest.approx(0.04)  # yaw stayed at its originals: baseline updated
    blended = guard.blend(proposals, ORIGINALS)
    assert np.allclose(blended[0], ORIGINALS[0] * 1.2) and np.allclose(blended[1], proposals[1])
    _window(guard, (0.3, 0.1, 0.2), (False, False, True))
    assert guard.trust[0] == 0.25
    _window(guard, (0.15, 0.1, 0.2), (False, False, True))
    assert guard.trust[0] == 0.5 and guard.windows_worse[0] == 2 and guard.windows_better[0] == 1


def test_quiet_windows_are_skipped_and_a_margin_tolerates_noise() -> None:
    guard = PerformanceGuard(TuneConfig(guard_window_s=1.0, guard_min_rate_rad_s=0.6, guard_margin_pct=10))
    _window(guard, (0.2, 0.2, 0.2), (True, True, True))
    assert guard.baseline(0) is None, "RMS desired 0.5 rad/s is below the 0.6 minimum"
    guard = PerformanceGuard(TuneConfig(guard_window_s=1.0, guard_margin_pct=10))
    _window(guard, (0.2, 0.2, 0.2), (True, True, True))
    assert _window(guard, (0.2 * 1.04, 0.2 * 1.06, 0.2), (False, False, True)) != []  # 1.04^2 ok, 1.06^2 not
    assert guard.trust.tolist() == [1.0, 0.5, 1.0]


def test_no_guard_passes_proposals_and_the_writer_reports_axes_at_originals() -> None:
    guard = PerformanceGuard(TuneConfig(guard_window_s=0.0))
    assert not guard.enabled and _window(guard, (9.0, 9.0, 9.0), (False, False, False)) == []
    assert np.allclose(guard.blend(ORIGINALS * 2, ORIGINALS), ORIGINALS * 2)
    writer = GainWriter(DEFAULTS, TuneConfig())
    clamped = writer.clamp(ORIGINALS * np.array([[0.1], [1.3], [2.0]]))
    assert clamped[0] == pytest.approx(ORIGINALS[0] * 0.9)  # max_decrease_pct 10
    assert clamped[1] == pytest.approx(ORIGINALS[1] * 1.3)
    assert clamped[2] == pytest.approx(ORIGINALS[2])  # yaw is not tuned by default: its band is empty
    assert writer.at_originals().tolist() == [True, True, True]
    writer.confirmed("ATC_RAT_PIT_D", 0.004)
    assert writer.at_originals().tolist() == [True, False, True]
