from __future__ import annotations

import numpy as np

from a2cpid_mav.mavlink.link import (
    LinkEvent,
    LinkEventKind,
    LinkMonitor,
    LinkQuality,
    LinkState,
    SequenceTracker,
)


def _kinds(events: list[LinkEvent]) -> list[LinkEventKind]:
    return [e.kind for e in events]


def test_connecting_until_heartbeat_and_telemetry() -> None:
    mon = LinkMonitor(heartbeat_timeout_s=1.5, telemetry_timeout_s=0.5)
    assert mon.update(0.0) == [] and mon.state is LinkState.CONNECTING
    mon.on_heartbeat(0.1)
    assert mon.update(0.1) == [] and mon.state is LinkState.CONNECTING
    mon.on_telemetry(1000, 0.2)
    assert _kinds(mon.update(0.2)) == [LinkEventKind.UP]
    assert mon.state is LinkState.UP
    assert mon.update(0.3) == []  # no repeated events


def test_telemetry_silence_loses_the_link_and_return_restores_it() -> None:
    mon = LinkMonitor(heartbeat_timeout_s=1.5, telemetry_timeout_s=0.5)
    mon.on_heartbeat(0.0)
    mon.on_telemetry(1000, 0.0)
    mon.update(0.0)
    assert mon.update(0.5) == []  # exactly at the timeout: still fresh
    (lost,) = mon.update(0.51)
    assert lost.kind is LinkEventKind.LOST and "telemetry" in lost.detail
    assert mon.state is LinkState.LOST and mon.losses == 1
    mon.on_telemetry(1600, 0.6)
    assert _kinds(mon.update(0.6)) == [LinkEventKind.UP]


def test_sends_failing_longer_than_the_telemetry_timeout_lose_the_link_until_one_goes_out() -> None:
    mon = LinkMonitor(heartbeat_timeout_s=1.5, telemetry_timeout_s=0.5)
    unreachable = "[Errno 101] Network is unreachable"

    def fresh(now_s: float) -> None:  # the vehicle is heard all along: only our direction fails
        mon.on_heartbeat(now_s)
        mon.on_telemetry(int(now_s * 1000), now_s)

    fresh(0.0)
    mon.update(0.0)
    for now_s in (0.1, 0.3, 0.55):  # a short blip: 0.45 s of failed sends, then one goes out
        fresh(now_s)
        assert mon.update(now_s, unreachable) == []
    fresh(0.6)
    assert mon.update(0.6) == [] and mon.state is LinkState.UP
    for now_s in (1.0, 1.5):
        fresh(now_s)
        assert mon.update(now_s, unreachable) == []  # failing since 1.0: exactly the timeout at 1.5
    fresh(1.51)
    (lost,) = mon.update(1.51, unreachable)
    assert lost.kind is LinkEventKind.LOST and mon.state is LinkState.LOST
    assert lost.detail == f"our sends failing for 0.51 s: {unreachable}"
    fresh(3.0)
    assert mon.update(3.0, unreachable) == [], "still failing: still lost, however fresh the vehicle"
    fresh(3.1)
    (up,) = mon.update(3.1)
    assert up.kind is LinkEventKind.UP and up.detail == "heartbeat and telemetry fresh, our sends going out"


def test_heartbeat_after_loss_is_reported() -> None:
    mon = LinkMonitor(heartbeat_timeout_s=1.0, telemetry_timeout_s=0.5)
    mon.on_heartbeat(0.0)
    mon.on_telemetry(60_000, 0.0)
    mon.update(0.0)
    (lost,) = mon.update(1.2)
    assert "heartbeat" in lost.detail
    mon.on_heartbeat(5.0)
    assert _kinds(mon.update(5.0)) == [LinkEventKind.HEARTBEAT_RESUMED]  # telemetry still missing
    mon.on_telemetry(100, 5.1)
    assert _kinds(mon.update(5.1)) == [LinkEventKind.RESTART, LinkEventKind.UP]
    assert mon.restarts == 1


def test_restart_detected_from_time_boot_ms_jump_not_from_reordering() -> None:
    mon = LinkMonitor(restart_backjump_ms=2000)
    mon.on_heartbeat(0.0)
    mon.on_telemetry(60_000, 0.0)
    mon.on_telemetry(59_900, 0.01)  # reordered datagram
    assert _kinds(mon.update(0.01)) == [LinkEventKind.UP]
    mon.on_telemetry(50, 0.02)
    (restart,) = mon.update(0.02)
    assert restart.kind is LinkEventKind.RESTART and "60000" in restart.detail
    mon.on_telemetry(70, 0.03)  # the new boot goes on: no second event
    assert mon.update(0.03) == [] and mon.restarts == 1


def test_ages() -> None:
    mon = LinkMonitor()
    assert mon.heartbeat_age_s(1.0) == float("inf")
    mon.on_heartbeat(1.0)
    assert mon.heartbeat_age_s(1.25) == 0.25


def test_sequence_tracker_counts_gaps_wraps_and_reordering() -> None:
    seq = SequenceTracker(window=100)
    for s in (250, 251, 253, 254, 255, 0, 1):  # 252 lost, wrap at 255 -> 0
        seq.on_seq(s)
    assert (seq.received, seq.lost, seq.out_of_order) == (7, 1, 0)
    seq.on_seq(1)  # duplicate
    seq.on_seq(255)  # late
    assert seq.out_of_order == 2 and seq.loss_fraction == 1 / 8


def test_sequence_tracker_estimates_random_loss() -> None:
    rng = np.random.default_rng(3)
    seq = SequenceTracker(window=1000)
    for i in range(5000):
        if rng.random() >= 0.3:
            seq.on_seq(i % 256)
    assert 0.25 < seq.loss_fraction < 0.35


def test_sequence_tracker_forgets_losses_that_left_the_window() -> None:
    seq = SequenceTracker(window=10)
    for s in (0, 1, 5):  # 2, 3, 4 lost: window T T F F F T
        seq.on_seq(s)
    assert seq.loss_fraction == 3 / 6
    for s in range(6, 13):  # 13 expected frames: the window holds the last 10, F F T T T T T T T T
        seq.on_seq(s)
    assert seq.loss_fraction == 2 / 10
    for s in range(13, 15):
        seq.on_seq(s)
    assert seq.loss_fraction == 0.0 and seq.lost == 3


def test_restart_soon_after_boot_is_detected_from_a_run_of_old_samples() -> None:
    # Killed 1.5 s after boot: the new clock is only 1.5 s behind, less than restart_backjump_ms.
    mon = LinkMonitor(restart_backjump_ms=2000, reorder_ms=100, restart_run=5)
    mon.on_telemetry(1500, 0.0)
    mon.on_telemetry(1300, 0.01)  # one reordered datagram 200 ms late: not a restart
    mon.on_telemetry(1510, 0.02)
    assert mon.update(0.02) == [] and mon.restarts == 0
    for k in range(4):
        mon.on_telemetry(10 * k, 0.03 + 0.01 * k)
    assert mon.restarts == 0, "four old samples in a row could still be a burst of late ones"
    mon.on_telemetry(40, 0.07)
    (restart,) = [e for e in mon.update(0.07) if e.kind is LinkEventKind.RESTART]
    assert "1510 to 40" in restart.detail and mon.restarts == 1
    mon.on_telemetry(50, 0.08)  # the new boot's clock is the newest now
    assert mon.restarts == 1


def _send_with_loss(quality: LinkQuality, seq: int, groups: int, kept: int, of: int) -> int:
    """``groups`` groups of ``of`` sequence numbers, the first ``kept`` of each received; the next seq."""
    for _ in range(groups):
        for i in range(of):
            if i < kept:
                quality.on_seq(seq % 256)
            seq += 1
    return seq


def test_link_quality_degrades_above_the_limit_and_recovers_only_below_half_of_it() -> None:
    quality = LinkQuality(0.2)
    seq = _send_with_loss(quality, 0, 60, 7, 10)  # 30 % loss over 600 expected frames
    change = quality.update()
    assert change is not None and change.startswith("degraded") and quality.degraded
    seq = _send_with_loss(quality, seq, 60, 17, 20)  # 15 %: below the limit, not below half of it
    assert quality.update() is None and quality.degraded
    _send_with_loss(quality, seq, 60, 19, 20)  # 5 % over the whole window now
    change = quality.update()
    assert change is not None and change.startswith("restored") and not quality.degraded
