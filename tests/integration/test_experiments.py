"""Short versions of the paper's scenarios through the real system: lock-step SITL + daemon over UDP."""

from __future__ import annotations

import json
import math
import os
import signal
import subprocess
import sys
import time
from collections import Counter
from pathlib import Path

import pytest

from a2cpid_mav.cli import main
from a2cpid_mav.errors import ConfigError
from a2cpid_mav.experiments.scenario import load_scenario, resolve_scenario
from a2cpid_mav.experiments.session import run_experiment
from a2cpid_mav.mavlink.tlog import TlogReader

pytestmark = pytest.mark.slow

SCENARIOS = ("square", "helix", "mass", "gusts")


@pytest.fixture(scope="module")
def ten_second_runs(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, list[dict]]:  # type: ignore[type-arg]
    out = tmp_path_factory.mktemp("experiment")
    results = run_experiment(SCENARIOS, ["a2cpid", "pid"], seeds=1, jobs=2, out_dir=out, duration_s=10.0)
    return out, results


def test_every_scenario_flies_with_finite_results(ten_second_runs) -> None:  # type: ignore[no-untyped-def]
    out, results = ten_second_runs
    assert {(r["scenario"], r["controller"]) for r in results} == {
        (s, c) for s in SCENARIOS for c in ("a2cpid", "pid")
    }
    for r in results:
        values = [*r["rmse_deg"].values(), r["rmse_z_m"], *r["max_error_deg"].values(), r["wall_s"]]
        assert all(math.isfinite(v) for v in values), r
        assert r["sim_s"] > 9.0 and not r["handed_back"], r
    saved = json.loads((out / "results.json").read_text())
    assert saved == results
    assert "| gusts | a2cpid |" in (out / "results.md").read_text()


def test_figures_are_written_and_not_empty(ten_second_runs) -> None:  # type: ignore[no-untyped-def]
    out, _ = ten_second_runs
    figures = {p.name: p.stat().st_size for p in (out / "figures").glob("*.png")}
    for name in ("gusts_attitude", "gusts_gusts", "gusts_a2cpid_vs_pid", "square_xy", "mass_altitude_mass"):
        assert figures.get(f"{name}.png", 0) > 10_000, f"{name}.png missing or empty"


def test_a2cpid_beats_pid_on_roll_and_pitch_under_gusts(ten_second_runs) -> None:  # type: ignore[no-untyped-def]
    _, results = ten_second_runs
    by = {r["controller"]: r for r in results if r["scenario"] == "gusts"}
    for axis in ("roll", "pitch"):
        assert by["a2cpid"]["rmse_deg"][axis] < by["pid"]["rmse_deg"][axis], axis


def test_run_link_carries_truth_at_10_hz_and_no_unused_streams(ten_second_runs) -> None:  # type: ignore[no-untyped-def]
    _, results = ten_second_runs
    (run,) = [r for r in results if r["scenario"] == "gusts" and r["controller"] == "a2cpid"]
    counts: Counter[str] = Counter()
    first_ms = sim_ms = None  # the vehicle's clock (lock-step: the wall clock runs about 20x faster)
    for _, msg in TlogReader(Path(run["tlog"])):
        if msg.get_type() == "ATTITUDE":
            sim_ms = msg.time_boot_ms
            first_ms = sim_ms if first_ms is None else first_ms
        if msg.get_srcComponent() == 1 and sim_ms is not None and sim_ms - first_ms > 1000:
            counts[msg.get_type()] += 1  # from 1 s on: the stream requests are done
    assert counts["ATTITUDE"] > 800 and counts["LOCAL_POSITION_NED"] > 800, counts
    assert 60 <= counts["DEBUG_VECT"] <= 110 and 60 <= counts["NAMED_VALUE_FLOAT"] <= 110, counts
    for unused in ("ATTITUDE_QUATERNION", "GLOBAL_POSITION_INT", "ATTITUDE_TARGET", "SERVO_OUTPUT_RAW"):
        assert counts[unused] == 0, counts


def test_scenario_errors_name_file_and_key(tmp_path: Path) -> None:
    bad = tmp_path / "bad.yaml"
    bad.write_text("name: bad\nreference:\n  kind: spiral\n")
    with pytest.raises(ConfigError, match=r"bad.yaml \(reference\): kind: expected one of"):
        load_scenario(bad)
    bad.write_text("name: bad\ncontroller:\n  axes:\n    roll:\n      learning_rate: 7\n")
    with pytest.raises(ConfigError, match=r"axes.roll.learning_rate: 7 is out of range"):
        load_scenario(bad)
    with pytest.raises(ConfigError, match="not one of: gusts, gusts_fast, helix, mass"):
        resolve_scenario("nonexistent")


def test_cli_json_output(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    args = ["experiment", "run", "helix", "--controller", "pid", "--duration", "3", "--out", str(tmp_path)]
    assert main([*args, "--json", "--no-figures"]) == 0
    (result,) = json.loads(capsys.readouterr().out)
    assert result["scenario"] == "helix" and result["controller"] == "pid"
    assert set(result["rmse_deg"]) == {"roll", "pitch", "yaw"}
    assert {"rmse_z_m", "sim_s", "wall_s", "seed"} <= set(result)


def test_in_memory_transport_flies_the_same_run_as_udp(tmp_path: Path) -> None:
    # Lock-step is deterministic, so the same MAVLink bytes over an in-memory link give the same flight.
    results = {
        transport: run_experiment(
            ["gusts"], ["a2cpid"], seeds=1, jobs=1, out_dir=tmp_path / transport, duration_s=5.0,
            figures=False, transport=transport,
        )[0]
        for transport in ("udp", "memory")
    }  # fmt: skip
    assert results["memory"]["rmse_deg"] == results["udp"]["rmse_deg"]
    assert results["memory"]["rmse_z_m"] == results["udp"]["rmse_z_m"]
    assert results["memory"]["steps"] == results["udp"]["steps"] > 400


def _processes() -> dict[int, tuple[int, str]]:
    """Every live process (a zombie runs no more): pid -> (parent pid, command line), from /proc."""
    found = {}
    for proc in Path("/proc").glob("[0-9]*"):
        try:
            fields = (proc / "stat").read_text().rsplit(")", 1)[1].split()
            command = (proc / "cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace")
        except (OSError, IndexError):  # gone meanwhile
            continue
        if fields[0] != "Z":
            found[int(proc.name)] = (int(fields[1]), command)
    return found


def _started_by(pid: int, out: Path) -> set[int]:
    """The worker processes ``pid`` started and the SITL processes of its runs (their params in ``out``)."""
    return {p for p, (parent, command) in _processes().items() if parent == pid or str(out) in command} - {
        pid
    }


def _steps_flown(run_dir: Path) -> int:
    """Rows in the step log of the run in ``run_dir`` so far (0 before it has one)."""
    logs = list(run_dir.glob("steps-*.csv"))
    return max(0, len(logs[0].read_text().splitlines()) - 2) if logs else 0


def _hand_back_acks(tlog: Path) -> int:
    """How many mode switches (DO_SET_MODE) the vehicle acknowledged as accepted in ``tlog``."""
    return sum(
        1
        for _, msg in TlogReader(tlog)
        if msg.get_type() == "COMMAND_ACK" and msg.command == 176 and msg.result == 0
    )


def _experiment_flying(tmp_path: Path, jobs: int) -> tuple[subprocess.Popen[bytes], Path]:
    """``a2cpid-mav experiment run`` of three 20 s helix runs into ``tmp_path/out``, in a process group
    of its own (as a shell's job is), returned once a run of the second wave is flying: one at a time,
    seed 2 after seed 1; two at a time, seed 3 after seed 1 or 2. Also that run's directory. (SIGINT
    is taken even where the test runner's was ignored, as a background job's is: the command installs
    its own handler.)"""
    out, stderr_path = tmp_path / "out", tmp_path / "stderr"
    args = ["experiment", "run", "helix", "--controller", "pid", "--seeds", "3", "--duration", "20"]
    with stderr_path.open("w") as stderr:
        process = subprocess.Popen(
            [
                sys.executable,
                "-m",
                "a2cpid_mav",
                *args,
                "--jobs",
                str(jobs),
                "--no-figures",
                "--out",
                str(out),
            ],
            stdout=subprocess.DEVNULL,
            stderr=stderr,
            start_new_session=True,
        )
    in_flight = out / "runs" / f"helix-pid-seed{1 + jobs}"
    try:
        deadline = time.monotonic() + 60
        while _steps_flown(in_flight) < 100:
            assert process.poll() is None and time.monotonic() < deadline, stderr_path.read_text()
            time.sleep(0.05)
    except BaseException:
        os.killpg(process.pid, signal.SIGKILL)
        process.wait()
        raise
    return process, in_flight


@pytest.mark.parametrize(
    ("jobs", "sig", "to_group", "code"),
    [(1, signal.SIGINT, True, 130), (2, signal.SIGTERM, False, 143)],
    ids=["ctrl-c-of-the-terminal", "kill-of-the-runner"],
)
def test_an_interrupt_writes_the_finished_runs_hands_back_and_leaves_no_process(
    tmp_path: Path, jobs: int, sig: signal.Signals, to_group: bool, code: int
) -> None:
    """Ctrl-C reaches the whole process group of the command; ``kill`` the runner alone. Either way
    the runs in flight hand back to a vehicle that is still there (the SITL is stopped after its
    daemon, not with it), the finished runs are written, and no worker or SITL is left running."""
    out, stderr_path = tmp_path / "out", tmp_path / "stderr"
    process, in_flight = _experiment_flying(tmp_path, jobs)
    started: set[int] = set()
    try:
        started = _started_by(process.pid, out)
        if to_group:
            os.killpg(process.pid, sig)
        else:
            process.send_signal(sig)
        assert process.wait(timeout=30) == code, stderr_path.read_text()
    finally:
        if process.poll() is None:
            os.killpg(process.pid, signal.SIGKILL)
            process.wait()
    finished = [r["seed"] for r in json.loads((out / "results.json").read_text())]
    if jobs == 1:
        assert finished == [1]
    else:  # seed 1 or 2 had finished when seed 3 flew; the other may have finished meanwhile
        assert finished and set(finished) <= {1, 2}
    md = (out / "results.md").read_text()
    assert f"**The experiment was interrupted** after {len(finished)} of 3 runs" in md
    assert "- helix pid seed 3" in md
    assert f"interrupted ({sig.name})" in stderr_path.read_text()
    (interrupted,) = sorted(in_flight.glob("*.tlog"))
    assert _hand_back_acks(interrupted) == 2, "taking control, then the hand-back, both acknowledged"
    assert len(started) >= 1 + (jobs > 1), "the SITL of the run in flight (and the workers) were seen"
    time.sleep(0.5)  # a worker's last words after the runner's exit
    assert started & set(_processes()) == set()


@pytest.mark.parametrize("jobs", [1, 2])
def test_a_runner_killed_with_sigkill_leaves_no_worker_or_sitl_behind(tmp_path: Path, jobs: int) -> None:
    """Nothing can be stopped on the way out of a SIGKILL: the workers and the SITLs notice that the
    process that started them is gone (a worker interrupts its run, which stops its SITL)."""
    out = tmp_path / "out"
    process, _ = _experiment_flying(tmp_path, jobs)
    try:
        started = _started_by(process.pid, out)
        process.kill()
        process.wait(timeout=10)
    finally:
        if process.poll() is None:
            os.killpg(process.pid, signal.SIGKILL)
            process.wait()
    assert len(started) >= 1 + (jobs > 1), "the SITL of the run in flight (and the workers) were seen"
    deadline = time.monotonic() + 10.0
    while started & set(_processes()) and time.monotonic() < deadline:
        time.sleep(0.1)
    assert started & set(_processes()) == set()
