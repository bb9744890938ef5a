"""Known answers for the telemetry age estimator."""

from __future__ import annotations

import pytest

from a2cpid_mav.daemon.telemetry_age import TelemetryAge


def test_a_delayed_sample_shows_its_delay() -> None:
    age = TelemetryAge()
    # Samples every 10 ms arriving 2 ms after they are stamped (plus an unknown clock offset of 50 s).
    for k in range(10):
        assert age.age_s(10 * k, 50.002 + 0.01 * k) == pytest.approx(0.0)
    # The next one sat 300 ms in a queue.
    assert age.age_s(100, 50.002 + 0.1 + 0.3) == pytest.approx(0.3)
    # A faster one afterwards lowers the offset; it is the new zero.
    assert age.age_s(110, 50.112 - 0.001) == pytest.approx(0.0)
    assert age.age_s(120, 50.122) == pytest.approx(0.001)


def test_a_faster_vehicle_clock_never_looks_old() -> None:
    age = TelemetryAge()
    # Lock-step: 10 ms of vehicle time every 1 ms of ours.
    ages = [age.age_s(10 * k, 3.0 + 0.001 * k) for k in range(100)]
    assert max(ages) == 0.0


def test_reset_after_a_restart() -> None:
    age = TelemetryAge()
    age.age_s(500_000, 1000.0)
    age.reset()
    assert age.age_s(0, 1001.0) == 0.0


def test_every_sample_of_a_backlog_shows_its_own_age() -> None:
    # The link held 0.4 s of samples, then let them through at once: each is as old as it is.
    age = TelemetryAge()
    for k in range(10):
        age.age_s(10 * k, 7.0 + 0.01 * k)
    arrival = 7.09 + 0.4
    backlog = [age.age_s(100 + 10 * k, arrival) for k in range(40)]
    assert backlog == pytest.approx([0.4 - 0.01 * (k + 1) for k in range(40)], abs=1e-9)


def test_the_offset_follows_a_drifting_clock_within_the_window() -> None:
    # Our clock runs 1 % faster than the vehicle's: without a window the offset of the first samples
    # would make every later one look old, by 0.1 s after 10 s.
    age = TelemetryAge(window_s=1.0)
    ages = [age.age_s(10 * k, 2.0 + 0.0101 * k) for k in range(2000)]
    assert max(ages) < 0.011
