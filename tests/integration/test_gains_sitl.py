"""gains push / revert against the SITL over real UDP: onboard gains change, and so does the step response.

The SITL runs in lock-step, so its time moves only with our SET_ATTITUDE_TARGET commands: the two step
responses are flown from the same hover with the same command sequence, and differ only by the pushed
gain. Pushing happens while time stands still (params are answered at once).
"""

from __future__ import annotations

import itertools
import math
from pathlib import Path

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from a2cpid_mav.cli import main
from a2cpid_mav.gains.backup import read_backup

from .daemon_harness import GroundStation, read_param, sitl_flight

pytestmark = pytest.mark.slow

STEP_RAD = math.radians(10.0)
ATTITUDE_ID = 30
IGNORE_BODY_RATES = 7  # SET_ATTITUDE_TARGET type_mask: use the quaternion and the thrust


class Pilot:
    """Flies the lock-step SITL from the ground station: one attitude target per 10 ms control period."""

    def __init__(self, gcs: GroundStation) -> None:
        self.gcs = gcs
        self.last_ms = -1
        gcs.conn.command(mavlink2.MAV_CMD_SET_MESSAGE_INTERVAL, [ATTITUDE_ID, 10_000])

    def fly(self, periods: int, roll_rad: float, thrust: float) -> list[tuple[float, float]]:
        """``periods`` commands of roll ``roll_rad`` (level pitch, yaw 0); the (t_s, roll_rad) that follow."""
        q = [math.cos(roll_rad / 2), math.sin(roll_rad / 2), 0.0, 0.0]
        trace = []
        for _ in range(periods):
            self.gcs.conn.send(
                mavlink2.MAVLink_set_attitude_target_message(0, 1, 1, IGNORE_BODY_RATES, q, 0, 0, 0, thrust)
            )
            trace.append(self._next_attitude())
        return trace

    def _next_attitude(self) -> tuple[float, float]:
        for _ in range(200):
            for msg in self.gcs.conn.poll(0.05):
                if msg.get_type() == "ATTITUDE" and msg.time_boot_ms > self.last_ms:
                    self.last_ms = msg.time_boot_ms
                    return msg.time_boot_ms / 1000.0, float(msg.roll)
        raise AssertionError("no new ATTITUDE from the lock-step SITL")


def rise_time_s(trace: list[tuple[float, float]], target: float) -> float:
    """10 % -> 90 % rise time of a step to ``target`` [s], linearly interpolated."""

    def crossing(level: float) -> float:
        for (t0, y0), (t1, y1) in itertools.pairwise(trace):
            if y0 < level <= y1:
                return t0 + (level - y0) / (y1 - y0) * (t1 - t0)
        raise AssertionError(f"the response never reached {level:.3f} rad")

    return crossing(0.9 * target) - crossing(0.1 * target)


def _push(url: str, gains: Path, tmp_path: Path, *extra: str) -> int:
    argv = ["gains", "push", "--connect", url, "--profile", "ardupilot", "--from", str(gains)]
    return main([*argv, "--backup-dir", str(tmp_path / "backups"), *extra])


def test_push_changes_the_onboard_gain_and_the_step_response_then_revert(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    gains = tmp_path / "gains.yaml"
    gains.write_text("mode: rates\nroll: {kp: 3.0, ki: 0.0, kd: 0.05}\n")  # ATC_ANG_RLL_P 4.5 -> 3.0
    with sitl_flight(tmp_path, "--lockstep") as flight:
        url = flight.sitl.companion_url
        gcs = GroundStation(flight.gcs_port)
        try:
            gcs.hello()
            pilot = Pilot(gcs)
            gcs.set_mode("GUIDED")
            gcs.arm()
            pilot.fly(100, 0.0, 0.8)  # climb (thrust is a climb-rate request)
            pilot.fly(100, 0.0, 0.5)  # hover
            before = pilot.fly(80, STEP_RAD, 0.5)
            pilot.fly(150, 0.0, 0.5)  # back to level hover

            # Armed: refused, nothing changed.
            assert _push(url, gains, tmp_path, "--yes") == 7
            assert "armed" in capsys.readouterr().err
            assert read_param(gcs, "ATC_ANG_RLL_P") == 4.5

            assert _push(url, gains, tmp_path, "--yes", "--allow-armed") == 0
            out = capsys.readouterr().out
            assert "ATC_ANG_RLL_P" in out and "-33.3%" in out and "confirmed by its echo" in out
            assert read_param(gcs, "ATC_ANG_RLL_P") == pytest.approx(3.0)
            assert read_param(gcs, "ATC_ANG_PIT_P") == 4.5  # not in the gains file

            after = pilot.fly(80, STEP_RAD, 0.5)
            pilot.fly(150, 0.0, 0.5)
            rise_before, rise_after = rise_time_s(before, STEP_RAD), rise_time_s(after, STEP_RAD)
            print(
                f"roll 10 deg step rise time: angle P 4.5 {rise_before:.3f} s, angle P 3.0 {rise_after:.3f} s"
            )
            # A first-order angle loop rises in 2.2 / ANG_P: 1.5 times slower; the rate loop adds lag.
            assert 1.25 < rise_after / rise_before < 1.75

            backups = sorted((tmp_path / "backups").glob("gains-backup-*-push-*.yaml"))
            assert len(backups) == 1
            backup = read_backup(backups[0])
            assert [(p.name, p.value, p.type) for p in backup.params] == [("ATC_ANG_RLL_P", 4.5, 9)]
            assert backup.sysid == 1 and backup.profile == "ardupilot"

            revert = ["gains", "revert", "--connect", url, "--backup", str(backups[0]), "--yes"]
            assert main([*revert, "--backup-dir", str(tmp_path / "backups")]) == 7  # armed
            assert main([*revert, "--backup-dir", str(tmp_path / "backups"), "--allow-armed"]) == 0
            assert read_param(gcs, "ATC_ANG_RLL_P") == 4.5
            again = pilot.fly(80, STEP_RAD, 0.5)
            assert rise_time_s(again, STEP_RAD) == pytest.approx(rise_before, rel=0.05)
        finally:
            gcs.close()


def test_torque_state_push_uses_the_vehicle_full_scale(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from tests.unit.gains.test_dump import make_state

    state = tmp_path / "torque.a2s"
    controller = make_state(state, mode="torque")
    with sitl_flight(tmp_path, "--lockstep") as flight:
        gcs = GroundStation(flight.gcs_port)
        try:
            gcs.hello()
            fs = read_param(gcs, "SIM_ACT_RLL_N")
            argv = ["gains", "push", "--connect", flight.sitl.companion_url, "--profile", "ardupilot"]
            argv += ["--state", str(state), "--yes", "--max-change", "1000", "--dry-run"]
            code = main(argv)
            out = capsys.readouterr().out
            assert f"roll full scale {fs:.6g} N from vehicle param SIM_ACT_RLL_N" in out
            kp, _ki, kd = (0.5, 0.0, 0.2) + controller.last_dynamic_gains[0]
            assert f"{kd / fs:.6g}" in out  # ATC_RAT_RLL_P = Kd / FS
            assert f"{kp / kd:.6g}" in out  # ATC_ANG_RLL_P = Kp / Kd
            # The learned Ki increments are tiny and of either sign: a negative rate I is out of bounds.
            assert code in (0, 7)
            assert read_param(gcs, "ATC_RAT_RLL_P") == pytest.approx(0.135)  # dry run
        finally:
            gcs.close()
