"""The SITL over real UDP on loopback (ephemeral ports): params, commands, offboard control, lockstep."""

from __future__ import annotations

import math
import time
from pathlib import Path
from typing import Any

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from sitl.params import REAL32

from .conftest import Gcs, run_sitl

ARMED = mavlink.MAV_MODE_FLAG_SAFETY_ARMED


def fetch_params(gcs: Gcs) -> dict[int, Any]:
    gcs.send(gcs.mav.param_request_list_encode(1, 1))
    got: dict[int, Any] = {}
    first = gcs.wait_type("PARAM_VALUE")
    got[first.param_index] = first
    while len(got) < first.param_count:
        m = gcs.wait_type("PARAM_VALUE", 2.0)
        got[m.param_index] = m
    return got


def read_param(gcs: Gcs, name: str) -> Any:
    gcs.send(gcs.mav.param_request_read_encode(1, 1, name.encode(), -1))
    return gcs.wait_type("PARAM_VALUE", pred=lambda m: m.param_id == name)


def test_params_list_set_refuse_and_persist(gcs: Gcs, tmp_path: Path) -> None:
    pfile = tmp_path / "eeprom.params"
    with run_sitl(gcs.port, pfile) as sitl:
        got = fetch_params(gcs)
        n = len(sitl.v.params)
        assert sorted(got) == list(range(n)) and {m.param_count for m in got.values()} == {n}
        gcs.send(gcs.mav.param_set_encode(1, 1, b"ATC_RAT_RLL_P", 0.21, REAL32))
        echo = gcs.wait_type("PARAM_VALUE", pred=lambda m: m.param_id == "ATC_RAT_RLL_P")
        assert echo.param_value == pytest.approx(0.21) and echo.param_type == REAL32
        gcs.send(gcs.mav.param_set_encode(1, 1, b"ATC_ANG_PIT_P", 1000.0, REAL32))
        old = gcs.wait_type("PARAM_VALUE", pred=lambda m: m.param_id == "ATC_ANG_PIT_P")
        assert old.param_value == pytest.approx(4.5)
    gcs2 = Gcs()
    try:
        with run_sitl(gcs2.port, pfile):
            assert read_param(gcs2, "ATC_RAT_RLL_P").param_value == pytest.approx(0.21)
    finally:
        gcs2.close()


def test_mode_and_arm_in_heartbeat(gcs: Gcs, tmp_path: Path) -> None:
    with run_sitl(gcs.port, tmp_path / "p") as sitl:
        hb = gcs.wait_type("HEARTBEAT")
        assert (hb.type, hb.autopilot, hb.custom_mode) == (2, 3, 0) and not hb.base_mode & ARMED
        assert gcs.command(176, 1, 20).result == mavlink.MAV_RESULT_ACCEPTED
        assert gcs.wait_type("HEARTBEAT").custom_mode == 20
        assert gcs.command(400, 1).result == mavlink.MAV_RESULT_ACCEPTED
        hb = gcs.wait_type("HEARTBEAT")
        assert hb.base_mode & ARMED and hb.system_status == mavlink.MAV_STATE_ACTIVE
        assert gcs.command(400, 0).result == mavlink.MAV_RESULT_ACCEPTED
        assert not gcs.wait_type("HEARTBEAT").base_mode & ARMED
        assert not sitl.v.autopilot.armed


def test_bad_frames_and_other_sysid_ignored(gcs: Gcs, tmp_path: Path) -> None:
    with run_sitl(gcs.port, tmp_path / "p") as sitl:
        gcs.wait_type("HEARTBEAT")
        frame = bytearray(gcs.mav.param_request_read_encode(1, 1, b"ATC_RAT_RLL_P", -1).pack(gcs.mav))
        frame[-2] ^= 0x55
        gcs.send_raw(bytes(frame))
        gcs.send_raw(b"\xfd\xff\x00\x00" + bytes(40))
        gcs.send_raw(b"hello, vehicle")
        gcs.send(gcs.mav.command_long_encode(42, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0))  # arm for system 42
        assert read_param(gcs, "ATC_RAT_RLL_P").param_value == pytest.approx(0.135)
        c = sitl.ep.count
        assert c.rx_bad >= 3 and c.rx_other_target == 1
        assert not sitl.v.autopilot.armed


def _stream(gcs: Gcs, seconds: float, mask: int, rates: tuple[float, float, float], thrust: float) -> Any:
    end = time.monotonic() + seconds
    last = None
    while time.monotonic() < end:
        gcs.send(gcs.mav.set_attitude_target_encode(0, 1, 1, mask, (1.0, 0.0, 0.0, 0.0), *rates, thrust))
        gcs.pending.clear()
        for m in gcs.poll(0.02):
            if m.get_type() == "ATTITUDE":
                last = m
    return last


@pytest.mark.slow
def test_attitude_target_moves_vehicle_then_timeout_levels(gcs: Gcs, tmp_path: Path) -> None:
    with run_sitl(gcs.port, tmp_path / "p", "--speedup", "3") as sitl:
        gcs.wait_type("HEARTBEAT")
        gcs.send(gcs.mav.param_set_encode(1, 1, b"GUID_TIMEOUT", 0.5, REAL32))
        gcs.wait_type("PARAM_VALUE", pred=lambda m: m.param_id == "GUID_TIMEOUT")
        assert gcs.command(176, 1, 4).result == 0
        assert gcs.command(400, 1).result == 0
        _stream(gcs, 1.0, 0, (0.0, 0.0, 0.0), 0.8)  # climb (3 s of sim time at 1.5 m/s)
        pos = gcs.wait_type("LOCAL_POSITION_NED")
        assert pos.z < -2.0  # NED: up is negative
        att = _stream(gcs, 0.15, 128, (0.6, 0.0, 0.0), 0.5)  # roll right at 0.6 rad/s for ~0.45 s
        assert att is not None and att.roll > 0.15
        text = gcs.wait_type("STATUSTEXT", 5.0, lambda m: "offboard timeout" in m.text)
        assert text.severity == mavlink.MAV_SEVERITY_WARNING
        level = gcs.wait_type("ATTITUDE", 5.0, lambda m: abs(m.roll) < math.radians(1.0))
        assert abs(level.pitch) < math.radians(1.0)
        assert sitl.v.autopilot.failsafe and sitl.v.plant.s[2] > 1.5


def _lockstep_run(tmp_path: Path, tag: str) -> list[tuple[float, ...]]:
    scen = tmp_path / "scen.yaml"
    scen.write_text(
        "seed: 11\nreference: {ignored: true}\ndisturbances:\n  gusts: {preset: authors_code}\n"
        "  sensor_noise: {attitude_rad: 0.01, rate_rad_s: 0.02, position_m: 0.01}\n"
    )
    gcs = Gcs()
    trace: list[tuple[float, ...]] = []
    try:
        with run_sitl(gcs.port, tmp_path / f"{tag}.params", "--lockstep", "--scenario", str(scen)):
            assert gcs.wait_type("ATTITUDE").time_boot_ms == 0
            for msgid in (30, 32):  # ATTITUDE, LOCAL_POSITION_NED at the control rate, as a companion asks
                assert gcs.command(511, msgid, 10_000).result == 0
            assert gcs.command(176, 1, 4).result == 0
            assert gcs.command(400, 1).result == 0
            for k in range(150):
                thrust = 0.8 if k < 80 else 0.5
                rates = (0.3 * math.sin(k / 10), 0.2 * math.cos(k / 7), 0.0)
                gcs.send(
                    gcs.mav.set_attitude_target_encode(0, 1, 1, 128, (1.0, 0.0, 0.0, 0.0), *rates, thrust)
                )
                t_ms = 10 * (k + 1)
                att = gcs.wait_type("ATTITUDE", pred=lambda m, t=t_ms: m.time_boot_ms == t)
                pos = gcs.wait_type("LOCAL_POSITION_NED", pred=lambda m, t=t_ms: m.time_boot_ms == t)
                trace.append((att.time_boot_ms, att.roll, att.pitch, att.yaw, att.rollspeed, pos.z, pos.vz))
            # Idle: telemetry keeps coming (every 100 ms), time stands still.
            resent = [gcs.wait_type("ATTITUDE", 1.0) for _ in range(3)]
            assert {m.time_boot_ms for m in resent} == {1500}
    finally:
        gcs.close()
    return trace


@pytest.mark.slow
def test_lockstep_is_deterministic(tmp_path: Path) -> None:
    a = _lockstep_run(tmp_path, "a")
    b = _lockstep_run(tmp_path, "b")
    assert a == b
    assert a[-1][5] < -0.5  # it climbed
    assert len({row[1] for row in a}) > 100  # and the attitude really varied


def test_udpin_replies_to_last_sender(tmp_path: Path) -> None:
    import socket

    probe = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    probe.bind(("127.0.0.1", 0))
    port = probe.getsockname()[1]
    probe.close()
    from sitl.cli import build_sitl, run_parser

    args = run_parser().parse_args(
        ["--out", f"udpin:127.0.0.1:{port}", "--params", str(tmp_path / "p"), "--quiet"]
    )
    sitl = build_sitl(args)
    import threading

    stop = threading.Event()
    th = threading.Thread(target=sitl.serve, args=(stop.is_set,), daemon=True)
    th.start()
    gcs = Gcs()
    try:
        gcs.peer = ("127.0.0.1", port)
        gcs.send(gcs.mav.heartbeat_encode(6, 8, 0, 0, 0))
        assert gcs.wait_type("HEARTBEAT", 3.0).autopilot == mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA
    finally:
        stop.set()
        th.join(5)
        sitl.t.close()
        gcs.close()
