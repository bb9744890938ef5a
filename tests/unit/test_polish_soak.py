"""The soak summary prints numbers, not Python dicts."""

from __future__ import annotations

from a2cpid_mav.soak import soak_summary_lines


def _soak_result(**overrides: object) -> dict[str, object]:
    result: dict[str, object] = {
        "minutes_simulated": 0.2,
        "wall_s": 1.4,
        "clock": "lockstep",
        "rss_mb": {"first_window": 63.4, "last_window": 63.8, "max": 63.84},
        "latency_p99_us": {"first_window": 1367.0029, "last_window": 603.2, "max": 1410.49},
        "learner_finite": True,
    }
    result.update(overrides)
    return result


def test_the_soak_summary_prints_first_last_and_max_as_numbers() -> None:
    lines = soak_summary_lines(_soak_result())
    assert lines == [
        "soak: 0.2 simulated minutes in 1 s (lockstep)",
        "  RSS first / last / max window: 63.4 / 63.8 / 63.8 MB",
        "  latency p99 first / last / max window: 1367 / 603 / 1410 us",
        "  learner weights finite: True",
    ]
    assert not any("{" in line for line in lines)


def test_the_soak_summary_of_a_flight_without_windows_says_so() -> None:
    lines = soak_summary_lines(_soak_result(rss_mb={}, latency_p99_us={}))
    assert lines[1] == "  RSS first / last / max window: no window"
    assert lines[2] == "  latency p99 first / last / max window: no window"
