"""The MAVLink endpoint as a pure state object: bytes in, bytes out (no sockets)."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from sitl import messages as msgs
from sitl.airframe import load_airframe
from sitl.autopilot import Mode, quat_to_euler_frd
from sitl.endpoint import Endpoint, _new_parser, _parse_datagram
from sitl.params import INT32, REAL32, ParamStore
from sitl.scenario import Scenario
from sitl.vehicle import Vehicle
from sitl.wire import pack_fields


class Peer:
    """In-memory ground station attached to link 0 of an endpoint."""

    def __init__(self, ep: Endpoint, sysid: int = 255) -> None:
        self.ep = ep
        self.mav = mavlink.MAVLink(None, srcSystem=sysid, srcComponent=190)
        self.rx = mavlink.MAVLink(None)
        self.rx.robust_parsing = True

    def send(self, msg: Any) -> list[Any]:
        data = bytes(msg.pack(self.mav))
        self.mav.seq = (self.mav.seq + 1) % 256
        return self.send_raw(data)

    def send_raw(self, data: bytes) -> list[Any]:
        self.ep.receive(0, data)
        return self.drain()

    def drain(self) -> list[Any]:
        out = []
        for frame in self.ep.links[0].out:
            out += self.rx.parse_buffer(frame) or []
        self.ep.links[0].out.clear()
        assert all(m.get_type() != "BAD_DATA" for m in out)
        return out


def make(tmp_path: Path | None = None) -> tuple[Endpoint, Peer]:
    params = ParamStore(tmp_path / "eeprom.params" if tmp_path else None)
    ep = Endpoint(Vehicle(load_airframe("paper"), params), ["test"])
    return ep, Peer(ep)


def of_type(messages: list[Any], mtype: str) -> list[Any]:
    return [m for m in messages if m.get_type() == mtype]


def _decode(frames: list[bytes]) -> list[Any]:
    rx = mavlink.MAVLink(None)
    return [m for frame in frames for m in rx.parse_buffer(frame) or []]


def test_param_list_complete_and_consistent() -> None:
    ep, peer = make()
    values = of_type(peer.send(peer.mav.param_request_list_encode(1, 1)), "PARAM_VALUE")
    n = len(ep.params)
    assert len(values) == n
    assert sorted(v.param_index for v in values) == list(range(n))
    assert {v.param_count for v in values} == {n}
    names = [v.param_id for v in values]
    assert len(set(names)) == n
    for name in ("ATC_RAT_RLL_P", "ATC_ANG_YAW_P", "PSC_ACCZ_I", "GUID_OPTIONS", "SIM_ACT_YAW_NM"):
        assert name in names
    by = {v.param_id: v for v in values}
    assert by["ATC_RAT_RLL_P"].param_type == REAL32
    assert by["ATC_RAT_RLL_P"].param_value == pytest.approx(0.135)
    assert by["GUID_OPTIONS"].param_type == INT32
    assert by["SIM_ACT_THR_N"].param_value == pytest.approx(2 * 0.65 * 9.81, rel=1e-6)


def test_a_datagram_of_many_list_requests_or_sets_is_answered_and_saved_once(tmp_path: Path) -> None:
    # Before: 4000 requests in one datagram queued 224000 PARAM_VALUEs (2.5 s without streams), and
    # each PARAM_SET of a datagram rewrote the parameter file.
    ep, peer = make(tmp_path)
    n = len(ep.params)
    request = bytes(peer.mav.param_request_list_encode(1, 1).pack(peer.mav))
    values = of_type(peer.send_raw(request * 4000), "PARAM_VALUE")
    assert sorted(v.param_index for v in values) == list(range(n))
    saves = []
    save = ep.params.save
    ep.params.save = lambda: saves.append(save())  # type: ignore[method-assign]
    frames = b"".join(
        bytes(peer.mav.param_set_encode(1, 1, b"ATC_RAT_RLL_P", 0.1 + k / 1e4, REAL32).pack(peer.mav))
        for k in range(500)
    )
    echoes = of_type(peer.send_raw(frames), "PARAM_VALUE")
    assert len(echoes) == 500 and saves == [None]
    assert "ATC_RAT_RLL_P 0.1499" in (tmp_path / "eeprom.params").read_text()


def test_param_read_by_name_and_index() -> None:
    _, peer = make()
    (v,) = peer.send(peer.mav.param_request_read_encode(1, 1, b"ATC_RAT_YAW_P", -1))
    assert v.param_id == "ATC_RAT_YAW_P" and v.param_value == pytest.approx(0.18)
    (w,) = peer.send(peer.mav.param_request_read_encode(1, 1, b"", v.param_index))
    assert w.param_id == "ATC_RAT_YAW_P"
    assert peer.send(peer.mav.param_request_read_encode(1, 1, b"NO_SUCH_PARAM", -1)) == []


def test_param_set_echo_refusal_and_persistence(tmp_path: Path) -> None:
    ep, peer = make(tmp_path)
    (echo,) = of_type(
        peer.send(peer.mav.param_set_encode(1, 1, b"ATC_RAT_RLL_P", 0.2, REAL32)), "PARAM_VALUE"
    )
    assert echo.param_id == "ATC_RAT_RLL_P" and echo.param_value == pytest.approx(0.2)
    assert echo.param_type == REAL32
    out = peer.send(peer.mav.param_set_encode(1, 1, b"ATC_RAT_RLL_P", 50.0, REAL32))
    (refused,) = of_type(out, "PARAM_VALUE")
    assert refused.param_value == pytest.approx(0.2)  # old value echoed
    assert of_type(out, "STATUSTEXT")
    (ro,) = of_type(peer.send(peer.mav.param_set_encode(1, 1, b"SIM_ACT_THR_N", 1.0, REAL32)), "PARAM_VALUE")
    assert ro.param_value == pytest.approx(ep.v.full_thrust_n, rel=1e-6)
    reloaded = ParamStore(tmp_path / "eeprom.params")
    reloaded.load()
    assert reloaded["ATC_RAT_RLL_P"] == pytest.approx(0.2)


def test_commands_ack_to_sender() -> None:
    ep, peer = make()

    def cmd(c: int, *p: float) -> tuple[int, list[Any]]:
        out = peer.send(peer.mav.command_long_encode(1, 1, c, 0, *[*p, 0, 0, 0, 0, 0, 0, 0][:7]))
        (ack,) = of_type(out, "COMMAND_ACK")
        assert ack.command == c and ack.target_system == 255 and ack.target_component == 190
        return ack.result, out

    res, out = cmd(176, 1, 4)
    assert res == mavlink.MAV_RESULT_ACCEPTED and ep.ap.mode == Mode.GUIDED
    assert of_type(out, "HEARTBEAT")[0].custom_mode == 4  # heartbeat right after the change
    assert cmd(176, 1, 99)[0] == mavlink.MAV_RESULT_FAILED
    ep.v.step()
    res, out = cmd(400, 1)
    assert res == mavlink.MAV_RESULT_ACCEPTED and ep.ap.armed
    assert of_type(out, "HEARTBEAT")[0].base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED
    assert cmd(400, 0)[0] == mavlink.MAV_RESULT_ACCEPTED and not ep.ap.armed
    res, out = cmd(512, 148)
    (ver,) = of_type(out, "AUTOPILOT_VERSION")
    assert ver.capabilities == msgs.CAPABILITIES
    for cap in ("MAVLINK2", "SET_ATTITUDE_TARGET", "MISSION_INT", "COMMAND_INT", "PARAM_ENCODE_C_CAST"):
        assert ver.capabilities & getattr(mavlink, "MAV_PROTOCOL_CAPABILITY_" + cap)
    assert of_type(cmd(512, 242)[1], "HOME_POSITION")
    assert of_type(cmd(410)[1], "HOME_POSITION")
    assert of_type(cmd(520, 1)[1], "AUTOPILOT_VERSION")
    assert cmd(20)[0] == mavlink.MAV_RESULT_ACCEPTED and ep.ap.mode == Mode.RTL  # NAV_RETURN_TO_LAUNCH


def test_takeoff_climbs_in_guided_to_its_altitude_and_holds_and_nav_land_lands() -> None:
    ep, peer = make()

    def cmd(c: int, *p: float) -> int:
        (ack,) = of_type(peer.send(peer.mav.command_long_encode(1, 1, c, 0, *p)), "COMMAND_ACK")
        assert ack.command == c
        return int(ack.result)

    takeoff_2m = (mavlink.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, math.nan, 0, 0, 2.0)
    ep.v.step()
    assert cmd(*takeoff_2m) == mavlink.MAV_RESULT_FAILED  # STABILIZE
    assert cmd(176, 1, 4, 0, 0, 0, 0, 0) == mavlink.MAV_RESULT_ACCEPTED
    assert cmd(*takeoff_2m) == mavlink.MAV_RESULT_FAILED  # disarmed
    assert cmd(400, 1, 0, 0, 0, 0, 0, 0) == mavlink.MAV_RESULT_ACCEPTED
    assert cmd(mavlink.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, -1.0) == mavlink.MAV_RESULT_FAILED  # below
    assert cmd(*takeoff_2m) == mavlink.MAV_RESULT_ACCEPTED
    heights = []
    for _ in range(8):
        ep.v.advance(1_000_000)
        heights.append(float(ep.v.plant.s[2]))
    assert 0.5 < heights[0] < 1.5  # WPNAV_SPEED_UP 2.5 m/s, WPNAV_ACCEL_Z 1 m/s^2 to stop
    assert max(heights) < 2.4 and all(abs(z - 2.0) < 0.1 for z in heights[-3:]), heights  # holds 2 m
    assert cmd(*takeoff_2m) == mavlink.MAV_RESULT_FAILED  # already flying
    assert cmd(mavlink.MAV_CMD_NAV_LAND, 0, 0, 0, 0, 0, 0, 0) == mavlink.MAV_RESULT_ACCEPTED
    assert ep.ap.mode == Mode.LAND
    ep.v.advance(6_000_000)  # LAND_SPEED 0.5 m/s, then disarmed a second after touch-down
    assert ep.v.landed and not ep.ap.armed


def _drifting(
    mode: Mode, yaw_rad: float = 0.0, altitude_m: float = 3.0, params: tuple[tuple[str, float], ...] = ()
) -> tuple[Endpoint, tuple[float, float]]:
    """Airborne at ``altitude_m``, turned to heading ``yaw_rad``, after 1.5 s of a 10 degree roll (2 m/s),
    then switched to ``mode``; the endpoint and where the vehicle was at the switch."""
    ep, _ = make()
    for name, value in params:
        assert ep.params.set(name, value).ok
    ep.v.step()
    ep.ap.set_mode(Mode.GUIDED)
    ep.ap.arm(force=False)
    assert ep.ap.takeoff(altitude_m, ep.v.landed)[0]
    ep.v.advance(4_000_000)
    half_yaw = -yaw_rad / 2.0  # FRD yaw is the paper's -psi
    for roll_deg, periods in ((0.0, 400), (10.0, 150)):  # turn to the heading, then roll
        half_roll = math.radians(roll_deg) / 2.0
        q = (
            math.cos(half_roll) * math.cos(half_yaw),
            math.sin(half_roll) * math.cos(half_yaw),
            -math.sin(half_roll) * math.sin(half_yaw),
            math.cos(half_roll) * math.sin(half_yaw),
        )
        for _ in range(periods):
            ep.ap.offboard_attitude(ep.v.time_us, 0, q, (0.0, 0.0, 0.0), 0.5)
            ep.v.advance(10_000)
    assert math.hypot(ep.v.plant.s[6], ep.v.plant.s[7]) > 1.5
    at_switch = (float(ep.v.plant.s[0]), float(ep.v.plant.s[1]))
    ep.ap.set_mode(mode)
    return ep, at_switch


@pytest.mark.parametrize("mode", [Mode.BRAKE, Mode.LOITER])
@pytest.mark.parametrize("yaw_deg", [0.0, 90.0, -135.0, 180.0])
def test_brake_and_loiter_stop_the_vehicle_and_hold_where_it_stopped(mode: Mode, yaw_deg: float) -> None:
    # Before: no such modes (FAILED: MAVSDK's Offboard.stop and Action.hold ask for BRAKE), and the
    # vehicle kept its speed in every mode.
    ep, at_switch = _drifting(mode, math.radians(yaw_deg))
    ep.v.advance(5_000_000)
    held = (float(ep.v.plant.s[0]), float(ep.v.plant.s[1]))
    assert math.dist(held, at_switch) < 2.0  # stopped within its stopping distance and a little
    ep.v.advance(5_000_000)
    s = ep.v.plant.s
    assert math.hypot(s[6], s[7]) < 0.05 and math.dist((s[0], s[1]), held) < 0.1
    assert abs(s[2] - 3.0) < 0.1 and ep.ap.armed


@pytest.mark.parametrize(
    ("pos_p", "vel_p", "accel_cm_s2"), [(2.0, 2.0, 50.0), (2.0, 6.0, 500.0), (0.5, 1.0, 250.0)]
)
def test_the_hold_settles_at_the_ends_of_its_parameter_ranges(
    pos_p: float, vel_p: float, accel_cm_s2: float
) -> None:
    # Before: a plain P speed demand against the acceleration limit swung 6.5 m at 1.8 m/s (2 / 2 / 50).
    ep, _ = _drifting(Mode.LOITER)
    for name, value in (("PSC_POSXY_P", pos_p), ("PSC_VELXY_P", vel_p), ("WPNAV_ACCEL", accel_cm_s2)):
        assert ep.params.set(name, value).ok
    ep.v.advance(30_000_000)
    speeds = []
    for _ in range(100):
        ep.v.advance(100_000)
        speeds.append(math.hypot(ep.v.plant.s[6], ep.v.plant.s[7]))
    assert max(speeds) < 0.05


def test_land_touches_down_level_though_it_brakes_on_the_way() -> None:
    # Before: braking at full acceleration to the ground, it touched down (and stayed: the plant
    # freezes a landed attitude) tilted 13 degrees (26 at WPNAV_ACCEL 500: then it could not be armed).
    ep, _ = _drifting(Mode.LAND, altitude_m=0.6)  # low, and still moving at about 2 m/s
    ep.v.advance(5_000_000)
    assert ep.v.landed and not ep.ap.armed
    assert abs(math.degrees(ep.v.plant.s[3])) < 5.0 and abs(math.degrees(ep.v.plant.s[4])) < 5.0
    assert ep.ap.prearm_failure() == ""


def test_land_holds_its_position_and_guided_nogps_does_not() -> None:
    ep, at_switch = _drifting(Mode.LAND)
    ep.v.advance(10_000_000)  # 3 m at LAND_SPEED 0.5 m/s, and the disarm a second after touch-down
    assert ep.v.landed and not ep.ap.armed
    assert math.dist((ep.v.plant.s[0], ep.v.plant.s[1]), at_switch) < 2.0
    ep, at_switch = _drifting(Mode.GUIDED_NOGPS)  # no position there: it levels and drifts on
    ep.v.advance(5_000_000)
    assert math.dist((ep.v.plant.s[0], ep.v.plant.s[1]), at_switch) > 8.0


def test_without_gps_the_position_modes_are_refused_while_armed() -> None:
    ep, peer = make()
    ep.v.step()
    assert ep.params.set("SIM_GPS_DISABLE", 1).ok

    def set_mode(mode: Mode) -> tuple[int, list[str]]:
        out = peer.send(peer.mav.command_long_encode(1, 1, 176, 0, 1, int(mode), 0, 0, 0, 0, 0))
        return int(of_type(out, "COMMAND_ACK")[0].result), [m.text for m in of_type(out, "STATUSTEXT")]

    # Disarmed any mode goes, as in ArduCopter, and the pre-arm check refuses to arm in it.
    assert set_mode(Mode.LOITER)[0] == mavlink.MAV_RESULT_ACCEPTED
    assert ep.ap.prearm_failure() == "PreArm: Need Position Estimate"
    assert ep.ap.arm(force=False) == (False, "PreArm: Need Position Estimate")

    def requested(msgid: int, mtype: str) -> Any:  # MAV_CMD_REQUEST_MESSAGE (512)
        out = peer.send(peer.mav.command_long_encode(1, 1, 512, 0, msgid, 0, 0, 0, 0, 0, 0))
        (message,) = of_type(out, mtype)
        return message

    gps = requested(24, "GPS_RAW_INT")
    assert gps.fix_type == mavlink.GPS_FIX_TYPE_NO_FIX and gps.satellites_visible == 0
    status = requested(1, "SYS_STATUS")
    assert status.onboard_control_sensors_present & mavlink.MAV_SYS_STATUS_SENSOR_GPS
    assert not status.onboard_control_sensors_health & mavlink.MAV_SYS_STATUS_SENSOR_GPS

    assert set_mode(Mode.ALT_HOLD)[0] == mavlink.MAV_RESULT_ACCEPTED
    assert ep.ap.arm(force=False) == (True, "")
    for mode in (Mode.GUIDED, Mode.LOITER, Mode.BRAKE):
        result, texts = set_mode(mode)
        assert result == mavlink.MAV_RESULT_FAILED and ep.ap.mode == Mode.ALT_HOLD
        assert f"Mode change failed: {mode.name} requires position" in texts
    assert set_mode(Mode.GUIDED_NOGPS)[0] == mavlink.MAV_RESULT_ACCEPTED


def test_a_gps_lost_in_a_position_mode_lands_without_holding_a_position() -> None:
    ep, at_switch = _drifting(Mode.LOITER)
    assert ep.params.set("SIM_GPS_DISABLE", 1).ok
    ep.v.advance(10_000)
    assert ep.ap.mode == Mode.LAND  # ArduCopter's EKF failsafe
    assert (2, "EKF failsafe: no position estimate, LAND") in ep.ap.texts
    ep.v.advance(3_000_000)
    assert math.dist((ep.v.plant.s[0], ep.v.plant.s[1]), at_switch) > 4.0  # nothing holds it: it drifts


def test_rtl_climbs_returns_home_waits_and_lands_there() -> None:
    # Before: no RTL (a switch to it FAILED, NAV_RETURN_TO_LAUNCH UNSUPPORTED).
    params = (("RTL_ALT", 500.0), ("RTL_LOIT_TIME", 2000.0), ("RTL_SPEED", 300.0))
    ep, _ = _drifting(Mode.GUIDED_NOGPS, math.radians(60.0), params=params)  # nothing holds it there
    ep.v.advance(3_000_000)
    at_switch = (float(ep.v.plant.s[0]), float(ep.v.plant.s[1]))
    assert math.hypot(*at_switch) > 6.0 and math.hypot(ep.v.plant.s[6], ep.v.plant.s[7]) > 1.5
    assert ep.ap.set_mode(Mode.RTL)
    track = []
    for _ in range(400):  # 40 s
        ep.v.advance(100_000)
        s = ep.v.plant.s
        track.append((float(s[0]), float(s[1]), float(s[2]), math.hypot(s[6], s[7]), ep.ap.armed))
    heights = [z for _, _, z, _, _ in track]
    assert 4.8 < max(heights) < 5.3, "climbed to RTL_ALT 5 m first"
    assert max(v for *_, v, _ in track) < 3.3, "returned at RTL_SPEED 3 m/s at most"
    top = next(i for i, z in enumerate(heights) if z > 4.8)
    assert math.dist(track[top][:2], at_switch) < 3.0, "held its position while climbing"
    assert ep.v.landed and not ep.ap.armed, "landed and disarmed"
    assert math.hypot(ep.v.plant.s[0], ep.v.plant.s[1]) < 1.0, "at home"
    assert any(t == "Land complete, disarming" for _, t in ep.ap.texts)


def test_rtl_from_above_its_altitude_returns_at_the_current_one() -> None:
    ep, _ = _drifting(Mode.RTL, params=(("RTL_ALT", 200.0), ("RTL_LOIT_TIME", 60000.0)))
    ep.v.advance(15_000_000)
    s = ep.v.plant.s
    assert abs(s[2] - 3.0) < 0.2 and math.hypot(s[0], s[1]) < 1.0 and ep.ap.armed  # waiting over home


def _hovering(altitude_m: float) -> Endpoint:
    """Taken off in GUIDED (NAV_TAKEOFF) and holding ``altitude_m`` over home."""
    ep, _ = make()
    ep.v.step()
    assert ep.ap.set_mode(Mode.GUIDED) and ep.ap.arm(force=False)[0]
    assert ep.ap.takeoff(altitude_m, ep.v.landed)[0]
    ep.v.advance(int(altitude_m / 2.5 * 1e6) + 4_000_000)  # WPNAV_SPEED_UP 2.5 m/s, and the slow-down
    assert abs(ep.v.plant.s[2] - altitude_m) < 0.1
    return ep


def test_rtl_from_60_m_stops_at_home_without_passing_it() -> None:
    # Before: the position hold's speed demand used all of WPNAV_ACCEL, leaving the speed loop no room:
    # RTL passed home by 3.6 m at 10 m/s before it came back.
    ep = _hovering(12.0)
    ep.v.plant.s[0] = 60.0  # 60 m north of home, hovering
    assert ep.params.set("RTL_ALT", 1000.0).ok  # below it: it returns at 12 m
    assert ep.ap.set_mode(Mode.RTL)
    north = []
    for _ in range(300):
        ep.v.advance(100_000)
        north.append(float(ep.v.plant.s[0]))
    assert math.hypot(ep.v.plant.s[6], ep.v.plant.s[7]) < 0.1
    assert min(north) > -0.5 and abs(north[-1]) < 0.1, min(north)


def test_rtl_on_the_ground_only_lands_whatever_the_height_reads() -> None:
    # Before: "on the ground" came from the measured height, so with position noise RTL selected on the
    # ground started its climb on 5 of 20 seeds (to RTL_ALT, 15 m).
    for seed in range(20):
        ep = Endpoint(Vehicle(load_airframe("paper"), ParamStore(None), Scenario(seed=seed)), ["test"])
        assert ep.params.set("SIM_NOISE_POS", 0.1).ok
        ep.v.step()
        assert ep.ap.set_mode(Mode.GUIDED) and ep.ap.arm(force=False)[0]
        assert ep.ap.set_mode(Mode.RTL)
        ep.v.advance(3_000_000)
        assert ep.v.plant.s[2] < 0.05 and not ep.ap.armed, seed


def test_a_forced_arm_in_rtl_after_a_disarm_mid_climb_does_not_climb_again() -> None:
    # Before: RTL's stage survived the disarm, and the forced arm resumed the climb to RTL_ALT.
    ep, _ = _drifting(Mode.RTL, altitude_m=1.0)
    ep.v.advance(500_000)  # climbing to RTL_ALT
    assert ep.ap.disarm(force=True, landed=False)[0]
    ep.v.advance(3_000_000)
    assert ep.v.landed
    assert ep.ap.arm(force=True)[0]
    ep.v.advance(3_000_000)
    assert ep.v.plant.s[2] < 0.05 and not ep.ap.armed, "it only landed (and disarmed) again"


def test_land_does_not_fly_back_to_a_position_held_before_the_gps_went_away() -> None:
    # Before: LAND kept the position it held; after 4 s without GPS, drifting 12 m, it flew back there.
    ep, _ = _drifting(Mode.LAND, altitude_m=8.0)
    ep.v.advance(2_000_000)  # holding where it stopped
    held = (float(ep.v.plant.s[0]), float(ep.v.plant.s[1]))
    assert ep.params.set("SIM_GPS_DISABLE", 1).ok
    ep.v.plant.s[6] = 3.0  # a push north: nothing holds it now
    ep.v.advance(4_000_000)
    drifted = (float(ep.v.plant.s[0]), float(ep.v.plant.s[1]))
    assert math.dist(drifted, held) > 10.0
    assert ep.params.set("SIM_GPS_DISABLE", 0).ok
    ep.v.advance(4_000_000)
    here = (float(ep.v.plant.s[0]), float(ep.v.plant.s[1]))
    assert math.dist(here, drifted) < 4.0, "it stops where it is (its stopping point), not back there"


def test_land_descends_fast_down_to_land_alt_low_then_at_land_speed() -> None:
    ep = _hovering(13.0)
    assert ep.ap.set_mode(Mode.LAND)
    rates = []
    for _ in range(40):
        z0 = float(ep.v.plant.s[2])
        ep.v.advance(250_000)
        rates.append((z0, (z0 - float(ep.v.plant.s[2])) / 0.25))
    assert max(rate for z, rate in rates if z > 10.5) > 1.4, "WPNAV_SPEED_DN (1.5 m/s) above 10 m"
    assert all(abs(rate - 0.5) < 0.05 for z, rate in rates[-8:]), "then LAND_SPEED (0.5 m/s)"
    assert rates[-1][0] < 9.0


def test_no_arming_in_a_position_mode_without_a_position_even_with_the_checks_off() -> None:
    # Before: ARMING_CHECK 0 skipped it, and NAV_TAKEOFF was accepted (the failsafe then landed at once).
    ep, _ = make()
    ep.v.step()
    for name, value in (("SIM_GPS_DISABLE", 1), ("ARMING_CHECK", 0)):
        assert ep.params.set(name, value).ok
    assert ep.ap.set_mode(Mode.GUIDED)
    assert ep.ap.arm(force=False) == (False, "PreArm: Need Position Estimate")
    assert ep.ap.arm(force=True) == (True, "")  # a forced arm skips every check, as ArduPilot's


def test_rtl_is_not_armable_and_needs_a_position_in_flight() -> None:
    ep, _ = make()
    ep.v.step()
    assert ep.ap.set_mode(Mode.RTL)
    assert ep.ap.arm(force=False) == (False, "Arm: Mode not armable")
    ep, _ = _drifting(Mode.ALT_HOLD)
    assert ep.params.set("SIM_GPS_DISABLE", 1).ok
    assert not ep.ap.set_mode(Mode.RTL) and ep.ap.mode == Mode.ALT_HOLD


def test_brake_is_not_armable() -> None:
    ep, _ = make()
    ep.v.step()
    ep.ap.set_mode(Mode.BRAKE)
    assert ep.ap.arm(force=False) == (False, "Arm: Mode not armable")


def test_a_takeoff_is_not_resumed_by_the_next_arming() -> None:
    # Before: NAV_TAKEOFF, a disarm on the ground, an arm: the vehicle climbed to the old target.
    ep, _ = make()
    ep.v.step()
    ep.ap.set_mode(Mode.GUIDED)
    ep.ap.arm(force=False)
    assert ep.ap.takeoff(5.0, ep.v.landed)[0]
    assert ep.ap.disarm(force=False, landed=True)[0] and ep.ap.takeoff_z is None
    ep.ap.arm(force=False)
    ep.v.advance(2_000_000)
    assert ep.v.landed and ep.ap.armed


def test_a_parameter_file_that_cannot_be_saved_is_told_and_the_vehicle_flies_on(tmp_path: Path) -> None:
    # A loop of links: Python 3.11's resolve() raised RuntimeError, out of receive(), and the SITL died.
    (tmp_path / "eeprom.params").symlink_to("eeprom.params")
    _, peer = make(tmp_path)
    out = peer.send(peer.mav.param_set_encode(1, 1, b"ATC_RAT_RLL_P", 0.2, REAL32))
    assert of_type(out, "PARAM_VALUE")[0].param_value == pytest.approx(0.2)
    assert of_type(out, "STATUSTEXT")[0].text.startswith("Param save failed: Too many levels of symbolic")


def test_takeoff_by_command_int_and_replaced_by_an_offboard_command() -> None:
    ep, peer = make()
    ep.v.step()
    ep.ap.set_mode(Mode.GUIDED)
    ep.ap.arm(force=False)
    frame = mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT
    out = peer.send(
        peer.mav.command_int_encode(1, 1, frame, mavlink.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 0, 0, 3.0)
    )
    assert of_type(out, "COMMAND_ACK")[0].result == mavlink.MAV_RESULT_ACCEPTED
    assert ep.ap.takeoff_z == 3.0
    amsl = mavlink.MAV_FRAME_GLOBAL  # an altitude above sea level: denied, as ArduCopter does
    out = peer.send(
        peer.mav.command_int_encode(1, 1, amsl, mavlink.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 0, 0, 9.0)
    )
    assert of_type(out, "COMMAND_ACK")[0].result == mavlink.MAV_RESULT_DENIED and ep.ap.takeoff_z == 3.0
    ep.v.advance(300_000)
    level = (1.0, 0.0, 0.0, 0.0)
    peer.send(peer.mav.set_attitude_target_encode(0, 1, 1, 0, level, 0, 0, 0, 0.5))
    assert ep.ap.takeoff_z is None and ep.ap.off_kind == "attitude"


def test_arm_refused_with_reason() -> None:
    ep, peer = make()
    ep.ap.set_mode(Mode.LAND)
    out = peer.send(peer.mav.command_long_encode(1, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0))
    assert of_type(out, "COMMAND_ACK")[0].result == mavlink.MAV_RESULT_FAILED
    assert "Mode not armable" in of_type(out, "STATUSTEXT")[0].text
    out = peer.send(peer.mav.command_long_encode(1, 1, 400, 0, 1, 21196, 0, 0, 0, 0, 0))
    assert of_type(out, "COMMAND_ACK")[0].result == mavlink.MAV_RESULT_FAILED  # ArduPilot's disarm force
    out = peer.send(peer.mav.command_long_encode(1, 1, 400, 0, 1, 2989, 0, 0, 0, 0, 0))  # MAVProxy's force
    assert of_type(out, "COMMAND_ACK")[0].result == mavlink.MAV_RESULT_ACCEPTED


def test_a_nan_in_arm_disarm_or_a_mode_change_does_nothing() -> None:
    # Read as 0 they were a disarm (in the air with p2 21196: the vehicle fell) and a switch to
    # STABILIZE; an "arm" of NaN was ACCEPTED while the vehicle stayed disarmed.
    ep, peer = make()
    ep.v.step()
    ep.ap.set_mode(Mode.GUIDED)
    assert ep.ap.arm(force=False)[0]

    def ack(command: int, p1: float, p2: float) -> int:
        (a,) = of_type(
            peer.send(peer.mav.command_long_encode(1, 1, command, 0, p1, p2, 0, 0, 0, 0, 0)), "COMMAND_ACK"
        )
        return int(a.result)

    for p1, p2 in ((math.nan, 21196), (math.inf, 0), (0.5, 21196), (2.0, 0)):
        assert ack(400, p1, p2) == mavlink.MAV_RESULT_UNSUPPORTED
        assert ep.ap.armed
    assert ack(176, 1, math.nan) == mavlink.MAV_RESULT_DENIED
    assert ack(176, math.nan, 0) == mavlink.MAV_RESULT_DENIED
    assert ep.ap.mode == Mode.GUIDED and ep.ap.armed


def test_set_mode_message_mission_and_timesync() -> None:
    ep, peer = make()
    peer.send(peer.mav.set_mode_encode(1, 1, 20))
    assert ep.ap.mode == Mode.GUIDED_NOGPS
    (mc,) = peer.send(peer.mav.mission_request_list_encode(1, 1, 2))
    assert mc.get_type() == "MISSION_COUNT" and mc.count == 0 and mc.mission_type == 2
    ep.v.advance(5000)
    (ts,) = peer.send(peer.mav.timesync_encode(0, 12345))
    assert ts.ts1 == 12345 and ts.tc1 == 5_000_000


def test_gps_raw_int_has_a_3d_fix_where_global_position_int_puts_the_vehicle() -> None:
    # Before: no GPS_RAW_INT, so MAVSDK's gps_info said NO_GPS beside a valid position.
    ep, _ = _drifting(Mode.LOITER)
    (gps,) = _decode([msgs.gps_raw_int(ep.links[0].mav, ep.v.snapshot())])
    (gpi,) = _decode([msgs.global_position_int(ep.links[0].mav, ep.v.snapshot())])
    assert gps.fix_type == mavlink.GPS_FIX_TYPE_3D_FIX and gps.satellites_visible == 10
    assert (gps.lat, gps.lon, gps.alt) == (gpi.lat, gpi.lon, gpi.alt)
    assert gps.vel == round(math.hypot(gpi.vx, gpi.vy))  # cm/s both
    heading_of_travel = math.degrees(math.atan2(gpi.vy, gpi.vx)) % 360.0
    assert abs(gps.cog / 100.0 - heading_of_travel) < 0.5


def test_a_mission_upload_is_refused_at_once_and_a_clear_succeeds() -> None:
    # Before: no answer, so MAVSDK's upload_mission and clear_mission each timed out after 2.5 s.
    _, peer = make()
    (ack,) = peer.send(peer.mav.mission_count_encode(1, 1, 3, 0))
    assert ack.get_type() == "MISSION_ACK" and ack.type == mavlink.MAV_MISSION_UNSUPPORTED
    assert ack.target_system == 255 and ack.target_component == 190
    (ack,) = peer.send(peer.mav.mission_count_encode(1, 1, 0, 0))  # an empty mission: accepted
    assert ack.type == mavlink.MAV_MISSION_ACCEPTED
    (ack,) = peer.send(peer.mav.mission_clear_all_encode(1, 1, 2))
    assert ack.type == mavlink.MAV_MISSION_ACCEPTED and ack.mission_type == 2


def test_sys_status_has_gps_and_the_pre_arm_checks_and_extended_sys_state_a_takeoff() -> None:
    ep, peer = make()
    ep.v.step()

    def status() -> Any:
        (m,) = of_type([*peer.drain(), *_decode([msgs.sys_status(ep.links[0].mav, ep.v)])], "SYS_STATUS")
        return m

    gps, prearm = mavlink.MAV_SYS_STATUS_SENSOR_GPS, mavlink.MAV_SYS_STATUS_PREARM_CHECK
    m = status()
    assert m.onboard_control_sensors_present & gps and m.onboard_control_sensors_health & gps
    assert m.onboard_control_sensors_present & prearm and m.onboard_control_sensors_health & prearm
    ep.v.plant.s[3] = math.radians(40.0)  # tilted: the pre-arm checks fail, and the bit says so
    ep.v.advance(10_000)  # the controller's next look at it
    assert ep.ap.prearm_failure() == "PreArm: vehicle not level"
    assert not status().onboard_control_sensors_health & prearm
    ep.v.plant.s[3] = 0.0
    ep.v.advance(10_000)
    ep.ap.set_mode(Mode.GUIDED)
    ep.ap.arm(force=False)
    assert ep.ap.takeoff(2.0, ep.v.landed)[0]
    (state,) = of_type(_decode([msgs.extended_sys_state(ep.links[0].mav, ep.v)]), "EXTENDED_SYS_STATE")
    assert state.landed_state == mavlink.MAV_LANDED_STATE_TAKEOFF
    ep.v.plant.s[3] = math.radians(40.0)  # armed: no pre-arm check runs, the bit stays healthy
    ep.v.advance(10_000)
    assert status().onboard_control_sensors_health & prearm


def test_bad_input_counted_and_ignored() -> None:
    ep, peer = make()
    good = bytearray(peer.mav.param_request_read_encode(1, 1, b"ATC_RAT_RLL_P", -1).pack(peer.mav))
    bad_crc = bytearray(good)
    bad_crc[-1] ^= 0xFF
    assert peer.send_raw(bytes(bad_crc)) == []
    assert ep.count.rx_bad == 1
    assert peer.send_raw(b"\xfd\x09garbage!!\x00\x01\x02") == []
    assert peer.send_raw(bytes(range(256)) * 3) == []
    other = mavlink.MAVLink(None, srcSystem=255, srcComponent=190)
    assert peer.send_raw(bytes(other.param_request_read_encode(7, 1, b"ATC_RAT_RLL_P", -1).pack(other))) == []
    assert ep.count.rx_other_target == 1
    assert ep.count.rx_bad >= 2
    assert len(peer.send_raw(bytes(good))) == 1  # still answering


def test_a_cut_frame_does_not_swallow_the_next_datagram_on_the_links_parser() -> None:
    ep, peer = make()
    good = bytes(peer.mav.param_request_read_encode(1, 1, b"ATC_RAT_RLL_P", -1).pack(peer.mav))
    assert peer.send_raw(good[:-4]) == []  # the parser is left holding a frame it waits to complete
    assert ep.count.rx_bad == 1
    assert len(of_type(peer.send_raw(good), "PARAM_VALUE")) == 1
    assert ep.count.rx_bad == 1


@settings(max_examples=300, deadline=None)
@given(st.lists(st.sampled_from(range(3)), max_size=4), st.binary(max_size=40), st.booleans())
def test_parse_datagram_gives_what_parse_buffer_gives(
    picks: list[int], junk: bytes, junk_first: bool
) -> None:
    mav = mavlink.MAVLink(None, srcSystem=255, srcComponent=190)
    frames = [
        bytes(mav.heartbeat_encode(6, 8, 0, 0, 0).pack(mav)),
        bytes(mav.param_request_read_encode(1, 1, b"ATC_RAT_RLL_P", -1).pack(mav)),
        bytes(mav.set_actuator_control_target_encode(0, 0, 1, 1, [0.1, 0, 0, 0.5, 0, 0, 0, 0]).pack(mav)),
    ]
    data = b"".join(frames[i] for i in picks)
    data = junk + data if junk_first else data + junk

    def parse(parse_one: Any) -> tuple[list[str], int] | str:
        parser = _new_parser()
        try:
            got = parse_one(parser)
        except Exception as exc:  # raising is part of what both must do alike
            return type(exc).__name__
        return [str(m) for m in got or []], parser.buf_len()

    assert parse(lambda p: _parse_datagram(p, data)) == parse(lambda p: p.parse_buffer(data))


@settings(max_examples=300, deadline=None)
@given(st.binary(max_size=300))
def test_never_crashes_on_random_bytes(data: bytes) -> None:
    ep, _ = make()
    ep.receive(0, b"\xfd" + data)
    ep.receive(0, data)
    ep.v.step()


def test_streams_by_default_and_set_message_interval() -> None:
    ep, peer = make()
    seen: dict[str, int] = {}
    ep.poll()
    peer.drain()
    for _ in range(100):  # 1 s
        ep.v.advance(10_000)
        ep.poll()
        for m in peer.drain():
            seen[m.get_type()] = seen.get(m.get_type(), 0) + 1
    assert seen["ATTITUDE"] == 50 and seen["LOCAL_POSITION_NED"] == 50
    for t in ("ATTITUDE_QUATERNION", "GLOBAL_POSITION_INT", "SYS_STATUS", "EXTENDED_SYS_STATE",
              "ATTITUDE_TARGET", "SERVO_OUTPUT_RAW"):  # fmt: skip
        assert seen[t] >= 1
    ack = of_type(
        peer.send(peer.mav.command_long_encode(1, 1, 511, 0, 30, 2500, 0, 0, 0, 0, 0)), "COMMAND_ACK"
    )
    assert ack[0].result == mavlink.MAV_RESULT_ACCEPTED
    peer.send(peer.mav.command_long_encode(1, 1, 511, 0, 32, -1, 0, 0, 0, 0, 0))
    n_att = n_pos = 0
    for _ in range(100):
        ep.v.advance(2_500 * 4)
        ep.poll()
        out = peer.drain()
        n_att += len(of_type(out, "ATTITUDE"))
        n_pos += len(of_type(out, "LOCAL_POSITION_NED"))
    assert n_att == 100  # once per poll: polled every 10 ms with a 2.5 ms interval
    assert n_pos == 0


def test_a_stream_rate_raised_again_takes_effect_at_once() -> None:
    # Before: SR_ATT_HZ 0.1 then 50 left ATTITUDE silent until the 10 s slot scheduled at 0.1 Hz
    # (1e-30 Hz: for the rest of the session), while MAVSDK's attitude reads only ATTITUDE.
    ep, peer = make()
    for slow_hz in (0.1, 1e-30):
        for hz in (slow_hz, 50.0):
            peer.send(peer.mav.param_set_encode(1, 1, b"SR_ATT_HZ", hz, mavlink.MAV_PARAM_TYPE_REAL32))
            ep.v.advance(20_000)
            ep.poll()
            peer.drain()
        ep.v.advance(20_000)  # one period at 50 Hz
        ep.poll()
        assert len(of_type(peer.drain(), "ATTITUDE")) == 1, f"after SR_ATT_HZ {slow_hz:g} and back to 50"


def test_sequence_numbers_advance() -> None:
    ep, _ = make()
    ep.poll()
    ep.heartbeat()
    frames = ep.links[0].out
    seqs = [f[4] for f in frames]
    assert seqs == list(range(len(frames)))


def test_fast_framing_identical_to_pymavlink() -> None:
    a = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    b = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    vals = (123456, 0.1, -0.2, 3.0, 0.0, 0.0, 0.0)
    assert pack_fields(a, mavlink.MAVLink_attitude_message, *vals) == bytes(b.attitude_encode(*vals).pack(b))
    b.seq = 1
    vals2 = (7, 1.5, -2.5, 0.0, 0.0, 0.0, 0.0)
    got = pack_fields(a, mavlink.MAVLink_local_position_ned_message, *vals2)
    assert got == bytes(b.local_position_ned_encode(*vals2).pack(b))


def test_frame_conversion_on_the_wire() -> None:
    ep, peer = make()
    s = ep.v.plant.s
    s[:] = [1.0, 2.0, 3.0, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9]
    ep.v.time_us = 20_000
    ep.poll()
    out = peer.drain()
    (att,) = of_type(out, "ATTITUDE")
    assert (att.roll, att.pitch, att.yaw) == pytest.approx((0.1, -0.2, -0.3))
    assert (att.rollspeed, att.pitchspeed, att.yawspeed) == pytest.approx((0.7, -0.8, -0.9))
    (pos,) = of_type(out, "LOCAL_POSITION_NED")
    assert (pos.x, pos.y, pos.z, pos.vx, pos.vy, pos.vz) == pytest.approx((1.0, -2.0, -3.0, 0.4, -0.5, -0.6))
    (q,) = of_type(out, "ATTITUDE_QUATERNION")
    assert (q.q1, q.q2, q.q3, q.q4) == pytest.approx(msgs.euler_to_quat(0.1, -0.2, -0.3))
    (gpi,) = of_type(out, "GLOBAL_POSITION_INT")
    assert gpi.relative_alt == 3000 and gpi.hdg == round(math.degrees(-0.3) % 360 * 100)
    assert att.time_boot_ms == 20


finite = st.floats(allow_nan=True, allow_infinity=True, width=32)


@settings(max_examples=150, deadline=None)
@given(st.lists(finite, min_size=9, max_size=9), st.integers(0, 255), st.sampled_from([0, 4, 20]))
def test_hostile_field_values_never_crash_or_poison_state(vals: list[float], mask: int, mode: int) -> None:
    ep, peer = make()
    ep.ap.set_mode(mode)
    ep.v.step()
    ep.ap.arm(force=True)
    peer.send(peer.mav.set_attitude_target_encode(0, 1, 1, mask, vals[:4], *vals[4:8]))
    peer.send(peer.mav.set_actuator_control_target_encode(0, 0, 1, 1, vals[:8]))
    out = peer.send(peer.mav.command_long_encode(1, 1, 400, 0, *vals[:7]))
    assert of_type(out, "COMMAND_ACK")
    out = peer.send(peer.mav.command_long_encode(1, 1, 176, 0, *vals[1:8]))
    assert of_type(out, "COMMAND_ACK")
    peer.send(peer.mav.param_set_encode(1, 1, b"ATC_RAT_RLL_P", vals[8], REAL32))
    assert math.isfinite(ep.params["ATC_RAT_RLL_P"])
    ep.v.advance(50_000)
    assert all(math.isfinite(x) for x in ep.v.plant.s)


def test_pid_tuning_only_for_masked_axes() -> None:
    ep, peer = make()
    ep.poll()
    assert not of_type(peer.drain(), "PID_TUNING")
    assert ep.params.set("GCS_PID_MASK", 5).ok  # roll and yaw
    ep.ap.set_mode(Mode.GUIDED)
    ep.ap.arm(force=True)
    ep.ap.offboard_attitude(0, 128, (1.0, 0.0, 0.0, 0.0), (0.2, 0.0, -0.3), 0.7)
    ep.v.advance(200_000)
    ep.poll()
    tun = {m.axis: m for m in of_type(peer.drain(), "PID_TUNING")}
    assert sorted(tun) == [1, 3]
    assert tun[1].desired == pytest.approx(math.degrees(0.2), rel=1e-5)
    assert tun[3].desired == pytest.approx(math.degrees(-0.3), rel=1e-5)
    assert tun[1].achieved == pytest.approx(math.degrees(ep.v.autopilot.pids[0].actual), rel=1e-5)
    assert tun[1].P != 0.0


def test_messages_for_another_component_go_to_the_output_it_was_heard_on() -> None:
    ep = Endpoint(Vehicle(load_airframe("paper"), ParamStore(None)), ["gcs", "companion"])
    gcs = mavlink.MAVLink(None, srcSystem=255, srcComponent=190)
    companion = mavlink.MAVLink(None, srcSystem=1, srcComponent=191)
    autotune_off = gcs.command_long_encode(1, 191, mavlink.MAV_CMD_DO_AUTOTUNE_ENABLE, 0, 0, 0, 0, 0, 0, 0, 0)
    frame = bytes(autotune_off.pack(gcs))
    ep.receive(0, frame)  # the companion has not been heard yet: as ArduPilot, the vehicle takes it
    assert ep.count.rx_other_target == 0 and ep.count.tx_routed == 0 and ep.links[1].out == []
    assert [m.get_type() for m in _decode(ep.links[0].out)] == ["COMMAND_ACK"]
    companion_heartbeat = bytes(companion.heartbeat_encode(18, 8, 0, 0, 4).pack(companion))
    ep.receive(1, companion_heartbeat)
    assert ep.links[0].out[-1] == companion_heartbeat, "a heartbeat goes to every other output"
    ep.links[0].out.clear()
    ep.receive(0, frame)
    assert ep.links[1].out == [frame], "forwarded unchanged to the companion's output only"
    assert ep.links[0].out == [] and ep.count.rx_other_target == 1 and ep.count.tx_routed == 2
    ack = companion.command_ack_encode(mavlink.MAV_CMD_DO_AUTOTUNE_ENABLE, 0, 0, 0, 255, 190)
    ack_frame = bytes(ack.pack(companion))
    ep.receive(1, ack_frame)
    assert ep.links[0].out == [ack_frame], "the answer goes back to the ground station"
    assert ep.count.tx_routed == 3
    to_a_system_never_heard = gcs.command_long_encode(7, 0, mavlink.MAV_CMD_DO_AUTOTUNE_ENABLE, 0, *[0] * 7)
    ep.links[1].out.clear()
    ep.receive(0, bytes(to_a_system_never_heard.pack(gcs)))
    assert ep.links[1].out == [] and ep.count.tx_routed == 3 and ep.count.rx_other_target == 3


def test_broadcasts_reach_every_output_where_someone_was_heard_and_the_vehicle_too() -> None:
    ep = Endpoint(Vehicle(load_airframe("paper"), ParamStore(None)), ["gcs", "companion", "silent"])
    gcs = mavlink.MAVLink(None, srcSystem=255, srcComponent=190)
    companion = mavlink.MAVLink(None, srcSystem=1, srcComponent=191)
    ep.receive(0, bytes(gcs.heartbeat_encode(6, 8, 0, 0, 4).pack(gcs)))
    for link in ep.links:
        link.out.clear()
    text = b"a2cpid: handing back: mode changed"
    status = bytes(companion.statustext_encode(4, text, 0, 0).pack(companion))
    ep.receive(1, status)
    assert ep.links[0].out == [status], "the companion's STATUSTEXT reaches the ground station"
    assert ep.links[2].out == [], "not where nobody was heard"
    ep.receive(1, bytes(companion.heartbeat_encode(18, 8, 0, 0, 4).pack(companion)))
    for link in ep.links:
        link.out.clear()
    # A request to all components of this system: the vehicle answers, and the companion gets it too.
    request = bytes(gcs.param_request_read_encode(1, 0, b"ATC_RAT_RLL_P", -1).pack(gcs))
    ep.receive(0, request)
    assert ep.links[1].out[0] == request
    assert "PARAM_VALUE" in [m.get_type() for m in _decode(ep.links[0].out)]


@pytest.mark.parametrize(
    "euler",
    [
        (0.3, -0.2, 2.5),
        (0.3 + 2 * math.pi, -0.2, 2.5),
        (6.274, 0.1, -7.0),
        (0.2, 2.0, 0.5),
        (-1.0, -4.0, 3.0),
    ],
)
def test_attitude_on_the_wire_in_principal_ranges(euler: tuple[float, float, float]) -> None:
    """After a flip the plant's Euler angles read 2 pi or beyond 90 deg: ATTITUDE still shows roll, yaw in
    -pi..pi and pitch in -pi/2..pi/2, the ZYX angles of the ATTITUDE_QUATERNION sent with it."""
    ep, peer = make()
    ep.v.plant.s[3:6] = euler
    ep.poll()
    out = peer.drain()
    (att,) = of_type(out, "ATTITUDE")
    (q,) = of_type(out, "ATTITUDE_QUATERNION")
    assert -math.pi <= att.roll <= math.pi and -math.pi <= att.yaw <= math.pi
    assert -math.pi / 2 <= att.pitch <= math.pi / 2
    zyx = quat_to_euler_frd(q.q1, q.q2, q.q3, q.q4)
    assert (att.roll, att.pitch, att.yaw) == pytest.approx(zyx, abs=1e-5)


angle_rad = st.floats(-4 * math.pi, 4 * math.pi)


@settings(max_examples=200, deadline=None)
@given(angle_rad, angle_rad, angle_rad)
def test_heading_is_the_attitude_yaw_in_any_attitude(phi: float, theta: float, psi: float) -> None:
    """GLOBAL_POSITION_INT.hdg [cdeg 0..35999] is ATTITUDE.yaw, also after a flip (psi read as psi + pi)."""
    ep, peer = make()
    ep.v.plant.s[3:6] = (phi, theta, psi)
    ep.poll()
    out = peer.drain()
    (att,) = of_type(out, "ATTITUDE")
    (gpi,) = of_type(out, "GLOBAL_POSITION_INT")
    assert 0 <= gpi.hdg <= 35999
    off_cdeg = (gpi.hdg - math.degrees(att.yaw) * 100.0) % 36000.0
    assert min(off_cdeg, 36000.0 - off_cdeg) <= 1.0


@pytest.mark.parametrize(
    ("euler", "hdg_cdeg"), [((0.2, 2.0, 0.5), 15135), ((math.pi - 0.1, 0.0, -1.0), 5730)]
)
def test_heading_after_a_flip(euler: tuple[float, float, float], hdg_cdeg: int) -> None:
    """Pitched past 90 deg the nose points the other way: heading -(psi + pi); rolled over, -psi still."""
    ep, peer = make()
    ep.v.plant.s[3:6] = euler
    ep.poll()
    (gpi,) = of_type(peer.drain(), "GLOBAL_POSITION_INT")
    assert gpi.hdg == hdg_cdeg


def _count(ep: Endpoint, peer: Peer, seconds: float) -> dict[str, int]:
    seen: dict[str, int] = {}
    for _ in range(round(seconds * 100)):
        ep.v.advance(10_000)
        ep.poll()
        for m in peer.drain():
            seen[m.get_type()] = seen.get(m.get_type(), 0) + 1
    return seen


def test_request_data_stream_groups_per_link() -> None:
    params = ParamStore(None)
    ep = Endpoint(Vehicle(load_airframe("paper"), params), ["gcs", "companion"])
    peer = Peer(ep)
    rds = peer.mav.request_data_stream_encode
    assert peer.send(rds(1, 1, mavlink.MAV_DATA_STREAM_ALL, 2, 1)) == []  # no reply, as ArduPilot
    peer.send(rds(1, 1, mavlink.MAV_DATA_STREAM_POSITION, 5, 0))  # start_stop 0: stop the group
    peer.send(rds(1, 1, mavlink.MAV_DATA_STREAM_RC_CHANNELS, 0, 1))  # rate 0: stop too
    peer.send(rds(1, 1, mavlink.MAV_DATA_STREAM_EXTENDED_STATUS, 7, 2))  # start_stop 2: ignored
    peer.send(rds(1, 1, 99, 7, 1))  # unknown group: ignored
    seen = _count(ep, peer, 2.0)
    assert seen["ATTITUDE"] == 5 and seen["SYS_STATUS"] == 5  # EXTRA1, EXTENDED_STATUS at 2 Hz from t = 0
    for t in ("LOCAL_POSITION_NED", "GLOBAL_POSITION_INT", "RC_CHANNELS", "SERVO_OUTPUT_RAW"):
        assert t not in seen
    # streams in no ArduPilot group keep their SR_* rates
    assert seen["ATTITUDE_QUATERNION"] in (100, 101) and seen["EXTENDED_SYS_STATE"] in (2, 3)
    # the other output is untouched
    assert ep.links[1].stream_rates == {}
    assert ep.streams.interval_us(ep.links[1], mavlink.MAVLINK_MSG_ID_ATTITUDE) == 20_000
    # SET_MESSAGE_INTERVAL on one message of a group still works, 0 goes back to the group's rate ...
    att_id = mavlink.MAVLINK_MSG_ID_ATTITUDE
    peer.send(peer.mav.command_long_encode(1, 1, 511, 0, att_id, 100_000, 0, 0, 0, 0, 0))
    assert _count(ep, peer, 1.0)["ATTITUDE"] in (10, 11)  # applied from now: one more at the start
    peer.send(peer.mav.command_long_encode(1, 1, 511, 0, att_id, 0, 0, 0, 0, 0, 0))
    assert _count(ep, peer, 1.0)["ATTITUDE"] in (2, 3)
    # ... and a later REQUEST_DATA_STREAM for the group replaces it again
    peer.send(peer.mav.command_long_encode(1, 1, 511, 0, att_id, -1, 0, 0, 0, 0, 0))
    peer.send(rds(1, 1, mavlink.MAV_DATA_STREAM_EXTRA1, 10, 1))
    assert _count(ep, peer, 1.0)["ATTITUDE"] in (10, 11)  # applied from now: one more at the start
    peer.send(rds(1, 1, mavlink.MAV_DATA_STREAM_POSITION, 20, 1))
    seen = _count(ep, peer, 1.0)
    assert seen["LOCAL_POSITION_NED"] in (20, 21) and seen["GLOBAL_POSITION_INT"] in (20, 21)
