"""``a2cpid-mav run`` on the command line: options that would do nothing are refused, a malformed
``--connect`` is a bad command line (exit 2) while one that cannot be opened is a transport error
(exit 4), and a run that fails before anything was recorded leaves no log behind."""

from __future__ import annotations

import dataclasses
import errno
import os
import socket
import subprocess
import sys
from pathlib import Path

import pytest

from a2cpid_mav import fileio
from a2cpid_mav.cli import main
from a2cpid_mav.config import Config
from a2cpid_mav.control.controller import A2CPIDController
from a2cpid_mav.daemon.persistence import StateFileLock
from a2cpid_mav.errors import StateFileError
from a2cpid_mav.state_file import capture, save_state

QUICK_CONFIG = "link:\n  heartbeat_wait_s: 0.2\n"  # a run without a vehicle gives up at once


@pytest.fixture
def workdir(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    """The current directory of the run (its default logs/ and tune.backup_dir '.'), with a config
    file that waits only briefly for a vehicle."""
    monkeypatch.chdir(tmp_path)
    (tmp_path / "quick.yaml").write_text(QUICK_CONFIG)
    return tmp_path


def _run(*argv: str) -> int:
    return main(["run", "--config", "quick.yaml", *argv])


@pytest.mark.parametrize(
    ("options", "named"),
    [
        (
            ["--state", "learner.a2s"],
            "--state has no effect with --mode tune (tune mode learns no state file",
        ),
        (["--no-learn"], "--no-learn has no effect with --mode tune (tune mode always learns"),
        (["--take-control"], "--take-control has no effect with --mode tune (tune mode never takes control"),
        (["--arm"], "--arm has no effect with --mode tune (tune mode never arms"),
        (
            ["--arm", "--state", "learner.a2s", "--no-learn", "--take-control"],
            "--state, --no-learn, --take-control and --arm have no effect with --mode tune (--state: ",
        ),
    ],
)
def test_tune_mode_refuses_the_options_it_would_ignore(
    workdir: Path, options: list[str], named: str, capsys: pytest.CaptureFixture[str]
) -> None:
    code = _run("--mode", "tune", "--connect", "udpin:127.0.0.1:0", *options)
    err = capsys.readouterr().err
    assert code == 2, err
    assert err.startswith("a2cpid-mav: error: ") and named in err
    assert not (workdir / "logs").exists(), "refused before any link or log is opened"


def test_tune_mode_takes_the_options_it_uses(workdir: Path, capsys: pytest.CaptureFixture[str]) -> None:
    key = workdir / "key.txt"
    key.write_text("passphrase\n")
    argv = ["--mode", "tune", "--connect", "udpin:127.0.0.1:0", "--duration", "5", "--log-dir", "tlogs"]
    code = _run(*argv, "--allow-remote", "--signing-key", str(key), "--quiet")
    assert code == 5, "no vehicle: the heartbeat wait ran out, nothing was refused"
    assert "no autopilot heartbeat" in capsys.readouterr().err


@pytest.mark.parametrize(
    ("url", "what"),
    [
        ("bogus:foo", "unknown scheme 'bogus'; use udpin, udp, udpout, tcp or serial"),
        ("udpin:127.0.0.1:99999", "port must be a number 0..65535, got '99999'"),
        ("udpin:127.0.0.1", "expected HOST:PORT"),
        ("udpout::14550", "needs a host"),
        ("tcp:127.0.0.1:0", "needs a host and a port"),
        ("/dev/ttyS0,fast", "baud rate must be a positive integer"),
        ("nonsense", "unknown connection string"),
    ],
)
def test_a_malformed_connect_url_is_a_bad_command_line(
    workdir: Path, url: str, what: str, capsys: pytest.CaptureFixture[str]
) -> None:
    code = _run("--connect", url)
    err = capsys.readouterr().err
    assert code == 2, err
    assert err.startswith(f"a2cpid-mav: error: --connect (link.connect) {url!r}: ") and what in err


def test_a_malformed_url_from_the_config_file_names_the_key(
    workdir: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    (workdir / "bad-url.yaml").write_text(QUICK_CONFIG + "  connect: 'udpin:127.0.0.1:99999'\n")
    assert main(["run", "--config", "bad-url.yaml"]) == 2
    assert "bad-url.yaml: link.connect: 'udpin:127.0.0.1:99999': port must be" in capsys.readouterr().err
    assert not (workdir / "logs").exists()


def test_a_well_formed_url_that_cannot_be_opened_stays_a_transport_error(
    workdir: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as taken:
        taken.bind(("127.0.0.1", 0))
        port = taken.getsockname()[1]
        assert _run("--connect", f"udpin:127.0.0.1:{port}") == 4
    assert "cannot bind" in capsys.readouterr().err


def test_the_non_loopback_refusal_speaks_of_options_not_of_code(
    workdir: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert _run("--connect", "udpin:0.0.0.0:0") == 4
    err = capsys.readouterr().err
    assert (
        "refusing to listen on non-loopback address '0.0.0.0'; pass --allow-remote (in a run's config, "
        "link.allow_remote) to accept vehicles on other interfaces, or listen on 127.0.0.1"
    ) in err
    assert "allow_remote=True" not in err


def test_a_run_that_never_heard_its_vehicle_leaves_no_empty_tlog_nor_the_log_directory_it_made(
    workdir: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    for _ in range(2):  # repeated attempts do not pile up empty files either
        assert _run("--connect", "udpin:127.0.0.1:0", "--duration", "1", "--log-dir", "runs/today") == 5
    assert "no autopilot heartbeat" in capsys.readouterr().err
    assert list(workdir.iterdir()) == [workdir / "quick.yaml"]


def test_a_failed_run_keeps_a_log_directory_that_was_there_and_what_it_held(
    workdir: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    (workdir / "logs").mkdir()
    assert _run("--connect", "udpin:127.0.0.1:0", "--duration", "1") == 5
    assert list((workdir / "logs").iterdir()) == []
    (workdir / "logs" / "old.tlog").write_bytes(b"kept")
    (workdir / "logs" / "new").mkdir()
    assert _run("--connect", "udpin:127.0.0.1:0", "--duration", "1", "--log-dir", "logs/new/deeper") == 5
    assert sorted(p.name for p in (workdir / "logs").iterdir()) == ["new", "old.tlog"]
    assert list((workdir / "logs" / "new").iterdir()) == []
    assert "no autopilot heartbeat" in capsys.readouterr().err


def test_a_bad_state_file_is_refused_before_any_log_is_created(
    workdir: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    (workdir / "truncated.a2s").write_bytes(b"A2CPID")
    assert _run("--connect", "udpin:127.0.0.1:0", "--state", "truncated.a2s") == 3
    assert "truncated.a2s" in capsys.readouterr().err
    assert not (workdir / "logs").exists()


def test_a_state_file_of_an_incompatible_config_is_refused_before_any_log_is_created(
    workdir: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    other = dataclasses.replace(Config(), learner=dataclasses.replace(Config().learner, tuner_hidden=6))
    save_state(workdir / "other.a2s", capture(A2CPIDController(other)))
    assert _run("--connect", "udpin:127.0.0.1:0", "--state", "other.a2s") == 3
    assert "other.a2s: made with an incompatible config" in capsys.readouterr().err
    assert not (workdir / "logs").exists()


def test_a_malformed_url_is_refused_before_any_log_is_created(workdir: Path) -> None:
    assert _run("--connect", "udpin:127.0.0.1:99999") == 2
    assert not (workdir / "logs").exists()


def test_a_state_file_of_the_other_mode_is_refused_naming_the_modes(
    workdir: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    base = Config()
    torque = dataclasses.replace(base, control=dataclasses.replace(base.control, mode="torque")).for_mode()
    save_state(workdir / "torque.a2s", capture(A2CPIDController(torque)))
    assert _run("--connect", "udpin:127.0.0.1:0", "--state", "torque.a2s") == 3
    err = capsys.readouterr().err
    assert "torque.a2s: made in torque mode, and this run is in rates mode; run with --mode torque" in err
    same_mode = ("--state", "torque.a2s", "--mode", "torque", "--duration", "1")
    assert _run("--connect", "udpin:127.0.0.1:0", *same_mode) == 5  # accepted: then no vehicle


def test_a_failed_run_removes_the_state_directory_it_made(
    workdir: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert _run("--connect", "udpin:127.0.0.1:0", "--duration", "1", "--state", "new/dir/learner.a2s") == 5
    assert "no autopilot heartbeat" in capsys.readouterr().err
    assert list(workdir.iterdir()) == [workdir / "quick.yaml"]


def _holding_the_lock(state: Path) -> subprocess.Popen[str]:
    """Another process (as another `a2cpid-mav run` would) that holds ``state``'s lock until killed."""
    code = (
        "import sys, time\n"
        "from pathlib import Path\n"
        "from a2cpid_mav.daemon.persistence import StateFileLock\n"
        "lock = StateFileLock(Path(sys.argv[1]))\n"
        "print('locked', flush=True)\n"
        "time.sleep(60)\n"
    )
    holder = subprocess.Popen([sys.executable, "-c", code, str(state)], stdout=subprocess.PIPE, text=True)
    assert holder.stdout is not None and holder.stdout.readline() == "locked\n"
    return holder


def test_a_state_file_in_use_by_another_run_is_refused_until_that_run_is_gone(
    workdir: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    holder = _holding_the_lock(workdir / "learner.a2s")
    try:
        assert _run("--connect", "udpin:127.0.0.1:0", "--state", "learner.a2s") == 3
        err = capsys.readouterr().err
        assert f"learner.a2s: in use by another run (pid {holder.pid}); give each run a state file" in err
        assert not (workdir / "logs").exists(), "refused before any socket or log"
    finally:
        holder.kill()  # SIGKILL: nothing of the holder's own runs on the way out
        holder.wait()
    assert (workdir / "learner.a2s.lock").exists(), "a killed run leaves its lock file, not its lock"
    assert _run("--connect", "udpin:127.0.0.1:0", "--duration", "1", "--state", "learner.a2s") == 5
    assert "no autopilot heartbeat" in capsys.readouterr().err  # taken: then no vehicle
    assert not (workdir / "learner.a2s.lock").exists(), "the run that took the lock removed its file"


def test_one_process_cannot_hold_a_state_file_twice(tmp_path: Path) -> None:
    state = tmp_path / "learner.a2s"
    with StateFileLock(state) as lock:
        assert lock.path.read_text() == f"{os.getpid()}\n"
        with pytest.raises(StateFileError, match=rf"in use by another run \(pid {os.getpid()}\)"):
            StateFileLock(state)
    assert not lock.path.exists()
    StateFileLock(state).release()


def test_a_loop_of_symbolic_links_is_refused_at_start_up(
    workdir: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    # Before: taken for a missing file, flown fresh, and the first save a RuntimeError in flight.
    (workdir / "s1").symlink_to("s2")
    (workdir / "s2").symlink_to("s1")
    assert _run("--connect", "udpin:127.0.0.1:0", "--state", "s1") == 3
    assert "s1: cannot write the state file: s1: Too many levels of symbolic links" in capsys.readouterr().err
    assert not (workdir / "logs").exists()


def test_a_link_to_a_directory_that_cannot_be_made_is_refused_at_start_up(
    workdir: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    # Before: the link's own directory was checked, and every save then failed where the target is.
    (workdir / "learner.a2s").symlink_to("/proc/a2cpid-no-such-dir/new.a2s")  # not even root makes it
    assert _run("--connect", "udpin:127.0.0.1:0", "--state", "learner.a2s") == 3
    assert "learner.a2s: cannot write the state file: /proc/a2cpid-no-such-dir" in capsys.readouterr().err
    assert not (workdir / "logs").exists()


def test_two_links_to_one_state_file_share_its_lock(
    workdir: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    (workdir / "current.a2s").symlink_to("a.a2s")
    holder = _holding_the_lock(workdir / "a.a2s")
    try:
        assert _run("--connect", "udpin:127.0.0.1:0", "--state", "current.a2s") == 3
        assert f"current.a2s: in use by another run (pid {holder.pid})" in capsys.readouterr().err
    finally:
        holder.kill()
        holder.wait()


def test_a_run_that_does_not_learn_flies_a_read_only_state_and_takes_no_lock(
    workdir: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    (workdir / "frozen").mkdir()
    save_state(workdir / "frozen" / "reviewed.a2s", capture(A2CPIDController(Config().for_mode())))

    def frozen_read_only(path: Path) -> tuple[int, str]:  # no file can be made in frozen/ (read-only media)
        if path.parent.name == "frozen":
            raise OSError(errno.EROFS, os.strerror(errno.EROFS), str(path.parent))
        return temporary(path)

    temporary = fileio._temporary
    monkeypatch.setattr(fileio, "_temporary", frozen_read_only)
    options = ("--state", "frozen/reviewed.a2s", "--duration", "1")
    assert _run("--connect", "udpin:127.0.0.1:0", *options, "--no-learn") == 5  # accepted: no vehicle
    assert "no autopilot heartbeat" in capsys.readouterr().err
    assert not (workdir / "frozen" / "reviewed.a2s.lock").exists()
    assert _run("--connect", "udpin:127.0.0.1:0", *options) == 3  # learning: it could never be saved
    assert "frozen: Read-only file system" in capsys.readouterr().err


def test_a_state_that_only_restore_refuses_is_refused_before_any_socket_or_log(
    workdir: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from a2cpid_mav.state_file import load_state

    path = workdir / "learner.a2s"
    save_state(path, capture(A2CPIDController(Config().for_mode())))
    state = load_state(path)
    save_state(path, dataclasses.replace(state, rng_state={**state.rng_state, "bit_generator": "MT19937x"}))
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as busy:
        busy.bind(("127.0.0.1", 0))  # the port is taken: a bind before the check would be exit 4
        port = busy.getsockname()[1]
        assert _run("--connect", f"udpin:127.0.0.1:{port}", "--state", "learner.a2s") == 3
    assert "learner.a2s: rng_state: not a valid" in capsys.readouterr().err
    assert not (workdir / "logs").exists()


def test_a_log_dir_that_is_a_file_is_told_as_such(workdir: Path, capsys: pytest.CaptureFixture[str]) -> None:
    (workdir / "afile").write_text("")
    assert _run("--connect", "udpin:127.0.0.1:0", "--log-dir", "afile") == 2
    assert "afile: exists and is not a directory" in capsys.readouterr().err
