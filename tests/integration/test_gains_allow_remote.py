"""``gains push --allow-remote`` listening on every interface (udpin:0.0.0.0) meets the SITL over UDP;
without the option the same URL is refused before anything is sent."""

from __future__ import annotations

from pathlib import Path

import pytest

from a2cpid_mav.cli import main
from a2cpid_mav.sitl_process import free_udp_port, start_sitl

pytestmark = pytest.mark.slow


def test_push_dry_run_listens_on_all_interfaces_only_with_allow_remote(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    port = free_udp_port()
    gains = tmp_path / "gains.yaml"
    gains.write_text("mode: rates\nroll: {kp: 5.0, ki: 0.0, kd: 0.0}\n")  # ATC_ANG_RLL_P 4.5 -> 5
    argv = ["gains", "push", "--connect", f"udpin:0.0.0.0:{port}", "--profile", "ardupilot"]
    argv += ["--from", str(gains), "--dry-run", "--heartbeat-wait", "5"]
    sitl = start_sitl(
        port=port, params_path=tmp_path / "eeprom.params", extra_args=["--lockstep"],
        stderr_path=tmp_path / "sitl.err",
    )  # fmt: skip
    try:
        assert main(argv) == 4
        assert "non-loopback address '0.0.0.0'" in capsys.readouterr().err
        assert main([*argv, "--allow-remote"]) == 0
        out = capsys.readouterr().out
        assert "ATC_ANG_RLL_P" in out and "+11.1%" in out and "dry run: 1 param(s) would change" in out
    finally:
        sitl.stop()
