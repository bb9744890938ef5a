"""``gains push`` / ``revert`` through the CLI against an in-memory vehicle (real MAVLink framing): Ctrl-C
and SIGTERM mid-push restore what was set, arming during the prompt refuses, a tune result is not a
backup, an unusable --backup-dir is told before anything is read, --allow-remote reaches the transport,
nothing to change is no refusal while armed (a change, dry run included, is)."""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import os
import signal
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from types import FrameType

import pytest

from a2cpid_mav.cli import _parser, main
from a2cpid_mav.errors import ConfigError
from a2cpid_mav.gains.backup import Backup, BackupParam, default_backup_path, read_backup, write_backup
from a2cpid_mav.gains.session import TUNE_RESULT
from a2cpid_mav.tune_mode.restore import write_param_file

from .fakes import MemoryVehicle

ANGLE_P = {"ATC_ANG_RLL_P": 4.5, "ATC_ANG_PIT_P": 4.5, "ATC_ANG_YAW_P": 4.5}
ROLL_PITCH = "mode: rates\nroll: {kp: 5.0, ki: 0, kd: 0}\npitch: {kp: 4.0, ki: 0, kd: 0}\n"


@pytest.fixture
def vehicle(monkeypatch: pytest.MonkeyPatch) -> Iterator[MemoryVehicle]:
    """The vehicle every ``--connect`` URL reaches in these tests."""
    with MemoryVehicle(ANGLE_P) as v:
        monkeypatch.setattr("a2cpid_mav.transport.open_transport", lambda url, **_kw: v.near)
        yield v


@contextlib.contextmanager
def _a_vehicle_per_connect(
    monkeypatch: pytest.MonkeyPatch, new_vehicle: Callable[[], MemoryVehicle]
) -> Iterator[list[MemoryVehicle]]:
    """Each ``--connect`` reaches a vehicle of its own, ``new_vehicle()`` (a command closes its link);
    the list holds every one reached so far, all stopped at the end."""
    reached: list[MemoryVehicle] = []

    def open_transport(_url: str, **_kw: object) -> object:
        reached.append(new_vehicle().__enter__())
        return reached[-1].near

    monkeypatch.setattr("a2cpid_mav.transport.open_transport", open_transport)
    try:
        yield reached
    finally:
        for v in reached:
            v.__exit__()


@pytest.fixture
def armed_vehicles(monkeypatch: pytest.MonkeyPatch) -> Iterator[list[MemoryVehicle]]:
    """A fresh vehicle, armed from its first heartbeat on, for each ``--connect``."""

    def armed() -> MemoryVehicle:
        v = MemoryVehicle(ANGLE_P)
        v.armed = True
        return v

    with _a_vehicle_per_connect(monkeypatch, armed) as reached:
        yield reached


@pytest.fixture
def params(monkeypatch: pytest.MonkeyPatch) -> Iterator[dict[str, float]]:
    """One vehicle's params, reached by several commands in a row: each ``--connect`` gets a fresh
    in-memory link (a command closes its own) to a vehicle holding this same dict."""
    shared = dict(ANGLE_P)

    def holding_shared() -> MemoryVehicle:
        v = MemoryVehicle(shared)
        v.vehicle.params = shared
        return v

    with _a_vehicle_per_connect(monkeypatch, holding_shared):
        yield shared


def _push(tmp_path: Path, gains: str = ROLL_PITCH, *extra: str) -> int:
    (tmp_path / "gains.yaml").write_text(gains)
    argv = ["gains", "push", "--connect", "udpin:127.0.0.1:14540", "--profile", "ardupilot"]
    argv += ["--from", str(tmp_path / "gains.yaml"), "--backup-dir", str(tmp_path / "backups")]
    return main([*argv, "--heartbeat-wait", "2", *extra])


def _interrupt_at_pitch(sig: signal.Signals, again_at_restore: bool = False) -> object:
    """An ``on_set`` that sends ``sig`` to this process while ATC_ANG_PIT_P's set awaits its (lost) echo,
    and, if asked, ``sig`` again while ATC_ANG_RLL_P is being restored."""
    sent = []

    def on_set(_vehicle: MemoryVehicle, name: str, value: float) -> bool:
        if name == "ATC_ANG_PIT_P" and not sent:
            sent.append(name)
            os.kill(os.getpid(), sig)
            return False
        if again_at_restore and name == "ATC_ANG_RLL_P" and value == 4.5:
            os.kill(os.getpid(), sig)
        return True

    return on_set


def test_ctrl_c_mid_push_restores_and_a_second_ctrl_c_does_not_cut_the_restore(
    tmp_path: Path, vehicle: MemoryVehicle, capsys: pytest.CaptureFixture[str]
) -> None:
    vehicle.on_set = _interrupt_at_pitch(signal.SIGINT, again_at_restore=True)  # type: ignore[assignment]
    assert _push(tmp_path, ROLL_PITCH, "--yes") == 8
    out, err = capsys.readouterr()
    assert "set ATC_ANG_RLL_P = 5" in out and "SIGINT ignored: restoring" in out
    assert "interrupted by Ctrl-C (SIGINT) at ATC_ANG_PIT_P" in err
    assert "restored and verified: ATC_ANG_PIT_P, ATC_ANG_RLL_P" in err
    (backup,) = (tmp_path / "backups").iterdir()
    assert f"(backup: {backup})" in err
    assert vehicle.vehicle.params == ANGLE_P  # the restore was sent and verified despite the 2nd Ctrl-C
    assert ("ATC_ANG_RLL_P", 4.5) in vehicle.sets


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGHUP], ids=["kill", "ssh-hang-up"])
def test_sigterm_or_sighup_mid_push_takes_the_same_path_and_the_handler_is_put_back(
    tmp_path: Path, vehicle: MemoryVehicle, capsys: pytest.CaptureFixture[str], sig: signal.Signals
) -> None:
    def unhandled(_signum: int, _frame: FrameType | None) -> None:
        raise RuntimeError(f"{sig.name} reached the process's own handler: the push did not handle it")

    previous = signal.signal(sig, unhandled)
    try:
        vehicle.on_set = _interrupt_at_pitch(sig)  # type: ignore[assignment]
        assert _push(tmp_path, ROLL_PITCH, "--yes") == 8
        assert signal.getsignal(sig) is unhandled
    finally:
        signal.signal(sig, previous)
    err = capsys.readouterr().err
    assert f"interrupted by {sig.name} at ATC_ANG_PIT_P" in err and "restored and verified" in err
    assert vehicle.vehicle.params == ANGLE_P


def test_armed_while_the_prompt_waits_refuses_before_any_set(
    tmp_path: Path,
    vehicle: MemoryVehicle,
    monkeypatch: pytest.MonkeyPatch,
    capsys: pytest.CaptureFixture[str],
) -> None:
    def arm_then_answer_yes(_prompt: str) -> bool:
        vehicle.armed = True
        time.sleep(0.35)  # the user takes a while: armed heartbeats arrive, nobody reads them
        return True

    monkeypatch.setattr("a2cpid_mav.gains.cli._confirm", arm_then_answer_yes)
    assert _push(tmp_path, "mode: rates\nroll: {kp: 5.0, ki: 0, kd: 0}\n") == 7
    err = capsys.readouterr().err
    assert "armed while the confirmation was awaited" in err and "nothing changed" in err
    assert vehicle.sets == [] and list((tmp_path / "backups").iterdir()) == []  # no backup either


def test_revert_refuses_a_tune_result(
    tmp_path: Path, vehicle: MemoryVehicle, capsys: pytest.CaptureFixture[str]
) -> None:
    tuned = write_param_file(
        tmp_path / "tuned.yaml", [BackupParam("ATC_ANG_RLL_P", 40.0, 9)], sysid=1, compid=1, url="x",
        reason=TUNE_RESULT,
    )  # fmt: skip
    argv = ["gains", "revert", "--connect", "udpin:127.0.0.1:14540", "--backup", str(tuned), "--yes"]
    assert main([*argv, "--backup-dir", str(tmp_path / "backups"), "--heartbeat-wait", "2"]) == 7
    assert "gains push --tuned" in capsys.readouterr().err
    assert [m for m in vehicle.vehicle.received if m.get_type().startswith("PARAM")] == []
    assert vehicle.vehicle.params == ANGLE_P


def test_an_unusable_backup_dir_is_an_option_error_before_anything_is_read(
    tmp_path: Path, vehicle: MemoryVehicle, capsys: pytest.CaptureFixture[str]
) -> None:
    (tmp_path / "notadir").write_text("")
    (tmp_path / "gains.yaml").write_text(ROLL_PITCH)
    argv = ["gains", "push", "--connect", "udpin:127.0.0.1:14540", "--profile", "ardupilot", "--yes"]
    argv += ["--from", str(tmp_path / "gains.yaml"), "--backup-dir", str(tmp_path / "notadir" / "sub")]
    assert main(argv) == 2
    assert f"--backup-dir {tmp_path / 'notadir' / 'sub'}" in capsys.readouterr().err
    assert vehicle.vehicle.received == []


@pytest.mark.skipif(not Path("/sys").is_dir(), reason="needs /sys, a directory nobody can create files in")
def test_a_backup_dir_that_cannot_be_written_is_refused_before_anything_is_read(
    tmp_path: Path, vehicle: MemoryVehicle, capsys: pytest.CaptureFixture[str]
) -> None:
    # It exists, so nothing had to be made: the question is whether a file can be written there
    # (read-only, no permission, a full disk), asked before the review and its prompt, not after 'y'.
    (tmp_path / "gains.yaml").write_text(ROLL_PITCH)
    argv = ["gains", "push", "--connect", "udpin:127.0.0.1:14540", "--profile", "ardupilot", "--yes"]
    assert main([*argv, "--from", str(tmp_path / "gains.yaml"), "--backup-dir", "/sys"]) == 2
    assert "--backup-dir /sys: cannot write in it: " in capsys.readouterr().err
    assert vehicle.vehicle.received == []


def test_a_backup_that_cannot_be_written_names_the_option(tmp_path: Path) -> None:
    (tmp_path / "notadir").write_text("")
    path = tmp_path / "notadir" / "b.yaml"
    backup = read_backup(write_param_file(tmp_path / "ok.yaml", [BackupParam("A", 1.0, 9)], sysid=1,
                                          compid=1, url="x", reason="push"))  # fmt: skip
    with pytest.raises(ConfigError, match=r"--backup-dir .*notadir: cannot write b\.yaml"):
        write_backup(path, backup)
    with pytest.raises(ConfigError, match=r"tune\.backup_dir"):
        write_param_file(path, backup.params, sysid=1, compid=1, url="x", reason="tune")


def _backup_of(tmp_path: Path, values: dict[str, float]) -> Path:
    params = [BackupParam(name, value, 9) for name, value in values.items()]
    return write_param_file(tmp_path / "backup.yaml", params, sysid=1, compid=1, url="x", reason="push")


def _revert(tmp_path: Path, backup: Path, *extra: str) -> int:
    argv = ["gains", "revert", "--connect", "udpin:127.0.0.1:14540", "--backup", str(backup)]
    return main([*argv, "--backup-dir", str(tmp_path / "backups"), "--heartbeat-wait", "2", *extra])


def _nothing_set(vehicles: list[MemoryVehicle]) -> bool:
    return all(v.sets == [] and v.vehicle.params == ANGLE_P for v in vehicles)


@pytest.mark.parametrize("command", ["push", "revert"])
@pytest.mark.parametrize("allow_remote", [False, True])
def test_allow_remote_reaches_the_transport(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, command: str, allow_remote: bool
) -> None:
    opened: list[dict[str, object]] = []
    with MemoryVehicle(ANGLE_P) as v:

        def open_transport(url: str, **kw: object) -> object:
            opened.append({"url": url, **kw})
            return v.near

        monkeypatch.setattr("a2cpid_mav.transport.open_transport", open_transport)
        flag = ["--allow-remote"] if allow_remote else []
        if command == "push":
            (tmp_path / "gains.yaml").write_text(ROLL_PITCH)
            argv = ["gains", "push", "--profile", "ardupilot", "--from", str(tmp_path / "gains.yaml")]
        else:
            argv = ["gains", "revert", "--backup", str(_backup_of(tmp_path, ANGLE_P))]
        argv += ["--connect", "udpin:0.0.0.0:14540", *flag, "--dry-run", "--heartbeat-wait", "2"]
        assert main(argv) == 0
    assert opened == [{"url": "udpin:0.0.0.0:14540", "allow_remote": allow_remote}]


def _option(parser: argparse.ArgumentParser, *path: str) -> argparse.Action:
    for name in path:
        (sub,) = (a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
        parser = sub.choices[name]
    (action,) = (a for a in parser._actions if "--allow-remote" in a.option_strings)
    return action


def test_every_gains_command_that_connects_has_run_s_allow_remote() -> None:
    run = _option(_parser(), "run")
    for command in ("push", "revert"):
        option = _option(_parser(), "gains", command)
        assert (option.help, option.default, option.const) == (run.help, run.default, run.const)


def test_nothing_to_change_while_armed_is_no_refusal(
    tmp_path: Path, armed_vehicles: list[MemoryVehicle], capsys: pytest.CaptureFixture[str]
) -> None:
    # A backup already applied, and a push of the values the vehicle has: nothing is written, exit 0.
    assert _revert(tmp_path, _backup_of(tmp_path, ANGLE_P), "--yes") == 0
    out = capsys.readouterr().out
    assert "0 of 3 params would change" in out and "nothing to change" in out
    assert _push(tmp_path, "mode: rates\nroll: {kp: 4.5, ki: 0, kd: 0}\n", "--yes") == 0
    assert "nothing to change" in capsys.readouterr().out
    assert len(armed_vehicles) == 2 and _nothing_set(armed_vehicles)
    assert list((tmp_path / "backups").iterdir()) == []


def test_a_change_while_armed_is_refused_a_dry_run_too(
    tmp_path: Path, armed_vehicles: list[MemoryVehicle], capsys: pytest.CaptureFixture[str]
) -> None:
    changed = _backup_of(tmp_path, {"ATC_ANG_RLL_P": 4.0})
    assert _revert(tmp_path, changed, "--yes") == 7
    assert _push(tmp_path, ROLL_PITCH, "--dry-run") == 7
    out, err = capsys.readouterr()
    assert "2 of 2 params differ, the vehicle is armed: nothing will be sent" in out and "armed" in err
    assert _push(tmp_path, ROLL_PITCH, "--dry-run", "--allow-armed") == 0
    assert len(armed_vehicles) == 3 and _nothing_set(armed_vehicles)


def _unfinished_push(tmp_path: Path, params: dict[str, float]) -> Path:
    """What a push SIGKILLed after its first set leaves: its backup of the originals, unfinished, and
    the vehicle holding one new value."""
    path = default_backup_path(tmp_path / "backups", 1, "push")
    originals = (BackupParam("ATC_ANG_RLL_P", 4.5, 9), BackupParam("ATC_ANG_PIT_P", 4.5, 9))
    write_backup(path, Backup(originals, 1, 1, 3, "x", "ardupilot", "push", "t", finished=False))
    params["ATC_ANG_RLL_P"] = 5.0
    return path


def test_an_unfinished_backup_refuses_the_next_push_until_it_is_reverted(
    tmp_path: Path, params: dict[str, float], capsys: pytest.CaptureFixture[str]
) -> None:
    unfinished = _unfinished_push(tmp_path, params)
    assert _push(tmp_path, ROLL_PITCH, "--yes") == 7
    err = capsys.readouterr().err
    assert str(unfinished) in err and "nothing was read or changed" in err
    assert f"a2cpid-mav gains revert --connect udpin:127.0.0.1:14540 --backup {unfinished}" in err
    assert params["ATC_ANG_PIT_P"] == 4.5 and len(list((tmp_path / "backups").iterdir())) == 1
    other = _backup_of(tmp_path, ANGLE_P)
    assert _revert(tmp_path, other, "--yes") == 7  # another backup's revert is refused too
    assert str(unfinished) in capsys.readouterr().err

    assert _push(tmp_path, ROLL_PITCH, "--dry-run", "--ignore-unfinished", str(unfinished)) == 0
    capsys.readouterr()
    assert _revert(tmp_path, unfinished, "--yes") == 0  # the unfinished one itself may be reverted
    assert f"{unfinished}: marked finished" in capsys.readouterr().out
    assert params == ANGLE_P and read_backup(unfinished).finished
    assert _push(tmp_path, ROLL_PITCH, "--yes") == 0
    assert params["ATC_ANG_RLL_P"] == 5.0


def test_reverting_an_unfinished_backup_the_vehicle_already_has_marks_it_finished(
    tmp_path: Path, params: dict[str, float], capsys: pytest.CaptureFixture[str]
) -> None:
    unfinished = _unfinished_push(tmp_path, params)
    params["ATC_ANG_RLL_P"] = 4.5  # killed before its first set
    assert _revert(tmp_path, unfinished, "--dry-run") == 0 and not read_backup(unfinished).finished
    assert _revert(tmp_path, unfinished, "--yes") == 0
    assert "nothing to change" in capsys.readouterr().out and read_backup(unfinished).finished


@pytest.mark.parametrize("source", ["--from", "--tuned"])
@pytest.mark.parametrize("option", [["--log", "steps.csv"], ["--window", "5"]])
def test_log_and_window_are_refused_without_a_state(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], source: str, option: list[str]
) -> None:
    argv = ["gains", "push", "--connect", "udpin:127.0.0.1:14540", "--profile", "ardupilot"]
    with pytest.raises(SystemExit) as exit_:
        main([*argv, source, str(tmp_path / "gains.yaml"), *option])
    assert exit_.value.code == 2
    assert f"error: argument {option[0]}: not allowed with argument {source}" in capsys.readouterr().err


def test_a_backup_without_count_is_restored_with_a_warning(
    tmp_path: Path, params: dict[str, float], capsys: pytest.CaptureFixture[str]
) -> None:
    old = _backup_of(tmp_path, {"ATC_ANG_RLL_P": 4.0})
    old.write_text("".join(line for line in old.read_text().splitlines(True) if "count:" not in line))
    assert _revert(tmp_path, old, "--yes") == 0
    assert f"warning: {old} has no 'count'" in capsys.readouterr().err
    assert params["ATC_ANG_RLL_P"] == 4.0


def test_a_revert_cut_short_after_a_push_cut_short_is_finished_by_reverting_the_push(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    # A push killed half-way left its backup P (the originals) unfinished; the revert of P was killed
    # half-way too, leaving its own backup R (the half-applied values it found) unfinished. Reverting P
    # must be allowed and settle both; R is never offered as "the originals".
    backups = tmp_path / "backups"
    originals = (BackupParam("ATC_ANG_RLL_P", 4.5, 9), BackupParam("ATC_ANG_PIT_P", 4.5, 9))
    push = Backup(originals, 1, 1, 3, "x", "ardupilot", "push", "2025-01-01T00:00:00Z", finished=False)
    pushed = default_backup_path(backups, 1, "push")
    write_backup(pushed, push)
    found = (BackupParam("ATC_ANG_RLL_P", 5.0, 9), BackupParam("ATC_ANG_PIT_P", 4.5, 9))
    revert = dataclasses.replace(push, params=found, reason="revert", restores=str(pushed.resolve()))
    reverted = default_backup_path(backups, 1, "revert")
    write_backup(reverted, revert)
    assert "Finish the revert (the originals) with" in reverted.read_text()
    half_applied = {**ANGLE_P, "ATC_ANG_RLL_P": 5.0}  # the one set the push got through

    with _a_vehicle_per_connect(monkeypatch, lambda: MemoryVehicle(half_applied)) as reached:
        (tmp_path / "gains.yaml").write_text(ROLL_PITCH)
        argv = ["gains", "push", "--connect", "udpin:127.0.0.1:14540", "--profile", "ardupilot", "--yes"]
        assert main([*argv, "--from", str(tmp_path / "gains.yaml"), "--backup-dir", str(backups)]) == 7
        refused = capsys.readouterr().err
        assert f"--backup {pushed}" in refused and f"--backup {reverted}" not in refused
        assert _revert(tmp_path, pushed, "--yes") == 0
        assert reached[-1].vehicle.params == ANGLE_P
    assert read_backup(pushed).finished and read_backup(reverted).finished
    this_revert = [p for p in backups.glob("*-revert-*") if p != reverted]
    assert [read_backup(p).restores for p in this_revert] == [str(pushed.resolve())]


def test_a_backup_of_another_autopilot_is_refused_before_anything_is_read(
    tmp_path: Path, vehicle: MemoryVehicle, capsys: pytest.CaptureFixture[str]
) -> None:
    px4 = Backup((BackupParam("MC_ROLL_P", 6.5, 9),), 1, 1, 12, "x", "px4", "push", "2025-01-01T00:00:00Z")
    write_backup(tmp_path / "px4.yaml", px4)
    assert _revert(tmp_path, tmp_path / "px4.yaml", "--yes") == 7
    assert (
        "the backup is of a MAV_AUTOPILOT_PX4 (12) vehicle, this one's heartbeat says "
        "MAV_AUTOPILOT_ARDUPILOTMEGA (3): refusing, nothing changed" in capsys.readouterr().err
    )
    assert [m for m in vehicle.vehicle.received if m.get_type().startswith("PARAM")] == []


def test_a_parameter_the_vehicle_does_not_have_names_the_file_that_named_it(
    tmp_path: Path, vehicle: MemoryVehicle, capsys: pytest.CaptureFixture[str]
) -> None:
    backup = _backup_of(tmp_path, {"ATC_ANG_RLL_P": 4.0, "ATC_RAT_RLL_XYZ": 1.0})  # another version's
    assert _revert(tmp_path, backup, "--yes") == 6
    err = capsys.readouterr().err
    assert f"--backup {backup}: parameter ATC_RAT_RLL_XYZ: no PARAM_VALUE" in err
    assert "(the file names it; nothing changed)" in err
    assert vehicle.sets == [] and vehicle.vehicle.params == ANGLE_P


def test_a_profile_of_another_autopilot_is_refused_before_anything_is_read(
    tmp_path: Path, vehicle: MemoryVehicle, capsys: pytest.CaptureFixture[str]
) -> None:
    # Before: MC_ROLL_P was asked for 2 s and went unanswered (exit 6) on the ArduPilot vehicle.
    (tmp_path / "gains.yaml").write_text(ROLL_PITCH)
    argv = ["gains", "push", "--connect", "udpin:127.0.0.1:14540", "--profile", "px4", "--dry-run"]
    assert main([*argv, "--from", str(tmp_path / "gains.yaml"), "--backup-dir", str(tmp_path / "b")]) == 7
    assert (
        "profile 'px4' is for MAV_AUTOPILOT_PX4 (12) vehicles, this one's heartbeat says "
        "MAV_AUTOPILOT_ARDUPILOTMEGA (3)" in capsys.readouterr().err
    )
    assert [m for m in vehicle.vehicle.received if m.get_type().startswith("PARAM")] == []
