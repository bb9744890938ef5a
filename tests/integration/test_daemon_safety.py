"""Safety over real UDP: SIGTERM saves and a second run resumes; link cut; a ground station takes over."""

from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from a2cpid_mav.daemon import Daemon, DaemonExit, Phase, RunOptions
from a2cpid_mav.daemon.steplog import read_step_log
from a2cpid_mav.state_file import load_state

from .daemon_harness import (
    Flight,
    GroundStation,
    flight_config,
    refuse_sends,
    sigterm_until_exit,
    sitl_flight,
)

pytestmark = pytest.mark.slow


def _wait(predicate, timeout_s: float, what: str) -> float:  # type: ignore[no-untyped-def]
    start = time.monotonic()
    while not predicate():
        if time.monotonic() - start > timeout_s:
            raise AssertionError(f"timed out waiting for {what}")
        time.sleep(0.005)
    return time.monotonic() - start


def _flying(flight: Flight, tmp_path: Path, *, min_steps: int) -> Daemon:
    """Start the daemon (rates mode) against ``flight``'s SITL; return it once it has flown ``min_steps``."""
    flight.start(flight_config("rates"), RunOptions(log_dir=tmp_path / "logs"))
    daemon = flight.daemon
    assert daemon is not None
    _wait(lambda: daemon.summary.steps > min_steps, 15.0, "the daemon to fly")
    return daemon


def _run_cli(url: str, state: Path, log_dir: Path, *extra: str) -> subprocess.Popen[bytes]:
    command = [sys.executable, "-m", "a2cpid_mav", "run", "--connect", url, "--arm", "--state", str(state)]
    command += ["--log-dir", str(log_dir), "--quiet", *extra]
    return subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.PIPE)


def test_sigterm_writes_state_and_the_next_run_resumes(tmp_path: Path) -> None:
    state = tmp_path / "learner.a2s"
    with sitl_flight(tmp_path, "--lockstep") as flight:
        first = _run_cli(flight.sitl.companion_url, state, tmp_path / "logs")
        time.sleep(4.0)
        first.send_signal(signal.SIGTERM)
        _, err = first.communicate(timeout=20)
        assert first.returncode == 0, err.decode()
        assert b"handing back: daemon stopping" in err
    steps_first = load_state(state).steps
    assert steps_first > 200

    with sitl_flight(tmp_path, "--lockstep") as flight:
        second = _run_cli(flight.sitl.companion_url, state, tmp_path / "logs", "--duration", "3")
        _, err = second.communicate(timeout=60)
        assert second.returncode == 0, err.decode()
        assert f"learner resumed from {state} ({steps_first} control steps flown)".encode() in err
    resumed = load_state(state)
    assert resumed.steps >= steps_first + 250, "the step count continues from the saved state"


def test_link_cut_is_detected_commands_stop_and_control_resumes(tmp_path: Path) -> None:
    with sitl_flight(tmp_path) as flight:
        daemon = _flying(flight, tmp_path, min_steps=150)

        os.kill(flight.sitl.process.pid, signal.SIGKILL)
        flight.sitl.process.wait()
        detected_s = _wait(lambda: daemon.phase is Phase.LINK_LOST, 5.0, "link loss detection")
        assert detected_s < 1.5
        steps_at_loss = daemon.summary.steps
        time.sleep(1.0)
        assert daemon.summary.steps == steps_at_loss, "no command while the link is down"

        flight.restart_sitl()
        _wait(lambda: daemon.phase is Phase.WAITING, 10.0, "the daemon to see the vehicle again")
        gcs = GroundStation(flight.gcs_port)
        try:
            gcs.hello()
            gcs.set_mode("GUIDED_NOGPS")
            gcs.arm()
            _wait(lambda: daemon.summary.steps > steps_at_loss + 50, 10.0, "control to resume")
        finally:
            gcs.close()
        summary = flight.stop()
    texts = [e.text for e in summary.events]
    assert any("link lost" in t for t in texts) and any("link back" in t for t in texts)


def test_mode_change_from_ground_station_hands_back_at_once(tmp_path: Path) -> None:
    with sitl_flight(tmp_path) as flight:
        daemon = _flying(flight, tmp_path, min_steps=200)
        gcs = GroundStation(flight.gcs_port)
        try:
            gcs.hello()
            gcs.set_mode("ALT_HOLD")
            gcs.wait_for(lambda hb: hb.custom_mode == 2)
            _wait(lambda: daemon.phase is Phase.HANDED_BACK, 2.0, "hand-back")
            time.sleep(0.5)
            still = gcs.wait_for(lambda hb: True).custom_mode
            assert still == 2, "the daemon does not fight the pilot's mode"
            # The vehicle routes the companion's STATUSTEXT to the ground station, as ArduPilot does.
            component, _ = gcs.wait_for_text("a2cpid: handing back: pilot took control")  # first chunk
            assert component == 191
        finally:
            gcs.close()
        summary = flight.stop()
    (handback,) = [e for e in summary.events if "pilot took control" in e.text]
    assert "ALT_HOLD" in handback.text
    # Not one command after the heartbeat that announced the new mode.
    stop_event = [e for e in summary.events if "daemon stopping" in e.text]
    assert not stop_event, "already handed back: stopping needs no second hand-back"
    assert summary.steps == handback.steps


def test_the_pilot_selecting_the_mode_again_gives_control_back(tmp_path: Path) -> None:
    with sitl_flight(tmp_path) as flight:
        daemon = _flying(flight, tmp_path, min_steps=100)
        gcs = GroundStation(flight.gcs_port)
        try:
            gcs.hello()
            gcs.set_mode("ALT_HOLD")
            _wait(lambda: daemon.phase is Phase.HANDED_BACK, 2.0, "hand-back")
            steps_at_handback = daemon.summary.steps
            gcs.set_mode("GUIDED_NOGPS")
            _wait(lambda: daemon.phase is Phase.ACTIVE, 3.0, "the daemon to take control again")
            _wait(lambda: daemon.summary.steps > steps_at_handback + 50, 5.0, "commands again")
        finally:
            gcs.close()
        summary = flight.stop()
    texts = [e.text for e in summary.events]
    assert texts.count("a2cpid: taking control") == 2


def test_an_ssh_hang_up_hands_back_and_saves_like_sigterm(tmp_path: Path) -> None:
    """The daemon's terminal goes away (its pty closed, then SIGHUP, as when an SSH session drops):
    it still hands back, saves and exits 0, although nothing it prints can reach a terminal now."""
    import os
    import pty

    state = tmp_path / "learner.a2s"
    master, slave = pty.openpty()
    with sitl_flight(tmp_path, "--lockstep") as flight:
        command = [sys.executable, "-m", "a2cpid_mav", "run", "--connect", flight.sitl.companion_url, "--arm"]
        command += ["--state", str(state), "--log-dir", str(tmp_path / "logs")]  # not --quiet: it prints
        daemon = subprocess.Popen(command, stdin=slave, stdout=slave, stderr=slave)
        os.close(slave)
        _wait(lambda: any((tmp_path / "logs").glob("steps-*.csv")), 20.0, "the daemon to take control")
        time.sleep(1.0)
        os.close(master)  # the terminal is gone: a write to it now fails
        time.sleep(2.5)  # status lines are printed meanwhile, before any SIGHUP: they must not kill it
        daemon.send_signal(signal.SIGHUP)
        assert daemon.wait(timeout=20) == 0
        gcs = GroundStation(flight.gcs_port)
        try:
            gcs.hello()
            assert gcs.wait_for(lambda hb: True).custom_mode == 2, "handed back to ALT_HOLD"
        finally:
            gcs.close()
    assert load_state(state).steps > 50


def test_sigterms_in_quick_succession_still_end_the_run_with_exit_0(tmp_path: Path) -> None:
    """A burst of SIGTERMs (kill twice, a service manager): the first stops the run the orderly way, the
    later ones, even during interpreter shutdown, do not turn that clean exit into a kill (143)."""
    state = tmp_path / "learner.a2s"
    with sitl_flight(tmp_path, "--lockstep") as flight:
        daemon = _run_cli(flight.sitl.companion_url, state, tmp_path / "logs")
        _wait(lambda: any((tmp_path / "logs").glob("steps-*.csv")), 20.0, "the daemon to take control")
        time.sleep(0.5)
        sigterm_until_exit(daemon, 20.0)
        _, err = daemon.communicate(timeout=20)
        assert daemon.returncode == 0, err.decode()[-400:]
        assert b"handing back: daemon stopping" in err
    assert load_state(state).steps > 0


def test_control_resumed_after_a_link_loss_keeps_the_reference_where_it_was(tmp_path: Path) -> None:
    """The vehicle freezes (SIGSTOP) long enough for a link loss, then comes back armed in the daemon's
    mode: control resumes on the same origin, so the hover is still 1 m over the take-off point, not
    1 m over wherever the vehicle was when the link came back (a flapping link would staircase up)."""
    with sitl_flight(tmp_path) as flight:
        daemon = _flying(flight, tmp_path, min_steps=300)
        os.kill(flight.sitl.process.pid, signal.SIGSTOP)
        try:
            _wait(lambda: daemon.phase is Phase.LINK_LOST, 5.0, "link loss detection")
        finally:
            os.kill(flight.sitl.process.pid, signal.SIGCONT)
        steps_at_loss = daemon.summary.steps
        _wait(lambda: daemon.summary.steps > steps_at_loss + 200, 15.0, "control to resume")
        summary = flight.stop()
    assert sum("taking control" in e.text for e in summary.events) == 2
    assert summary.step_log_path is not None
    z_ref = read_step_log(summary.step_log_path)["z_ref"]
    assert np.ptp(z_ref) < 1e-9 and abs(z_ref[0] - 1.0) < 0.05, (
        f"z_ref from {z_ref.min():.2f} to {z_ref.max():.2f}"
    )


def test_a_network_drop_out_of_our_sends_is_a_lost_link_and_control_resumes(tmp_path: Path) -> None:
    """The vehicle is heard all along, but none of our sends goes out for a while: no exit 4 (as
    before), a lost link after link.telemetry_timeout_s, and control again once sends go out."""
    with sitl_flight(tmp_path) as flight:
        daemon = _flying(flight, tmp_path, min_steps=150)
        network = refuse_sends(daemon.conn)
        lost_s = _wait(lambda: daemon.phase is Phase.LINK_LOST, 5.0, "the lost link")
        assert lost_s < 1.5
        steps_at_loss = daemon.summary.steps
        time.sleep(1.0)
        assert daemon.summary.steps == steps_at_loss, "no command while the link is down"
        network.refusing = False
        _wait(lambda: daemon.summary.steps > steps_at_loss + 50, 10.0, "control to resume")
        summary = flight.stop()
    assert summary.reason is DaemonExit.STOPPED
    texts = [e.text for e in summary.events]
    (lost,) = [t for t in texts if t.startswith("a2cpid: link lost")]
    assert re.fullmatch(
        r"a2cpid: link lost \(our sends failing for \d\.\d\d s: \[Errno 101\] Network is unreachable\); "
        "not commanding",
        lost,
    ), lost
    back = "a2cpid: link back (heartbeat and telemetry fresh, our sends going out); re-requesting streams"
    assert back in texts
    assert sum("taking control" in t for t in texts) == 2
    assert (
        f"a2cpid: {network.refused} sends to the vehicle failed, the last with "
        "[Errno 101] Network is unreachable" in texts
    )
