"""Tune mode against the lock-step SITL over real UDP: lower rate RMSE, and the originals always come back."""

from __future__ import annotations

import dataclasses
import re
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import pytest
import yaml
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from a2cpid_mav.cli import main
from a2cpid_mav.config import Config
from a2cpid_mav.config.model import TuneConfig
from a2cpid_mav.daemon.connect import open_connection
from a2cpid_mav.gains.backup import read_backup
from a2cpid_mav.mavlink.params import values_match
from a2cpid_mav.sitl_process import free_udp_port, start_sitl
from a2cpid_mav.tune_mode import TuneExit, TuneSession, TuneSummary
from a2cpid_mav.tune_mode.measure import SCENARIO, fly_once
from a2cpid_mav.tune_mode.pilot import ScriptedPilot
from a2cpid_mav.tune_mode.rate_model import gain_params

from ..sitl.mavproxy_session import MavProxy
from .daemon_harness import LossyProxy, refuse_sends, sigterm_until_exit

MAVPROXY = Path(sys.executable).parent / "mavproxy.py"

pytestmark = pytest.mark.slow

# The abort tests need gains already moved when they abort: without the performance guard, which holds
# an axis at its originals until its first excited 3 s window has been measured.
UNGUARDED = TuneConfig(guard_window_s=0.0)


def test_tune_mode_lowers_roll_and_pitch_rate_rmse_and_restores_on_sigterm() -> None:
    # Seed 1. The tune flight is paced by wall time (the writes land at vehicle times that depend on the
    # machine), and where the guard distrusts an axis it ends near its originals: in repeated runs roll
    # went -6 % to -21 % and pitch -20 % to -22 %. So: roll and pitch together at least 5 % lower, no axis
    # more than 5 % worse (the bound), rather than each axis lower on this one seed.
    base = fly_once(1, tune=False, duration_s=30.0, speed=3.0)
    tuned = fly_once(1, tune=True, duration_s=30.0, speed=3.0)
    assert tuned["tuner_exit"] == 0, tuned["tuner"]
    assert tuned["restored"], "after SIGTERM every ATC_RAT gain reads back equal to its original"
    assert "tuned_gains" in tuned and tuned["tuned_gains"]["ATC_RAT_PIT_P"] != pytest.approx(0.135)
    b, t = base["rmse"], tuned["rmse"]
    assert t[0] + t[1] < 0.95 * (b[0] + b[1]), (b, t)
    assert all(tk <= 1.05 * bk for bk, tk in zip(b, t, strict=True)), (b, t)


@dataclasses.dataclass
class _Run:
    pilot: ScriptedPilot
    session: TuneSession
    originals: dict[str, float]
    thread: threading.Thread
    errors: list[BaseException]

    def summary(self) -> TuneSummary:
        self.thread.join(60.0)
        assert not self.thread.is_alive(), "the session did not finish"
        if self.errors:
            raise self.errors[0]
        return self.session.summary

    def read_back(self) -> dict[str, float]:
        return {n: self.pilot.read_param(n) for n in gain_params()}


@contextmanager
def _tune_flight(
    tmp_path: Path, tune: TuneConfig, *, proxy_drop: Any = None, extra_out: Sequence[str] = ()
) -> Iterator[_Run]:
    scenario = tmp_path / "scenario.yaml"
    scenario.write_text(SCENARIO.read_text())
    gcs_port, companion_port = free_udp_port(), free_udp_port()
    proxy = LossyProxy(companion_port, proxy_drop) if proxy_drop is not None else None
    sitl = start_sitl(
        port=proxy.port if proxy is not None else companion_port,
        params_path=tmp_path / "eeprom.params",
        extra_args=[
            "--lockstep",
            "--scenario",
            str(scenario),
            "--out",
            f"udpin:127.0.0.1:{gcs_port}",
            *(arg for url in extra_out for arg in ("--out", url)),
        ],
    )
    config = dataclasses.replace(
        Config(),
        tune=dataclasses.replace(tune, backup_dir=str(tmp_path)),
        link=dataclasses.replace(
            Config().link,
            connect=f"udpin:127.0.0.1:{companion_port}",
            heartbeat_timeout_s=3.0,  # lock-step heartbeats are 1 Hz of wall time, late on a loaded machine
            telemetry_timeout_s=1.0,
        ),
    )
    pilot = ScriptedPilot(gcs_port)
    connection = open_connection(config, None)
    session = TuneSession(config, connection, out=None)
    errors: list[BaseException] = []

    def target() -> None:
        try:
            session.run()
        except BaseException as err:  # reported by summary()
            errors.append(err)

    thread = threading.Thread(target=target, daemon=True)
    try:
        pilot.hello()
        originals = {n: pilot.read_param(n) for n in gain_params()}
        thread.start()
        deadline = time.monotonic() + 20.0
        while int(pilot.read_param("GCS_PID_MASK")) != 7:  # the tuner has backed up and enabled PID_TUNING
            assert time.monotonic() < deadline and thread.is_alive(), errors
        time.sleep(0.3)
        pilot.prepare()
        yield _Run(pilot, session, originals, thread, errors)
    finally:
        session.request_stop()
        thread.join(30.0)
        connection.close()
        pilot.close()
        if proxy is not None:
            proxy.close()
        sitl.stop()


def _assert_restored(run: _Run, summary: TuneSummary) -> None:
    assert summary.restored
    assert summary.writes > 0 and summary.final_gains != run.originals, "the tuner had changed gains"
    back = run.read_back()
    assert all(values_match(run.originals[n], back[n]) for n in back), (run.originals, back)
    assert summary.backup_path is not None and summary.backup_path.exists()


def test_duration_stop_restores_and_writes_a_reviewable_tuned_file_that_push_applies(tmp_path: Path) -> None:
    push_port = free_udp_port()  # a third SITL output, for the `gains push` command line
    with _tune_flight(tmp_path, UNGUARDED, extra_out=[f"udpout:127.0.0.1:{push_port}"]) as run:
        run.pilot.fly(12.0)
        run.session.request_stop()
        summary = run.summary()
        _assert_restored(run, summary)
        assert summary.reason is TuneExit.STOPPED
        assert summary.tuned_path is not None
        tuned = {p["name"]: p["value"] for p in yaml.safe_load(summary.tuned_path.read_text())["params"]}
        assert tuned["ATC_RAT_RLL_P"] == pytest.approx(summary.final_gains["ATC_RAT_RLL_P"])
        # Keeping them is an explicit, reviewed push of that file: refused while armed, then allowed.
        url = f"udpin:127.0.0.1:{push_port}"
        push = ["gains", "push", "--connect", url, "--tuned", str(summary.tuned_path), "--yes"]
        push += ["--backup-dir", str(tmp_path / "push"), "--max-change", "100"]
        assert main(push) == 7, "refused: the vehicle is armed"
        assert run.read_back() == pytest.approx(run.originals)
        assert main([*push, "--allow-armed"]) == 0
        back = run.read_back()
        assert back == pytest.approx({n: tuned[n] for n in back}) and back != run.originals


def test_link_loss_restores_as_soon_as_the_link_is_back(tmp_path: Path) -> None:
    cut = threading.Event()
    with _tune_flight(tmp_path, UNGUARDED, proxy_drop=lambda _msg: cut.is_set()) as run:
        run.pilot.fly(8.0)
        cut.set()  # nothing from the vehicle reaches the tuner: its restore sets get no echo
        run.pilot.fly(6.0)
        assert run.thread.is_alive(), (run.errors, run.session.summary)
        cut.clear()
        run.pilot.fly(2.0)
        summary = run.summary()
        assert summary.reason is TuneExit.LINK_LOST
        _assert_restored(run, summary)
        assert summary.tuned_path is None, "no tuned-gains file after an abort"


def test_a_network_drop_out_of_our_sends_aborts_and_restores_once_they_go_out(tmp_path: Path) -> None:
    with _tune_flight(tmp_path, UNGUARDED) as run:
        run.pilot.fly(8.0)
        network = refuse_sends(run.session.conn)  # the vehicle is heard, but hears nothing of the tuner
        run.pilot.fly(3.0)
        assert run.thread.is_alive(), (run.errors, run.session.summary)
        network.refusing = False
        run.pilot.fly(2.0)
        summary = run.summary()
        # Whichever comes first: a write of the tuner's that nothing confirmed ("... 4 of our sends
        # failed, the last with [Errno 101] Network is unreachable"), or the lost link (our sends failing
        # or, on a loaded machine, the lock-step vehicle's telemetry late behind its pilot).
        assert summary.reason in (TuneExit.LINK_LOST, TuneExit.ABNORMAL), summary.detail
        if summary.reason is TuneExit.ABNORMAL:
            assert "Network is unreachable" in summary.detail, summary.detail
        _assert_restored(run, summary)
    assert network.refused > 0


def test_pilot_mode_change_aborts_and_restores(tmp_path: Path) -> None:
    with _tune_flight(tmp_path, UNGUARDED) as run:
        run.pilot.fly(8.0)
        run.pilot.set_mode("ALT_HOLD")
        run.pilot.fly(1.0)
        summary = run.summary()
        assert summary.reason is TuneExit.PILOT and "mode" in summary.detail
        _assert_restored(run, summary)


def test_autotune_off_from_the_ground_station_aborts_and_restores(tmp_path: Path) -> None:
    # The pilot's ground station sends DO_AUTOTUNE_ENABLE 0 to the companion (1/191) on its own link; the
    # SITL routes it to the companion's output, as ArduPilot's MAVLink routing does.
    with _tune_flight(tmp_path, UNGUARDED) as run:
        run.pilot.fly(8.0)
        assert run.thread.is_alive() and run.session.summary.writes > 0, "tuning was changing gains"
        autotune = mavlink2.MAV_CMD_DO_AUTOTUNE_ENABLE
        run.pilot.conn.send(mavlink2.MAVLink_command_long_message(1, 191, autotune, 0, *[0.0] * 7))
        run.pilot.fly(3.0, stop=lambda _t: not run.thread.is_alive())
        summary = run.summary()
        assert summary.reason is TuneExit.PILOT and "DO_AUTOTUNE_ENABLE 0" in summary.detail
        _assert_restored(run, summary)


def test_attitude_error_limit_aborts_and_restores(tmp_path: Path) -> None:
    # 3 deg: the square path's first 10 degree tilt step passes it before the vehicle has followed.
    tune = dataclasses.replace(UNGUARDED, max_attitude_error_rad=0.05)
    with _tune_flight(tmp_path, tune) as run:
        run.pilot.fly(10.0, stop=lambda _t: not run.thread.is_alive())
        summary = run.summary()
        assert summary.reason is TuneExit.ABNORMAL and "attitude" in summary.detail, summary.detail
        _assert_restored(run, summary)


def test_non_finite_learner_state_aborts_and_restores(tmp_path: Path) -> None:
    with _tune_flight(tmp_path, UNGUARDED) as run:
        run.pilot.fly(8.0)
        tuner = run.session.tuner
        assert tuner is not None and run.session.summary.writes > 0, "tuning was changing gains"
        tuner.controller.learner.params[0, 0] = float("nan")  # what a diverged update would leave
        run.pilot.fly(3.0, stop=lambda _t: not run.thread.is_alive())
        summary = run.summary()
        assert summary.reason is TuneExit.ABNORMAL and "non-finite" in summary.detail, summary.detail
        _assert_restored(run, summary)


def test_oscillation_limit_aborts_and_restores(tmp_path: Path) -> None:
    # A limit that the square path's first 10 degree step passes: the abort path, gains already moved.
    with _tune_flight(tmp_path, dataclasses.replace(UNGUARDED, max_error_slew_rad_s2=1.5)) as run:
        run.pilot.fly(10.0, stop=lambda _t: not run.thread.is_alive())
        summary = run.summary()
        assert summary.reason is TuneExit.ABNORMAL and "oscillation" in summary.detail
        _assert_restored(run, summary)


def test_rc_switch_from_mavproxy_aborts_and_restores(tmp_path: Path) -> None:
    # Three SITL outputs: the tuner (companion), the scripted pilot (it drives lock-step time) and
    # MAVProxy, a real ground station, whose 'rc 7 2000' sends RC_CHANNELS_OVERRIDE at 10 Hz.
    assert MAVPROXY.exists(), "MAVProxy is not installed (scripts/check installs it)"
    mp_port = free_udp_port()
    tune = dataclasses.replace(UNGUARDED, abort_rc_channel=7)
    with _tune_flight(tmp_path, tune, extra_out=[f"udpout:127.0.0.1:{mp_port}"]) as run:
        mavproxy = MavProxy(str(MAVPROXY), mp_port, tmp_path, "rc")
        try:
            mavproxy.expect("Detected vehicle 1:1", 20.0)
            run.pilot.fly(8.0)
            summary = run.session.summary
            assert run.thread.is_alive(), f"the session ended early: {summary.reason} {summary.detail}"
            assert summary.writes > 0, "tuning was changing gains"
            moved = {n: v for n, v in run.read_back().items() if not values_match(run.originals[n], v)}
            assert moved, "some gain on the vehicle differed from its original before the flip"
            mavproxy.cmd("rc 7 2000")
            run.pilot.fly(5.0, stop=lambda _t: not run.thread.is_alive())
            summary = run.summary()
        finally:
            mavproxy.close()
        assert summary.reason is TuneExit.PILOT and "RC switch: channel 7 at 2000" in summary.detail
        _assert_restored(run, summary)
        assert summary.tuned_path is None, "no tuned-gains file after an abort"


def test_a_gain_set_back_by_the_ground_station_stops_tuning_and_restores(tmp_path: Path) -> None:
    # The SITL sends the PARAM_VALUE of the ground station's set to every output, the tuner's included.
    with _tune_flight(tmp_path, UNGUARDED) as run:
        run.pilot.fly(8.0)
        assert run.thread.is_alive() and run.session.summary.writes > 0, "tuning was changing gains"
        moved = sorted(n for n, v in run.read_back().items() if not values_match(run.originals[n], v))
        assert moved, "some gain on the vehicle differed from its original"
        name = moved[0]
        run.pilot.set_param(name, run.originals[name], mavlink2.MAV_PARAM_TYPE_REAL32)
        run.pilot.fly(3.0, stop=lambda _t: not run.thread.is_alive())
        summary = run.summary()
        assert summary.reason is TuneExit.ABNORMAL, summary.detail
        assert f"{name} changed by someone else" in summary.detail
        assert f"the vehicle reports {run.originals[name]:.6g}" in summary.detail
        _assert_restored(run, summary)
        assert summary.tuned_path is None, "no tuned-gains file of values that did not fly"


@contextmanager
def _vehicle(tmp_path: Path) -> Iterator[tuple[ScriptedPilot, Callable[[], subprocess.Popen[bytes]]]]:
    """The lock-step SITL with the scripted pilot, and a starter of ``a2cpid-mav run --mode tune``
    processes on its companion output (backups in ``tmp_path``)."""
    scenario = tmp_path / "scenario.yaml"
    scenario.write_text(SCENARIO.read_text())
    gcs_port = free_udp_port()
    sitl = start_sitl(
        params_path=tmp_path / "eeprom.params",
        extra_args=["--lockstep", "--scenario", str(scenario), "--out", f"udpin:127.0.0.1:{gcs_port}"],
    )
    config = tmp_path / "tune.yaml"
    config.write_text(
        yaml.safe_dump(
            {
                "tune": {"backup_dir": str(tmp_path), "guard_window_s": 0.0},
                "link": {"heartbeat_timeout_s": 3.0, "telemetry_timeout_s": 1.0},
            }
        )
    )
    command = [sys.executable, "-m", "a2cpid_mav", "run", "--mode", "tune", "--quiet"]
    command += ["--connect", sitl.companion_url, "--config", str(config)]
    started: list[subprocess.Popen[bytes]] = []

    def start_tuner() -> subprocess.Popen[bytes]:
        started.append(subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.PIPE))
        return started[-1]

    pilot = ScriptedPilot(gcs_port)
    try:
        pilot.hello()
        yield pilot, start_tuner
    finally:
        for tuner in started:
            if tuner.poll() is None:
                tuner.kill()
                tuner.wait()
        pilot.close()
        sitl.stop()


def _wait_until_tuning(pilot: ScriptedPilot, tuner: subprocess.Popen[bytes]) -> None:
    """Until the tuner has backed up and enabled PID_TUNING (GCS_PID_MASK reads 7)."""
    deadline = time.monotonic() + 20.0
    while int(pilot.read_param("GCS_PID_MASK")) != 7:
        assert tuner.poll() is None, tuner.communicate()[1].decode()[-400:]
        assert time.monotonic() < deadline, "the tuner never enabled PID_TUNING"
        time.sleep(0.1)
    time.sleep(0.3)  # its stream requests follow the mask


def test_sigterms_in_quick_succession_end_with_exit_0_after_the_restore(tmp_path: Path) -> None:
    # A second SIGTERM ~30 ms after the first used to land after the restore, once interpreter
    # shutdown had put SIG_DFL back, and ended the process with -15 (exit 143). A burst covers it all.
    with _vehicle(tmp_path) as (pilot, start_tuner):
        originals = {n: pilot.read_param(n) for n in gain_params()}
        tuner = start_tuner()
        _wait_until_tuning(pilot, tuner)
        pilot.prepare()
        pilot.fly(6.0)
        sigterm_until_exit(tuner, 30.0)
        stdout, stderr = tuner.communicate(timeout=30)
        assert tuner.returncode == 0, (tuner.returncode, stdout.decode(), stderr.decode()[-400:])
        assert "original gains restored and verified" in stdout.decode()
        back = {n: pilot.read_param(n) for n in gain_params()}
        assert all(values_match(originals[n], back[n]) for n in originals), (originals, back)


def test_after_a_killed_tune_the_next_refuses_until_the_backup_is_reverted(tmp_path: Path) -> None:
    with _vehicle(tmp_path) as (pilot, start_tuner):
        originals = {n: pilot.read_param(n) for n in [*gain_params(), "GCS_PID_MASK"]}
        killed = start_tuner()
        _wait_until_tuning(pilot, killed)
        pilot.prepare()
        pilot.fly(8.0)
        killed.kill()  # SIGKILL: no restore
        killed.wait()
        half_tuned = {n: pilot.read_param(n) for n in originals}
        assert half_tuned != pytest.approx(originals), "the killed tuner had left gains changed"
        (backup,) = tmp_path.glob("gains-backup-sys1-tune-*.yaml")

        refused = start_tuner()
        _stdout, stderr = refused.communicate(timeout=30)
        assert refused.returncode == 2, stderr.decode()
        assert {n: pilot.read_param(n) for n in originals} == half_tuned, "the refusal changed nothing"
        assert list(tmp_path.glob("gains-backup-sys1-tune-*.yaml")) == [backup]
        found = re.search(r"a2cpid-mav (gains revert --connect \S+ --backup \S+)", stderr.decode())
        assert found is not None and found.group(1).endswith(f"--backup {backup}"), stderr.decode()

        # The command it names, run as it is (plus the answers a script gives: the vehicle is in flight).
        revert = [*found.group(1).split(), "--yes", "--allow-armed", "--backup-dir", str(tmp_path / "revert")]
        assert main(revert) == 0
        assert {n: pilot.read_param(n) for n in originals} == pytest.approx(originals)

        again = start_tuner()  # the vehicle holds the backup's values again: it starts
        _wait_until_tuning(pilot, again)
        again.send_signal(signal.SIGTERM)
        _stdout, stderr = again.communicate(timeout=30)
        assert again.returncode == 0, stderr.decode()[-400:]
        assert read_backup(backup).finished, "marked finished by the revert (the next tune found it so)"
        assert {n: pilot.read_param(n) for n in originals} == pytest.approx(originals)
