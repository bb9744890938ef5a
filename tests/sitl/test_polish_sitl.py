"""Polish of the SITL's surface: --version, the defaults in --help, docs/sitl.md in step with the parser,
error wording (unknown airframe, number ranges) and the geofence health bit of SYS_STATUS."""

from __future__ import annotations

import argparse
import re
from importlib import metadata
from pathlib import Path

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from sitl import messages
from sitl.airframe import load_airframe
from sitl.cli import bench_parser, main, run_parser
from sitl.errors import ConfigError
from sitl.params import ParamStore
from sitl.scenario import load_scenario
from sitl.vehicle import Vehicle

ROOT = Path(__file__).resolve().parents[2]
SITL_DOC = ROOT / "docs" / "sitl.md"
KNOWN_AIRFRAMES = "airframe names: luukkonen, paper, paper_code, paper_heavy_lift"


def _help_of(parser: argparse.ArgumentParser, option: str) -> str:
    (action,) = [a for a in parser._actions if option in a.option_strings]
    return action.help or ""


def _options(parser: argparse.ArgumentParser) -> set[str]:
    return {s for a in parser._actions for s in a.option_strings if s.startswith("--") and s != "--help"}


def _synopsis() -> str:
    """The fenced block at the top of docs/sitl.md: the command lines."""
    return SITL_DOC.read_text().split("```")[1]


def _option_table() -> str:
    text = SITL_DOC.read_text()
    return text[text.index("| option | meaning |") : text.index("While running")]


def test_version_prints_the_installed_distributions_version(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exit_info:
        main(["--version"])
    assert exit_info.value.code == 0
    assert capsys.readouterr().out.strip() == f"a2cpid-sitl {metadata.version('a2cpid_mav')}"


def test_help_gives_the_defaults_of_params_and_of_bench_airframe() -> None:
    assert "(default ./eeprom.params)" in _help_of(run_parser(), "--params")
    assert "(default paper)" in _help_of(bench_parser(), "--airframe")


def test_the_synopsis_and_the_option_table_of_docs_sitl_md_have_every_option() -> None:
    synopsis, table = _synopsis(), _option_table()
    for option in sorted(_options(run_parser())):
        assert re.search(rf"{option}\b", synopsis), f"{option} missing from the synopsis of docs/sitl.md"
        assert f"`{option}" in table, f"{option} missing from the option table of docs/sitl.md"
    bench_line = next(line for line in synopsis.splitlines() if line.startswith("a2cpid-sitl bench"))
    for option in sorted(_options(bench_parser())):
        assert option in bench_line, f"{option} missing from the bench synopsis of docs/sitl.md"


def test_the_docs_status_line_does_not_say_the_signing_counters_need_signing() -> None:
    text = " ".join(SITL_DOC.read_text().split())
    assert "and with signing the unsigned" not in text
    assert "always shown" in text


def test_the_mavproxy_recipe_turns_param_ftp_off_on_the_command_line() -> None:
    text = " ".join(SITL_DOC.read_text().split())
    assert '--cmd "set param_ftp 0"' in text
    assert "(then `set param_ftp 0`" not in text


def test_an_unknown_airframe_option_names_the_option_and_the_airframes(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["--airframe", "nosuch", "--params", str(tmp_path / "e.params"), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert "--airframe nosuch: no airframe file" in err and KNOWN_AIRFRAMES in err
    assert main(["bench", "--airframe", "nosuch"]) == 2
    err = capsys.readouterr().err
    assert "--airframe nosuch: no airframe file" in err and KNOWN_AIRFRAMES in err


def test_an_unknown_airframe_in_a_scenario_names_the_key_and_the_airframes(tmp_path: Path) -> None:
    scenario = tmp_path / "s.yaml"
    scenario.write_text("airframe: nosuch\n")
    with pytest.raises(ConfigError) as info:
        load_scenario(scenario)
    message = str(info.value)
    assert message.startswith(f"{scenario}: key 'airframe': no airframe file")
    assert KNOWN_AIRFRAMES in message


def test_an_airframe_path_in_a_scenario_still_loads(tmp_path: Path) -> None:
    scenario = tmp_path / "s.yaml"
    scenario.write_text(f"airframe: {ROOT / 'configs' / 'airframes' / 'luukkonen.yaml'}\n")
    assert load_scenario(scenario).airframe.endswith("luukkonen.yaml")


@pytest.mark.parametrize(
    ("body", "expected"),
    [
        ("disturbances:\n  gusts: {yaw_scale: -1.5}\n", "expected a number in [0, 100], got -1.5"),
        ("disturbances:\n  gusts: {tau_s: -1}\n", "expected a number in [0.001, 100] s, got -1"),
        ("disturbances:\n  gusts: {rho: true}\n", "expected a number in [0, 1000] rad/s^2/sqrt(s), got True"),
    ],
)
def test_a_number_out_of_range_reads_without_a_stray_space(tmp_path: Path, body: str, expected: str) -> None:
    scenario = tmp_path / "s.yaml"
    scenario.write_text(body)
    with pytest.raises(ConfigError) as info:
        load_scenario(scenario)
    assert str(info.value).endswith(f"{expected} (line 2)")


def _sys_status() -> mavlink.MAVLink_sys_status_message:
    vehicle = Vehicle(load_airframe("paper"), ParamStore(None))
    vehicle.step()  # level on the ground: the pre-arm checks pass
    data = messages.sys_status(mavlink.MAVLink(None, srcSystem=1, srcComponent=1), vehicle)
    (msg,) = mavlink.MAVLink(None).parse_buffer(data)
    return msg


def test_sys_status_reports_no_fence_and_no_fence_breach() -> None:
    msg = _sys_status()
    fence = mavlink.MAV_SYS_STATUS_GEOFENCE
    assert not msg.onboard_control_sensors_present & fence
    assert not msg.onboard_control_sensors_enabled & fence
    assert msg.onboard_control_sensors_health & fence, "a clear health bit reads as a fence breach"
    assert msg.onboard_control_sensors_present == msg.onboard_control_sensors_enabled
    assert msg.onboard_control_sensors_health == msg.onboard_control_sensors_present | fence
