"""The daemon against the real-time SITL through a UDP fault proxy (loss, duplication, reordering, delay).

10 % loss: the hover stays within bounds and learning stays finite. 30 % loss: the daemon reports a
degraded link and hands back. No fault level crashes it.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import numpy as np
import pytest

from a2cpid_mav.config import Config
from a2cpid_mav.daemon import Phase, RunOptions
from a2cpid_mav.daemon.steplog import read_step_log
from a2cpid_mav.daemon.vehicle_setup import ARDUCOPTER_MODES
from a2cpid_mav.sitl_process import free_udp_port, start_sitl

from .daemon_harness import Flight, flight_config
from .fault_proxy import FaultProxy, Faults

pytestmark = pytest.mark.slow


@contextmanager
def proxied_flight(tmp_path: Path, faults: Faults, seed: int = 1) -> Iterator[tuple[Flight, FaultProxy]]:
    """A real-time SITL whose companion output goes through a :class:`FaultProxy`."""
    companion_port, gcs_port = free_udp_port(), free_udp_port()
    proxy = FaultProxy(companion_port, faults, seed)
    sitl = start_sitl(
        port=proxy.port,
        params_path=tmp_path / "eeprom.params",
        extra_args=["--out", f"udpin:127.0.0.1:{gcs_port}"],
        stderr_path=tmp_path / "sitl.err",
    )
    sitl = dataclasses.replace(sitl, companion_url=f"udpin:127.0.0.1:{companion_port}")
    flight = Flight(sitl, gcs_port, tmp_path)
    try:
        yield flight, proxy
    finally:
        if flight.daemon is not None and flight.thread is not None and flight.thread.is_alive():
            flight.daemon.request_stop()
            flight.thread.join(10.0)
        flight.sitl.stop()
        proxy.close()


def _fly_for(
    flight: Flight,
    config: Config,
    seconds: float,
    log_dir: Path,
    then: tuple[FaultProxy, Faults] | None = None,
) -> None:
    """Fly ``seconds``; with ``then``, on a clean link until the daemon commands, then with those faults
    (the link degrades in flight; start-up over a bad link fails with one clear error instead)."""
    flight.start(config, RunOptions(log_dir=log_dir))
    daemon = flight.daemon
    assert daemon is not None
    if then is not None:
        deadline = time.monotonic() + 15.0
        while daemon.summary.steps < 100 and time.monotonic() < deadline:
            time.sleep(0.01)
        assert daemon.summary.steps >= 100, f"never took control: {flight.errors}"
        then[0].faults = then[1]
    time.sleep(seconds)  # the flight itself; nothing is asserted on this timing
    assert flight.thread is not None and flight.thread.is_alive(), f"daemon died: {flight.errors}"


def _learner_finite(flight: Flight) -> bool:
    assert flight.daemon is not None
    return bool(np.all(np.isfinite(flight.daemon.controller.learner.params)))


def test_ten_percent_loss_hover_stays_in_bounds_and_learning_finite(tmp_path: Path) -> None:
    # With the default 1.2 s heartbeat timeout one lost 1 Hz heartbeat (10 % per second here) is a link
    # loss; a lossy link wants a longer one (docs/hardening.md). Telemetry loss is still caught at 0.5 s.
    base = flight_config("rates")
    config = dataclasses.replace(base, link=dataclasses.replace(base.link, heartbeat_timeout_s=3.5))
    with proxied_flight(tmp_path, Faults(loss=0.10)) as (flight, proxy):
        _fly_for(flight, config, 14.0, tmp_path / "logs")
        daemon = flight.daemon
        assert daemon is not None
        phase, finite = daemon.phase, _learner_finite(flight)
        summary = flight.stop()
    assert 0.07 < proxy.datagrams["dropped"] / proxy.datagrams["in"] < 0.13
    texts = [e.text for e in summary.events]
    assert phase is Phase.ACTIVE and not any("degraded" in t or "handing back: link" in t for t in texts), (
        texts
    )
    assert finite and summary.steps > 500
    assert summary.step_log_path is not None
    log = read_step_log(summary.step_log_path)
    t = log["t_s"] - log["t_s"][0]
    hovering = t > 6.0
    assert hovering.sum() > 150  # real time on a shared 2-core machine: the rate varies
    assert np.max(np.abs(log["z"][hovering] - 1.0)) < 0.15
    assert np.max(np.hypot(log["x_m"][hovering], log["y_m"][hovering])) < 0.3
    assert np.max(np.abs(log["roll"][hovering])) < 0.15 and np.max(np.abs(log["pitch"][hovering])) < 0.15
    assert all(np.all(np.isfinite(log[k])) for k in ("roll_kp_d", "z_kp_d", "thrust"))


def test_thirty_percent_loss_is_reported_degraded_and_control_is_handed_back(tmp_path: Path) -> None:
    with proxied_flight(tmp_path, Faults()) as (flight, proxy):
        _fly_for(flight, flight_config("rates"), 6.0, tmp_path / "logs", then=(proxy, Faults(loss=0.30)))
        daemon = flight.daemon
        assert daemon is not None
        # At 30 % loss the heartbeat announcing the hand-back mode can itself be lost: wait for one.
        deadline = time.monotonic() + 5.0
        while daemon.mode_state.mode != ARDUCOPTER_MODES["ALT_HOLD"] and time.monotonic() < deadline:
            time.sleep(0.05)
        phase, mode, degraded = daemon.phase, daemon.mode_state.mode, daemon.quality.degraded
        steps_then = daemon.summary.steps
        time.sleep(1.0)
        steps_later = daemon.summary.steps
        summary = flight.stop()
    texts = [e.text for e in summary.events]
    assert any("link degraded: packet loss" in t for t in texts), texts
    assert degraded and phase is not Phase.ACTIVE and steps_later == steps_then, "not commanding"
    assert any("handing back: link degraded" in t for t in texts), texts
    assert mode == ARDUCOPTER_MODES["ALT_HOLD"], texts
    assert _learner_finite(flight)


@pytest.mark.parametrize(
    "faults",
    [
        Faults(duplicate=0.3),
        Faults(reorder=0.3),
        Faults(delay_s=0.02, jitter_s=0.03),
        Faults(loss=0.5, duplicate=0.2, reorder=0.2, jitter_s=0.01),
    ],
    ids=["duplicate", "reorder", "delay-jitter", "everything"],
)
def test_no_fault_level_crashes_the_daemon(tmp_path: Path, faults: Faults) -> None:
    with proxied_flight(tmp_path, Faults()) as (flight, proxy):
        _fly_for(flight, flight_config("rates"), 5.0, tmp_path / "logs", then=(proxy, faults))
        summary = flight.stop()  # re-raises anything the daemon thread raised
        assert _learner_finite(flight)
    assert proxy.datagrams["in"] > 500
    assert summary.reason is not None and summary.steps >= 0
