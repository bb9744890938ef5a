"""The vehicle in memory: seeded disturbances, mass schedule, sensor noise, latency, unknown messages."""

from __future__ import annotations

import struct

import numpy as np
import pytest

from sitl.airframe import load_airframe
from sitl.autopilot import Mode
from sitl.endpoint import Endpoint
from sitl.params import ParamStore
from sitl.scenario import MassSchedule, Scenario, SensorNoise
from sitl.vehicle import Vehicle
from sitl.wind import GUST_PRESETS

LEVEL = (1.0, 0.0, 0.0, 0.0)


def hover_vehicle(scenario: Scenario) -> Vehicle:
    v = Vehicle(load_airframe("paper"), ParamStore(), scenario)
    v.autopilot.set_mode(Mode.GUIDED)
    v.step()
    v.autopilot.arm(force=False)
    return v


def fly(v: Vehicle, seconds: float, thrust: float = 0.5) -> None:
    for _ in range(round(seconds * 100)):
        v.autopilot.offboard_attitude(v.time_us, 128, LEVEL, (0.0, 0.0, 0.0), thrust)
        v.advance(10_000)


def test_same_seed_same_flight_different_seed_different() -> None:
    def run(seed: int) -> list[float]:
        v = hover_vehicle(Scenario(seed=seed, gusts=GUST_PRESETS["authors_code"]))
        fly(v, 1.0, 0.75)
        fly(v, 1.0)
        return list(v.plant.s)

    assert run(4) == run(4)
    assert run(4) != run(5)


def test_mass_schedule_and_altitude_integrator() -> None:
    v = hover_vehicle(Scenario(mass_schedule=MassSchedule((0.0, 4.0), (1.0, 1.3))))
    fly(v, 2.0, 0.75)
    fly(v, 2.0)
    z = v.plant.s[2]
    fly(v, 0.5)
    assert v.mass_kg == pytest.approx(1.3 * 0.65)
    fly(v, 6.0)
    assert v.plant.s[2] == pytest.approx(z, abs=0.1)  # the accel integrator found the new hover throttle
    assert v.autopilot.last.thrust == pytest.approx(0.65, abs=0.03)


@pytest.mark.parametrize("scale_inertia", [False, True])
def test_mass_schedule_scales_inertia_only_when_asked(scale_inertia: bool) -> None:
    sched = MassSchedule((0.0, 1.0), (1.0, 2.0), scale_inertia=scale_inertia)
    v = hover_vehicle(Scenario(mass_schedule=sched))
    fly(v, 1.5, 0.75)
    assert v.mass_kg == pytest.approx(2 * 0.65)
    assert v.plant.inertia_factor == (2.0 if scale_inertia else 1.0)
    # A roll torque step of 0.05 (normalised) for 0.1 s: the rate it builds halves with the inertia.
    v.autopilot.set_mode(Mode.STABILIZE)
    rate0 = v.plant.s[9]
    v.plant.step(0.1, v.mass_kg * 9.81, 0.05 * v.full_roll_n, 0.0, 0.0, v.mass_kg)
    expected = v.af.arm_length_m * 0.05 * v.full_roll_n / v.af.jx_kg_m2 * 0.1
    assert v.plant.s[9] - rate0 == pytest.approx(expected / (2.0 if scale_inertia else 1.0), rel=1e-2)


def test_sensor_noise_statistics_and_isolation() -> None:
    noise = SensorNoise(attitude_rad=0.01, rate_rad_s=0.05, position_m=0.02)
    v = Vehicle(load_airframe("paper"), ParamStore(), Scenario(seed=2, sensor_noise=noise))
    samples = []
    for _ in range(2000):
        v.time_us += 1000  # distinct instants on the ground: truth is all zeros
        samples.append(v.snapshot())
    a = np.array([s[1:] for s in samples])  # (2000, 12) without time
    assert a[:, 3].std() == pytest.approx(0.01, rel=0.1)
    assert a[:, 9].std() == pytest.approx(0.05, rel=0.1)
    assert a[:, 2].std() == pytest.approx(0.02, rel=0.1)
    assert np.all(a[:, 6:9] == 0.0)  # velocities are not noised
    assert v.snapshot() is v.snapshot()  # one draw per instant, so resends repeat it


def test_telemetry_latency_in_periods() -> None:
    v = Vehicle(load_airframe("paper"), ParamStore(), Scenario(telemetry_latency_periods=3))
    v.autopilot.set_mode(Mode.GUIDED)
    assert v.autopilot.arm(force=False)[0]
    truth = {}
    for _ in range(200):
        v.autopilot.offboard_attitude(v.time_us, 0, LEVEL, (0.0, 0.0, 0.0), 0.8)
        v.advance(10_000)
        truth[v.time_us] = v.plant.s[2]
    snap = v.snapshot()
    assert snap.time_us == v.time_us - 30_000
    assert snap.z == truth[snap.time_us] and snap.z < v.plant.s[2]


def test_unknown_message_ids_counted() -> None:
    ep = Endpoint(Vehicle(load_airframe("paper"), ParamStore()), ["t"])
    frame = struct.pack("<BBBBBBBHB", 253, 4, 0, 0, 0, 255, 190, 0xBEEF, 0x0A) + b"abcd\x00\x00"
    ep.receive(0, frame)
    assert ep.count.rx_unknown == 1 and ep.links[0].out == []


def test_gusts_switched_off_in_flight_leave_no_gust() -> None:
    v = hover_vehicle(Scenario(gusts=GUST_PRESETS["authors_code"]))
    v.params.set("SIM_GUST_Z_K", 0.5)
    fly(v, 1.0)
    assert v.gust != (0.0, 0.0, 0.0, 0.0)
    v.params.set("SIM_GUST_RHO", 0.0)
    fly(v, 0.1)
    assert v.gust == (0.0, 0.0, 0.0, 0.0)  # seen by the accelerometer (az) and SIM_GUST
    assert v.gusts.d == [0.0, 0.0, 0.0, 0.0]
    v.params.set("SIM_GUST_RHO", 5.0)  # back on: a fresh process, not the frozen one
    v.step()
    assert max(abs(g) for g in v.gust) < 1.0


def test_latency_re_enabled_does_not_replay_old_history() -> None:
    v = Vehicle(load_airframe("paper"), ParamStore(), Scenario(telemetry_latency_periods=5))
    fly(v, 0.5)
    assert v.snapshot().time_us == v.time_us - 50_000
    v.params.set("SIM_TLM_LAT", 0.0)
    fly(v, 1.0)
    assert v.snapshot().time_us == v.time_us
    v.params.set("SIM_TLM_LAT", 5.0)
    last = v.time_us
    for _ in range(10):
        fly(v, 0.01)
        t = v.snapshot().time_us
        assert last <= t <= v.time_us  # never back to before the pause
        last = t
    assert t == v.time_us - 50_000


def test_first_controller_dt_is_one_loop_period() -> None:
    v = Vehicle(load_airframe("paper"), ParamStore())
    seen: list[float] = []
    update = v.autopilot.update

    def spy(t_us: int, dt: float, *args: object) -> object:
        seen.append(dt)
        return update(t_us, dt, *args)  # type: ignore[arg-type]

    v.autopilot.update = spy  # type: ignore[method-assign]
    v.advance(10_000)
    assert seen[0] == pytest.approx(1.0 / 400.0)  # SCHED_LOOP_RATE at 1 kHz physics
    assert seen[1:] == pytest.approx([0.003, 0.002, 0.003])  # then the true spacing (3, 2, 3 ... ms)


def test_a_latency_from_the_start_shows_a_new_sample_every_period_from_the_first() -> None:
    """A lock-step companion acts on new samples only: with the latency of a scenario, the first sample
    shown is already the latent one, and each period shows the next, never one again."""
    v = Vehicle(load_airframe("paper"), ParamStore(), Scenario(telemetry_latency_periods=3))
    shown = [v.snapshot().time_us]
    for _ in range(10):
        v.advance(10_000)
        shown.append(v.snapshot().time_us)
    assert shown == [shown[0] + 10_000 * k for k in range(11)]
    assert v.time_us - shown[-1] == 30_000
