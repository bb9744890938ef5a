"""gains push over a lossy link (a relay that drops PARAM_VALUE messages), refusals, dry run, rollback.

The SITL sends to a :class:`LossyProxy`, which relays to the companion (the CLI under test); a ground
station on a second SITL output, which loses nothing, reads back what the vehicle really holds.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import pytest
import yaml

from a2cpid_mav.cli import main
from a2cpid_mav.gains.profile import PROFILE_DIR
from a2cpid_mav.sitl_process import free_udp_port, start_sitl

from .daemon_harness import GroundStation, LossyProxy, read_param

pytestmark = pytest.mark.slow

NAMES = ("ATC_ANG_RLL_P", "ATC_ANG_PIT_P", "ATC_ANG_YAW_P")
GAINS = (
    "mode: rates\nroll: {kp: 5.0, ki: 0, kd: 0}\npitch: {kp: 4.0, ki: 0, kd: 0}\n"
    "yaw: {kp: 3.0, ki: 0, kd: 0}\n"
)


@contextmanager
def lossy_vehicle(
    tmp_path: Path, drop: Any, on_uplink: Any = None
) -> Iterator[tuple[str, LossyProxy, GroundStation]]:
    companion_port, gcs_port = free_udp_port(), free_udp_port()
    proxy = LossyProxy(companion_port, drop, on_uplink)
    sitl = start_sitl(
        port=proxy.port,
        params_path=tmp_path / "eeprom.params",
        extra_args=["--out", f"udpin:127.0.0.1:{gcs_port}", "--lockstep"],
        stderr_path=tmp_path / "sitl.err",
    )
    gcs = GroundStation(gcs_port)
    try:
        gcs.hello()
        yield f"udpin:127.0.0.1:{companion_port}", proxy, gcs
    finally:
        gcs.close()
        sitl.stop()
        proxy.close()


def _profile(tmp_path: Path, **changes: Any) -> Path:
    """The ArduPilot profile with short timeouts (and any other change), so lost answers cost little time."""
    data = yaml.safe_load((PROFILE_DIR / "ardupilot.yaml").read_text())
    data["params"] = {"timeout_s": 0.2, "retries": 3, "probe_timeout_s": 0.2}
    for dotted, value in changes.items():
        node = data
        *parents, leaf = dotted.split("__")
        for p in parents:
            node = node[p]
        node[leaf] = value
    path = tmp_path / "profile.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


def _push(url: str, tmp_path: Path, profile: Path, *extra: str, gains: str = GAINS) -> int:
    (tmp_path / "gains.yaml").write_text(gains)
    argv = [
        "gains",
        "push",
        "--connect",
        url,
        "--profile",
        str(profile),
        "--from",
        str(tmp_path / "gains.yaml"),
    ]
    return main([*argv, "--backup-dir", str(tmp_path / "backups"), "--yes", *extra])


def _values(gcs: GroundStation) -> list[float]:
    return [read_param(gcs, name) for name in NAMES]


def test_dropped_echoes_are_retried_and_the_push_succeeds(tmp_path: Path) -> None:
    count = [0]

    def every_other_param_value(msg: Any) -> bool:
        if msg.get_type() != "PARAM_VALUE":
            return False
        count[0] += 1
        return count[0] % 2 == 1

    with lossy_vehicle(tmp_path, every_other_param_value) as (url, proxy, gcs):
        assert _push(url, tmp_path, _profile(tmp_path)) == 0
        assert proxy.dropped >= 3
        assert _values(gcs) == pytest.approx([5.0, 4.0, 3.0])


def test_all_echoes_lost_everything_changed_is_restored_and_the_exit_code_says_so(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    setting = [False]

    def after_first_set(msg: Any) -> bool:
        return setting[0] and msg.get_type() == "PARAM_VALUE"

    def watch(msg: Any) -> None:
        if msg.get_type() == "PARAM_SET":
            setting[0] = True

    with lossy_vehicle(tmp_path, after_first_set, watch) as (url, proxy, gcs):
        original = _values(gcs)
        code = _push(url, tmp_path, _profile(tmp_path))
        err = capsys.readouterr().err
        # The restore was sent but, with every answer lost, cannot be confirmed: exit 9, not 0 or 8.
        assert code == 9, err
        assert "NOT confirmed restored" in err and "gains revert" in err
        assert proxy.dropped > 0
        assert _values(gcs) == original  # the vehicle really holds the old values again


def test_vehicle_refusal_mid_push_rolls_back_verified(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    # The profile allows more than the vehicle accepts (SITL ATC_ANG_*_P range 0.5..40): pitch is refused.
    profile = _profile(tmp_path, rates__pitch__angle_p__max=100.0)
    gains = "mode: rates\nroll: {kp: 5.0, ki: 0, kd: 0}\npitch: {kp: 60.0, ki: 0, kd: 0}\n"
    with lossy_vehicle(tmp_path, lambda msg: False) as (url, _proxy, gcs):
        original = _values(gcs)
        assert _push(url, tmp_path, profile, "--max-change", "5000", gains=gains) == 8
        err = capsys.readouterr().err
        assert "ATC_ANG_PIT_P" in err and "refused" in err
        assert "restored and verified: ATC_ANG_PIT_P, ATC_ANG_RLL_P" in err
        assert _values(gcs) == original


def test_dry_run_bounds_nan_and_max_step_change_nothing(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    with lossy_vehicle(tmp_path, lambda msg: False) as (url, _proxy, gcs):
        original = _values(gcs)
        profile = _profile(tmp_path)
        assert _push(url, tmp_path, profile, "--dry-run") == 0
        assert "dry run" in capsys.readouterr().out
        cases = [
            ("mode: rates\nroll: {kp: 9.0, ki: 0, kd: 0}\n", "maximum step 50"),
            ("mode: rates\nroll: {kp: 0.1, ki: 0, kd: 0}\n", "outside the profile bounds"),
            ("mode: torque\nroll: {kp: 0.5, ki: 0, kd: 0.0}\n", "non-finite"),
        ]
        for gains, reason in cases:
            assert (
                _push(url, tmp_path, profile, "--max-change", "60" if "0.1" in gains else "50", gains=gains)
                == 7
            )
            assert reason in capsys.readouterr().err
        assert _values(gcs) == original
        assert not (tmp_path / "backups").exists() or not list((tmp_path / "backups").iterdir())


class PitchEchoesLost:
    """A relay's ``drop`` and ``on_uplink``: once ATC_ANG_PIT_P's set was sent, its echoes are lost (the
    vehicle applies it, the push keeps retrying it) until :attr:`dropping` is cleared."""

    def __init__(self) -> None:
        self.pitch_set = False
        self.dropping = True

    def drop(self, msg: Any) -> bool:
        is_pitch = msg.get_type() == "PARAM_VALUE" and msg.param_id == "ATC_ANG_PIT_P"
        return bool(is_pitch and self.pitch_set and self.dropping)

    def watch(self, msg: Any) -> None:
        if msg.get_type() == "PARAM_SET" and msg.param_id == "ATC_ANG_PIT_P":
            self.pitch_set = True


def _push_retrying_pitch(url: str, tmp_path: Path) -> subprocess.Popen[str]:
    """A ``gains push`` process of :data:`GAINS`, returned once ATC_ANG_RLL_P is set and confirmed and
    ATC_ANG_PIT_P's set is retrying (0.5 s timeout, 6 retries: 3.5 s in all)."""
    (tmp_path / "gains.yaml").write_text(GAINS)
    profile = _profile(tmp_path)
    data = yaml.safe_load(profile.read_text()) | {"params": {"timeout_s": 0.5, "retries": 6}}
    profile.write_text(yaml.safe_dump(data))
    argv = ["gains", "push", "--connect", url, "--profile", str(profile), "--yes"]
    argv += ["--from", str(tmp_path / "gains.yaml"), "--backup-dir", str(tmp_path / "backups")]
    push = subprocess.Popen(
        [sys.executable, "-m", "a2cpid_mav", *argv],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=dict(os.environ, PYTHONUNBUFFERED="1"),
    )
    assert push.stdout is not None
    for line in push.stdout:
        if line.startswith("set ATC_ANG_RLL_P"):
            break
    time.sleep(0.3)
    return push


@pytest.mark.parametrize(
    "sig", [signal.SIGINT, signal.SIGTERM, signal.SIGHUP], ids=["ctrl-c", "sigterm", "ssh-hang-up"]
)
def test_a_signal_mid_push_restores_what_was_set_and_says_so(tmp_path: Path, sig: signal.Signals) -> None:
    # ATC_ANG_RLL_P is set and confirmed; ATC_ANG_PIT_P's echoes are lost (its set keeps retrying), and
    # then the user presses Ctrl-C (or the process is sent SIGTERM). The echoes come back for the restore.
    lost = PitchEchoesLost()
    with lossy_vehicle(tmp_path, lost.drop, lost.watch) as (url, _proxy, gcs):
        original = _values(gcs)
        push = _push_retrying_pitch(url, tmp_path)
        push.send_signal(sig)
        lost.dropping = False
        _out, err = push.communicate(timeout=20.0)
        name = "Ctrl-C (SIGINT)" if sig == signal.SIGINT else sig.name
        assert push.returncode == 8, err
        assert f"interrupted by {name} at ATC_ANG_PIT_P" in err
        assert "restored and verified: ATC_ANG_PIT_P, ATC_ANG_RLL_P" in err and "backup:" in err
        assert _values(gcs) == original


def test_a_push_killed_mid_way_blocks_the_next_push_until_its_backup_is_reverted(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    # SIGKILL while ATC_ANG_PIT_P's set retries: nothing restores. The next push would back up the
    # half-applied values as "originals"; it is refused, naming the backup and the command to revert it.
    lost = PitchEchoesLost()
    with lossy_vehicle(tmp_path, lost.drop, lost.watch) as (url, _proxy, gcs):
        original = _values(gcs)
        push = _push_retrying_pitch(url, tmp_path)
        push.kill()
        push.communicate(timeout=20.0)
        lost.dropping = False
        assert push.returncode == -signal.SIGKILL
        half_applied = _values(gcs)
        assert half_applied == pytest.approx([5.0, 4.0, original[2]])
        backups = tmp_path / "backups"
        (backup,) = backups.iterdir()
        profile = tmp_path / "profile.yaml"

        assert _push(url, tmp_path, profile) == 7
        err = capsys.readouterr().err
        assert f"unfinished backup(s) of system 1 in {backups}: {backup}" in err
        assert f"a2cpid-mav gains revert --connect {url} --backup {backup}" in err
        assert _values(gcs) == half_applied and list(backups.iterdir()) == [backup]

        revert = ["gains", "revert", "--connect", url, "--backup", str(backup), "--yes"]
        assert main([*revert, "--backup-dir", str(backups)]) == 0
        assert f"{backup}: marked finished" in capsys.readouterr().out
        assert _values(gcs) == original  # the true originals, not the half-applied values
        assert _push(url, tmp_path, profile) == 0
        assert _values(gcs) == pytest.approx([5.0, 4.0, 3.0])
