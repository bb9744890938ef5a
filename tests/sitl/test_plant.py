"""Known answers for the plant, the mixer and saturation; the hand-written RK4 against scipy."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.integrate import solve_ivp

from sitl.airframe import load_airframe
from sitl.motors import Motors, allocate, forces
from sitl.plant import Plant, derivative

AF = load_airframe("paper")
M, G = AF.mass_kg, AF.gravity_m_s2


def airborne(z: float = 10.0) -> Plant:
    p = Plant(AF)
    p.s[2] = z
    p.on_ground = False
    return p


def test_hover_equilibrium_stays_put() -> None:
    p = airborne()
    before = list(p.s)
    for _ in range(2000):
        p.step(1e-3, M * G, 0.0, 0.0, 0.0, M)
    assert p.s == pytest.approx(before, abs=1e-12)


def test_free_fall_is_exact_parabola() -> None:
    p = airborne(50.0)
    for _ in range(1000):
        p.step(1e-3, 0.0, 0.0, 0.0, 0.0, M)
    assert p.s[2] == pytest.approx(50.0 - 0.5 * G * 1.0**2, abs=1e-9)
    assert p.s[8] == pytest.approx(-G, abs=1e-9)


@pytest.mark.parametrize(("axis", "u_index", "gain"), [
    (9, 1, AF.arm_length_m / AF.jx_kg_m2),
    (10, 2, AF.arm_length_m / AF.jy_kg_m2),
    (11, 3, 1.0 / AF.jz_kg_m2),
])  # fmt: skip
def test_torque_step_gives_l_u_over_j(axis: int, u_index: int, gain: float) -> None:
    p = airborne()
    u = [M * G, 0.0, 0.0, 0.0]
    u[u_index] = 0.01
    t = 0.2
    for _ in range(200):
        p.step(1e-3, u[0], u[1], u[2], u[3], M)
    accel = gain * 0.01
    # Only one rate is non-zero, so the gyroscopic products vanish: pure double integrator.
    assert p.s[axis] == pytest.approx(accel * t, rel=1e-9)
    assert p.s[axis - 6] == pytest.approx(0.5 * accel * t * t, rel=1e-9)


def test_gust_adds_to_angular_acceleration() -> None:
    p = airborne()
    for _ in range(100):
        p.step(1e-3, M * G, 0.0, 0.0, 0.0, M, g_phi=2.0)
    assert p.s[9] == pytest.approx(0.2, rel=1e-9)


def test_rk4_matches_solve_ivp() -> None:
    p = airborne(5.0)
    s0 = [0.3, -0.2, 5.0, 0.2, -0.15, 0.4, 0.5, -0.3, 0.2, 0.8, -0.6, 1.1]
    p.s = list(s0)
    u = (1.05 * M * G, 0.02, -0.015, 0.003)
    gust = (0.5, -0.3, 0.2, 0.1)
    for _ in range(1000):
        p.step(1e-3, *u, M, *gust)
    ref = solve_ivp(lambda t, y: derivative(list(y), u, AF, M, gust), (0.0, 1.0), s0, rtol=1e-11, atol=1e-12)
    assert np.allclose(p.s, ref.y[:, -1], atol=1e-8)


def test_ground_contact_holds_vehicle_without_drift() -> None:
    p = Plant(AF)
    for _ in range(1000):
        p.step(1e-3, 0.5 * M * G, 0.01, -0.01, 0.001, M, 3.0, 3.0, 3.0, -1.0)
    assert p.on_ground
    assert p.s == [0.0] * 12


def test_lift_off_and_touch_down() -> None:
    p = Plant(AF)
    for _ in range(500):
        p.step(1e-3, 1.2 * M * G, 0.0, 0.0, 0.0, M)
    assert not p.on_ground and p.s[2] > 0.0
    for _ in range(3000):
        p.step(1e-3, 0.5 * M * G, 0.0, 0.0, 0.0, M)
    assert p.on_ground and p.s[2] == 0.0 and p.s[8] == 0.0


@settings(max_examples=200, deadline=None)
@given(
    st.floats(0.5, 10.0), st.floats(-0.5, 0.5), st.floats(-0.5, 0.5), st.floats(-0.01, 0.01)
)  # fmt: skip
def test_mixer_round_trip(u1: float, u2: float, u3: float, u4: float) -> None:
    w = allocate(u1, u2, u3, u4, AF.thrust_coeff_n_s2, AF.drag_coeff_n_m_s2)
    back = forces(*w, AF.thrust_coeff_n_s2, AF.drag_coeff_n_m_s2)
    assert back == pytest.approx((u1, u2, u3, u4), rel=1e-9, abs=1e-12)


def test_omega_max_from_thrust_to_weight() -> None:
    assert 4 * AF.thrust_coeff_n_s2 * AF.omega_max_rad_s**2 == pytest.approx(AF.thrust_to_weight * M * G)
    assert AF.omega_hover_rad_s == pytest.approx(226.0, abs=1.0)  # REFERENCE §2
    assert AF.full_thrust_n == pytest.approx(2 * M * G)
    assert AF.full_roll_n == pytest.approx(AF.full_thrust_n / 4)
    assert AF.full_yaw_n_m == pytest.approx(2 * AF.drag_coeff_n_m_s2 * AF.omega_max_rad_s**2)


def test_saturation_clips_each_rotor() -> None:
    m = Motors(AF)
    assert m.command(100.0, 0.0, 0.0, 0.0, armed=True) == (m.w2_max,) * 4
    assert m.command(-5.0, 0.0, 0.0, 0.0, armed=True) == (m.w2_min,) * 4
    assert m.command(5.0, 0.0, 0.0, 0.0, armed=False) == (0.0,) * 4
    w = m.command(M * G, 10.0, 0.0, 0.0, armed=True)  # huge roll: rotor 4 at max, rotor 2 at min
    assert w[3] == m.w2_max and w[1] == m.w2_min


def test_motor_lag_is_first_order() -> None:
    from dataclasses import replace

    m = Motors(replace(AF, motor_tau_s=0.02))
    target = m.w2_max / 4
    for _ in range(20):  # one time constant
        m.lag_step((target,) * 4, 1e-3)
    assert m.omega[0] == pytest.approx(math.sqrt(target) * (1 - math.exp(-1)), rel=1e-9)


@pytest.mark.parametrize("factor", [2.0, 0.5])
def test_scaled_inertia_divides_the_torque_response(factor: float) -> None:
    # Known answer: with J -> f J the angular acceleration of a torque step is l u2 / (f Jx).
    p = airborne()
    p.scale_inertia(factor)
    for _ in range(200):
        p.step(1e-3, M * G, 0.01, 0.0, 0.0, M)
    assert p.s[9] == pytest.approx(AF.arm_length_m / (factor * AF.jx_kg_m2) * 0.01 * 0.2, rel=1e-9)
    p.scale_inertia(1.0)
    assert p.inertia_factor == 1.0
    with pytest.raises(ValueError, match="positive"):
        p.scale_inertia(0.0)


def test_scaled_inertia_rk4_matches_solve_ivp() -> None:
    p = airborne(5.0)
    p.scale_inertia(2.0)
    s0 = [0.1, 0.2, 5.0, 0.2, -0.15, 0.4, 0.5, -0.3, 0.2, 0.8, -0.6, 1.1]
    p.s = list(s0)
    u = (1.05 * 2 * M * G, 0.02, -0.015, 0.003)
    gust = (0.5, -0.3, 0.2, 0.1)
    for _ in range(1000):
        p.step(1e-3, *u, 2 * M, *gust)
    ref = solve_ivp(
        lambda t, y: derivative(list(y), u, AF, 2 * M, gust, inertia_factor=2.0),
        (0.0, 1.0), s0, rtol=1e-11, atol=1e-12,
    )  # fmt: skip
    assert np.allclose(p.s, ref.y[:, -1], atol=1e-8)
    unscaled = derivative(s0, u, AF, 2 * M, gust)
    scaled = derivative(s0, u, AF, 2 * M, gust, inertia_factor=2.0)
    # The gyroscopic ratios do not change; the torque terms halve.
    half_torque = AF.arm_length_m / AF.jx_kg_m2 * 0.01  # half of l u2 / Jx with u2 = 0.02
    assert scaled[9] - gust[0] == pytest.approx(unscaled[9] - gust[0] - half_torque)
