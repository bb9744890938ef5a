"""The command line: exit codes, one-line errors, JSON output of the learner benchmark."""

from __future__ import annotations

import json
import os
import signal
import time
from pathlib import Path

import pytest

from a2cpid_mav.cli import main

ROOT = Path(__file__).resolve().parents[2]


def test_config_check_ok(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["config", "check", str(ROOT / "configs" / "default.yaml")]) == 0
    assert capsys.readouterr().out.strip() == "ok"


def test_config_check_error_exit_code_and_message(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    bad = tmp_path / "bad.yaml"
    bad.write_text("learner:\n  seed: -1\n")
    assert main(["config", "check", str(bad)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("a2cpid-mav: error: ") and "learner.seed" in err and str(bad) in err


def test_config_check_refuses_a_malformed_connection_string(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    bad = tmp_path / "bad-url.yaml"
    bad.write_text('link:\n  connect: "udpin:127.0.0.1:99999"\nlearner:\n  seed: -1\n')
    assert main(["config", "check", str(bad)]) == 2
    err = capsys.readouterr().err
    assert f"{bad}: link.connect: 'udpin:127.0.0.1:99999': port must be a number 0..65535" in err
    assert f"{bad}: learner.seed: -1 is out of range" in err  # reported with the others, not alone


def test_config_doc_yaml_round_trips(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["config", "doc", "--yaml"]) == 0
    out = tmp_path / "d.yaml"
    out.write_text(capsys.readouterr().out)
    assert main(["config", "check", str(out)]) == 0


def test_bench_learner_json(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["bench", "learner", "--steps", "300", "--json"]) == 0
    result = json.loads(capsys.readouterr().out)
    step = result["learner_step_us"]
    assert 0 < step["median"] <= step["p99"] <= step["max"]
    assert 0 < result["command_us"]["median"] < step["median"]  # the command is part of the period
    assert result["steps_per_s"] > 0 and result["steps"] == 300 and result["health_ok"] is True


def test_bad_arguments_exit_2(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as info:
        main(["bench", "learner", "--steps", "0"])
    assert info.value.code == 2
    assert "positive integer" in capsys.readouterr().err


@pytest.mark.parametrize("group", ["config", "experiment", "bench", "gains"])
def test_a_group_without_its_action_prints_that_groups_help(
    group: str, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main([group]) == 2
    out, err = capsys.readouterr()
    assert out.startswith(f"usage: a2cpid-mav {group} ")
    assert err == f"a2cpid-mav {group}: error: a command is required: one of those above\n"  # why exit 2


@pytest.mark.parametrize(
    ("argv", "option"),
    [
        (["bench", "loop", "--seconds", "0"], "--seconds"),
        (["bench", "loop", "--rate", "nan"], "--rate"),
        (["bench", "soak", "--minutes", "0.1", "--window", "0"], "--window"),
        (["bench", "soak", "--minutes", "nan"], "--minutes"),
        (["bench", "soak", "--speedup", "inf"], "--speedup"),
        (["run", "--duration", "-5"], "--duration"),
        (["run", "--duration", "nan"], "--duration"),
        (["gains", "push", "--connect", "udpin:127.0.0.1:0", "--max-change", "0"], "--max-change"),
        (["gains", "dump", "--state", "x.a2s", "--window", "nan"], "--window"),
        (
            ["gains", "revert", "--connect", "udpin:127.0.0.1:0", "--backup", "b", "--heartbeat-wait", "-1"],
            "--heartbeat-wait",
        ),
    ],
)
def test_a_float_option_that_is_not_positive_and_finite_is_refused_before_anything_runs(
    argv: list[str], option: str, capsys: pytest.CaptureFixture[str]
) -> None:
    with pytest.raises(SystemExit) as info:
        main(argv)
    assert info.value.code == 2
    assert f"argument {option}: expected a positive finite number" in capsys.readouterr().err


@pytest.mark.parametrize("value", ["nan", "inf", "0", "-1", "0.05"])
@pytest.mark.parametrize("command", [["run", "square"], ["tune"]])
def test_an_experiment_duration_is_checked_before_the_runs_and_the_error_says_why(
    command: list[str], value: str, capsys: pytest.CaptureFixture[str]
) -> None:
    with pytest.raises(SystemExit) as info:
        main(["experiment", *command, "--duration", value])
    assert info.value.code == 2
    err = capsys.readouterr().err
    assert "argument --duration: expected a finite number of seconds >= 0.1 and <= 1e+06 (the shortest" in err


def test_a_rate_out_of_the_configs_bounds_is_refused_naming_the_option(
    capsys: pytest.CaptureFixture[str],
) -> None:
    assert main(["bench", "loop", "--rate", "1000", "--seconds", "1"]) == 2
    assert "--rate: control.rate_hz: 1000.0 is out of range" in capsys.readouterr().err


@pytest.mark.parametrize("controllers", [",", ""])
def test_an_empty_controller_list_is_an_error(
    controllers: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["experiment", "run", "square", "--controller", controllers, "--out", str(tmp_path)]) == 2
    assert "--controller: no controller given" in capsys.readouterr().err


def test_bench_learner_help_says_the_order_the_benchmark_times(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit):
        main(["bench", "--help"])
    assert "(gains and command, then learn)" in " ".join(capsys.readouterr().out.split())


@pytest.mark.parametrize(("sig", "code"), [(signal.SIGINT, 130), (signal.SIGTERM, 143), (signal.SIGHUP, 129)])
def test_a_stop_signal_interrupts_any_command_with_the_shells_exit_code(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str], sig: signal.Signals, code: int
) -> None:
    """The command unwinds as from Ctrl-C (what it started is stopped on the way out), also when the
    signal is a ``kill`` or SIGINT was ignored (a background job of a script)."""
    unwound = []

    def interrupted(_args: object) -> int:
        try:
            os.kill(os.getpid(), sig)
            time.sleep(5)  # the signal's handler raises in here
            return 0
        finally:
            unwound.append(sig)

    monkeypatch.setattr("a2cpid_mav.cli._config_check", interrupted)
    before = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        assert main(["config", "check", "configs/default.yaml"]) == code
        assert signal.getsignal(signal.SIGINT) is signal.SIG_IGN, "the handlers before are put back"
    finally:
        signal.signal(signal.SIGINT, before)
    assert unwound == [sig]
    assert f"a2cpid-mav: interrupted ({sig.name})" in capsys.readouterr().err


def test_output_piped_into_a_reader_that_is_gone_ends_quietly() -> None:
    """`a2cpid-mav config doc | head -1`, the reader gone before the rest is written: no
    BrokenPipeError traceback, and the shell's status for a command ended by SIGPIPE."""
    import subprocess
    import sys

    read_end, write_end = os.pipe()
    os.close(read_end)  # the reader is gone: every write fails
    try:
        doc = subprocess.run(
            [sys.executable, "-m", "a2cpid_mav", "config", "doc"],
            check=False,
            stdout=write_end,
            stderr=subprocess.PIPE,
            timeout=30,
        )
    finally:
        os.close(write_end)
    assert doc.stderr == b"" and doc.returncode == 141


@pytest.mark.parametrize(
    ("argv", "usage"),
    [
        (["run", "--connect", "udpin:127.0.0.1:0", "extra"], "usage: a2cpid-mav run "),
        (["gains", "dump", "--state", "s.a2s", "--bogus"], "usage: a2cpid-mav gains dump "),
        (["config", "check", "a.yaml", "b.yaml"], "usage: a2cpid-mav config check "),
    ],
)
def test_an_argument_a_command_does_not_take_is_told_with_that_commands_usage(
    argv: list[str], usage: str, capsys: pytest.CaptureFixture[str]
) -> None:
    # Before: the top level's usage ("a2cpid-mav [-h] [--version] COMMAND ..."), which lists no option.
    with pytest.raises(SystemExit) as info:
        main(argv)
    err = capsys.readouterr().err
    assert info.value.code == 2 and err.startswith(usage) and "unrecognized arguments: " in err
