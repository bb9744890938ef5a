"""MAVLink 2 signing on the companion: it signs what it sends and acts on nothing unsigned or badly signed."""

from __future__ import annotations

import dataclasses
import subprocess
import sys
from pathlib import Path

import pytest

from a2cpid_mav.daemon import RunOptions
from a2cpid_mav.daemon.connect import companion_codec, open_connection, read_signing_key
from a2cpid_mav.errors import ConfigError, LinkError
from a2cpid_mav.mavlink.codec import signing_key_from_passphrase
from a2cpid_mav.mavlink.tlog import TlogReader

from .daemon_harness import flight_config, sitl_flight

PASSPHRASE = "daemon-sitl-secret"


def _key(tmp_path: Path, text: str = PASSPHRASE + "\n", name: str = "signing.key") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


def _signed(config, key: Path):  # type: ignore[no-untyped-def]
    return dataclasses.replace(config, link=dataclasses.replace(config.link, signing_key_file=str(key)))


def test_key_file_is_one_passphrase_line_and_bad_files_name_the_file(tmp_path: Path) -> None:
    assert read_signing_key(_key(tmp_path)) == signing_key_from_passphrase(PASSPHRASE)
    assert companion_codec(_key(tmp_path)).signing is not None and companion_codec(None).signing is None
    for text, expected in (("", "empty"), (" \n\n", "empty"), ("one\ntwo\n", "2 lines")):
        with pytest.raises(ConfigError, match=rf"signing key file .*signing\.key: {expected}"):
            read_signing_key(_key(tmp_path, text))
    with pytest.raises(ConfigError, match=r"signing key file .*nope\.key: cannot read"):
        read_signing_key(tmp_path / "nope.key")


_PUSH = ["gains", "push", "--connect", "udpin:127.0.0.1:0", "--from", "g.yaml", "--profile", "ardupilot"]


@pytest.mark.parametrize("command", [["run", "--connect", "udpin:127.0.0.1:0"], ["bench", "loop"], _PUSH])
def test_cli_reports_a_missing_key_file_in_one_line(tmp_path: Path, command: list[str]) -> None:
    missing = tmp_path / "missing.key"
    (tmp_path / "g.yaml").write_text("mode: rates\nroll: {kp: 0.1, ki: 0.1, kd: 0.0}\n")
    done = subprocess.run(
        [sys.executable, "-m", "a2cpid_mav", *command, "--signing-key", str(missing)],
        capture_output=True, text=True, timeout=60, cwd=tmp_path, check=False,
    )  # fmt: skip
    assert done.returncode == 2, done.stderr
    assert f"signing key file {missing}: cannot read" in done.stderr
    assert "Traceback" not in done.stderr


@pytest.mark.slow
def test_daemon_flies_the_signed_sitl_and_signs_everything(tmp_path: Path) -> None:
    key = _key(tmp_path)
    with sitl_flight(tmp_path, "--lockstep", "--signing-key", str(key)) as flight:
        summary = flight.fly(
            _signed(flight_config("rates"), key), RunOptions(duration_s=3.0, log_dir=tmp_path)
        )
        assert flight.daemon is not None
        stats = flight.daemon.conn.stats
    assert summary.steps >= 250, "the SITL took our signed arm, mode and control messages"
    assert stats.signature_errors == 0 and stats.frames_ok > 1000
    (tlog,) = tmp_path.glob("a2cpid-*.tlog")
    sent = [m for _, m in TlogReader(tlog) if m.get_srcComponent() == 191]
    assert len(sent) >= 250
    assert all(bytes(m.get_msgbuf())[2] & 1 for m in sent), "every frame the companion sent is signed"


@pytest.mark.slow
@pytest.mark.parametrize("sitl_key", [None, "another passphrase"])
def test_companion_ignores_unsigned_or_wrongly_signed_telemetry(tmp_path: Path, sitl_key: str | None) -> None:
    ours = _key(tmp_path)
    extra = () if sitl_key is None else ("--signing-key", str(_key(tmp_path, sitl_key, "sitl.key")))
    with sitl_flight(tmp_path, *extra) as flight:
        config = _signed(flight_config("rates"), ours)
        config = dataclasses.replace(
            config,
            link=dataclasses.replace(config.link, connect=flight.sitl.companion_url, heartbeat_wait_s=1.5),
        )
        connection = open_connection(config, None)
        try:
            with pytest.raises(LinkError, match="no autopilot heartbeat") as refused:
                connection.wait_heartbeat(1.5)
            stats = connection.stats
        finally:
            connection.close()
    assert stats.frames_ok == 0 and stats.signature_errors > 50, "all of it arrived, none was accepted"
    hint = "failed our signature check: the vehicle signs with another key or not at all (check --signing-key"
    assert f"; {stats.signature_errors} of them {hint}" in str(refused.value)


@pytest.mark.slow
def test_an_unsigned_companion_told_that_the_vehicle_signs_when_its_command_goes_unanswered(
    tmp_path: Path,
) -> None:
    from pymavlink.dialects.v20 import ardupilotmega as mavlink2

    from a2cpid_mav.errors import CommandError
    from a2cpid_mav.mavlink.exchange import RetryPolicy

    with sitl_flight(tmp_path, "--signing-key", str(_key(tmp_path))) as flight:
        config = flight_config("rates")  # no key: it hears the vehicle, the vehicle ignores it
        config = dataclasses.replace(
            config, link=dataclasses.replace(config.link, connect=flight.sitl.companion_url)
        )
        connection = open_connection(config, None)
        try:
            connection.wait_heartbeat(10.0)
            with pytest.raises(CommandError) as info:
                connection.command(
                    mavlink2.MAV_CMD_SET_MESSAGE_INTERVAL,
                    [float(mavlink2.MAVLINK_MSG_ID_ATTITUDE), 1e4],
                    policy=RetryPolicy(timeout_s=0.2, retries=1),
                )
        finally:
            connection.close()
    message = str(info.value)
    assert message.startswith("MAV_CMD_SET_MESSAGE_INTERVAL (511): no COMMAND_ACK"), message
    assert "the vehicle signs its messages" in message and "--signing-key FILE" in message
