"""Closed-loop behaviour of the onboard controller in memory (no sockets): the defaults fly both airframes."""

from __future__ import annotations

import math

import pytest

from sitl.airframe import load_airframe
from sitl.autopilot import Mode, quat_to_euler_frd
from sitl.messages import euler_to_quat
from sitl.params import ParamStore
from sitl.vehicle import Vehicle

LEVEL = (1.0, 0.0, 0.0, 0.0)


def make(airframe: str = "paper", mode: Mode = Mode.GUIDED) -> Vehicle:
    v = Vehicle(load_airframe(airframe), ParamStore())
    v.autopilot.set_mode(mode)
    v.step()
    assert v.autopilot.arm(force=False) == (True, "")
    return v


def fly(v: Vehicle, seconds: float, q: tuple[float, ...] = LEVEL, thrust: float = 0.5, mask: int = 0,
        rates: tuple[float, float, float] = (0.0, 0.0, 0.0)) -> list[list[float]]:  # fmt: skip
    trace = []
    for _ in range(round(seconds * 100)):
        assert v.autopilot.offboard_attitude(v.time_us, mask, (q[0], q[1], q[2], q[3]), rates, thrust)
        v.advance(10_000)
        trace.append(list(v.plant.s))
    return trace


def take_off(v: Vehicle) -> None:
    fly(v, 2.0, thrust=0.75)  # climb at 1.25 m/s
    fly(v, 3.0)
    assert v.plant.s[2] == pytest.approx(2.5, abs=0.3)


@pytest.mark.parametrize("airframe", ["paper", "luukkonen"])
def test_climb_then_hold_altitude(airframe: str) -> None:
    v = make(airframe)
    take_off(v)
    z = v.plant.s[2]
    trace = fly(v, 2.0)
    assert max(abs(s[2] - z) for s in trace) < 0.05
    assert abs(v.plant.s[8]) < 0.05


@pytest.mark.parametrize("airframe", ["paper", "luukkonen"])
@pytest.mark.parametrize(("axis", "sign"), [(0, 1.0), (1, -1.0)])  # FRD roll = phi, FRD pitch = -theta
def test_small_attitude_step_settles(airframe: str, axis: int, sign: float) -> None:
    v = make(airframe)
    take_off(v)
    euler = [0.0, 0.0, 0.0]
    euler[axis] = math.radians(10.0)
    trace = fly(v, 2.0, q=euler_to_quat(*euler))
    angle = [sign * math.degrees(s[3 + axis]) for s in trace]
    rise = next(i for i, a in enumerate(angle) if a > 9.0) * 0.01
    assert rise < 0.8
    assert max(angle) < 12.0  # < 20 % overshoot
    assert angle[-1] == pytest.approx(10.0, abs=0.3)


def test_yaw_step_settles() -> None:
    v = make()
    take_off(v)
    trace = fly(v, 5.0, q=euler_to_quat(0.0, 0.0, math.radians(10.0)))
    yaw = [-math.degrees(s[5]) for s in trace]  # FRD yaw = -psi
    assert max(yaw) < 15.0
    assert yaw[-1] == pytest.approx(10.0, abs=0.5)


def test_body_rate_command_signs() -> None:
    v = make()
    take_off(v)
    fly(v, 0.5, mask=128, rates=(0.5, 0.0, 0.0))
    assert v.plant.s[3] == pytest.approx(0.25, abs=0.05)  # FRD roll rate + -> phi +
    v = make()
    take_off(v)
    fly(v, 0.5, mask=128, rates=(0.0, 0.5, 0.0))
    assert v.plant.s[4] == pytest.approx(-0.25, abs=0.05)  # FRD pitch rate + (nose up) -> theta -
    v = make()
    take_off(v)
    fly(v, 1.5, mask=128, rates=(0.0, 0.0, 0.5))
    # FRD yaw rate + (clockwise) -> psi -; yaw authority is small (d/b), so the rate loop lags ~0.5 s.
    assert -0.75 < v.plant.s[5] < -0.3
    assert v.plant.s[11] == pytest.approx(-0.5, abs=0.1)


def test_timeout_failsafe_levels_and_holds() -> None:
    v = make()
    v.params.set("GUID_TIMEOUT", 0.5)
    take_off(v)
    fly(v, 0.3, mask=128, rates=(0.6, 0.0, 0.0))
    assert v.plant.s[3] > 0.1
    z = v.plant.s[2]
    v.advance(3_000_000)  # the stream stops
    assert v.autopilot.failsafe
    assert "Guided: offboard timeout, levelling" in [t for _, t in v.autopilot.texts]
    assert abs(v.plant.s[3]) < math.radians(1.0) and abs(v.plant.s[4]) < math.radians(1.0)
    assert v.plant.s[2] == pytest.approx(z, abs=0.5)
    assert abs(v.plant.s[8]) < 0.05


def test_raw_thrust_with_guid_options_bit3() -> None:
    v = make()
    v.params.set("GUID_OPTIONS", 8)
    fly(v, 1.0, thrust=0.6)  # raw 0.6 of full thrust = 1.2 m g: climbs at 0.2 g
    assert v.plant.s[8] == pytest.approx(0.2 * 9.81 * (1.0 - 0.0), rel=0.15)


def test_actuator_extension_full_scales() -> None:
    v = make()
    take_off(v)
    ap = v.autopilot
    # 0.01 of full roll torque: phi'' = l * 0.01 * b Om_max^2 / Jx (measured once the command is in effect)
    rates = []
    for _ in range(10):
        assert ap.offboard_actuator(v.time_us, (0.01, 0.0, 0.0, 0.5, 0, 0, 0, 0))
        v.advance(10_000)
        rates.append(v.plant.s[9])
    af = v.af
    accel = af.arm_length_m * 0.01 * af.full_roll_n / af.jx_kg_m2
    assert (rates[-1] - rates[4]) / 0.05 == pytest.approx(accel, rel=1e-3)
    assert v.motors.u[0] == pytest.approx(0.5 * af.full_thrust_n, rel=1e-9)


def test_modes_refuse_offboard_outside_guided() -> None:
    v = make(mode=Mode.ALT_HOLD)
    assert not v.autopilot.offboard_attitude(0, 128, LEVEL, (1.0, 0.0, 0.0), 0.5)
    assert not v.autopilot.offboard_actuator(0, (0.0, 0.0, 0.0, 0.5))


def test_alt_hold_and_stabilize_on_ground_stay_level() -> None:
    for mode in (Mode.ALT_HOLD, Mode.STABILIZE):
        v = make(mode=mode)
        v.advance(2_000_000)
        assert v.plant.s[3:6] == [0.0, 0.0, 0.0]
        assert v.plant.s[2] < 0.05


def test_land_descends_and_disarms() -> None:
    v = make()
    take_off(v)
    assert v.autopilot.set_mode(Mode.LAND)
    v.advance(2_000_000)
    assert v.plant.s[8] == pytest.approx(-0.5, abs=0.1)  # LAND_SPEED 50 cm/s
    v.advance(6_000_000)
    assert v.landed and not v.autopilot.armed


def test_arming_checks() -> None:
    v = Vehicle(load_airframe("paper"), ParamStore())
    ap = v.autopilot
    ap.set_mode(Mode.LAND)
    v.step()
    assert ap.arm(force=False)[0] is False
    assert ap.arm(force=True)[0] is True
    v = Vehicle(load_airframe("paper"), ParamStore())
    v.plant.s[3] = math.radians(40.0)
    v.step()
    assert v.autopilot.arm(force=False) == (False, "PreArm: vehicle not level")


def test_quaternion_round_trip() -> None:
    e = (0.3, -0.2, 2.5)
    assert quat_to_euler_frd(*euler_to_quat(*e)) == pytest.approx(e)


def test_roll_and_pitch_errors_wrap_after_a_flip() -> None:
    """An upright vehicle whose Euler roll (or pitch) reads one full turn holds level where it is."""
    for k in (3, 4):
        v = make()
        v.plant.s[2], v.plant.on_ground = 30.0, False
        v.plant.s[k] = 2.0 * math.pi - 0.2
        trace = fly(v, 1.5, thrust=0.5)
        angles = [row[k] for row in trace]
        assert min(angles) > 1.5 * math.pi  # the old loop unwound a whole turn back towards 0
        assert angles[-1] == pytest.approx(2.0 * math.pi, abs=0.05)


def test_level_check_uses_principal_angles() -> None:
    for phi, theta in ((2.0 * math.pi, 0.0), (0.0, -2.0 * math.pi), (math.pi, math.pi)):  # all upright
        v = Vehicle(load_airframe("paper"), ParamStore())
        v.plant.s[3], v.plant.s[4] = phi, theta
        v.step()
        assert v.autopilot.arm(force=False) == (True, "")
    v = Vehicle(load_airframe("paper"), ParamStore())
    v.plant.s[3] = 2.0 * math.pi + math.radians(40.0)
    v.step()
    assert v.autopilot.arm(force=False) == (False, "PreArm: vehicle not level")
