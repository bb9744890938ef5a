"""The SITL's view of a scenario file: airframe, seed, duration and disturbances.

The sections `name`, `description`, `reference` and `controller` belong to the companion and are ignored;
any other unknown key, wrong type or out-of-range value is a ConfigError naming file and key.
"""

from __future__ import annotations

import bisect
import dataclasses
import math
from dataclasses import dataclass, field
from pathlib import Path

from .airframe import missing_airframe, resolve_airframe
from .wind import GUST_PRESETS, GustConfig
from .yamlcheck import Section, load_mapping

__all__ = ["MassSchedule", "Scenario", "SensorNoise", "load_scenario", "paper_mass_schedule"]

_COMPANION_SECTIONS = ("name", "description", "reference", "controller", "metrics_from_s")


@dataclass(frozen=True)
class MassSchedule:
    """Piecewise-constant mass factor: factor[i] applies from times_s[i] on (before the first: 1).

    ``scale_inertia``: the inertias Jx, Jy, Jz scale with the same factor, as they do when the added
    mass is distributed like the airframe's own (same radius of gyration); False (the paper's
    scenarios) changes the translational dynamics only.
    """

    times_s: tuple[float, ...] = ()
    factors: tuple[float, ...] = ()
    scale_inertia: bool = False

    def factor(self, t_s: float) -> float:
        i = bisect.bisect_right(self.times_s, t_s) - 1
        return self.factors[i] if i >= 0 else 1.0


def paper_mass_schedule(duration_s: float) -> MassSchedule:
    """m0 -> 2 m0 -> 3 m0 -> 2 m0 -> m0 in equal fifths of `duration_s`."""
    fifth = duration_s / 5.0
    return MassSchedule(tuple(i * fifth for i in range(5)), (1.0, 2.0, 3.0, 2.0, 1.0))


@dataclass(frozen=True)
class SensorNoise:
    attitude_rad: float = 0.0  # std on phi, theta, psi
    rate_rad_s: float = 0.0  # std on the Euler rates
    position_m: float = 0.0  # std on x, y, z


@dataclass(frozen=True)
class Scenario:
    airframe: str = "paper"  # a name in configs/airframes or a path (absolute if the file gave a path)
    seed: int = 0
    duration_s: float = 100.0
    gusts: GustConfig | None = None  # None: leave the SIM_GUST_* params as they are
    mass_schedule: MassSchedule = field(default_factory=MassSchedule)
    sensor_noise: SensorNoise | None = None
    telemetry_latency_periods: int | None = None


def load_scenario(path: Path) -> Scenario:
    top = Section(load_mapping(path), path)
    top.ignore(*_COMPANION_SECTIONS)
    airframe = _airframe_relative_to_file(path, top.string("airframe", "paper"))
    why = missing_airframe(airframe)
    if why is not None:
        raise top.error("airframe", why)
    seed = top.integer("seed", 0, 0, 2**63 - 1)
    duration = top.number("duration_s", 100.0, 0.1, 1e6, "s")
    dist = top.section("disturbances")
    top.done()

    gusts: GustConfig | None = None
    if dist.has("gusts"):
        g = dist.section("gusts")
        preset = g.string("preset", "none", tuple(GUST_PRESETS))
        base = GUST_PRESETS[preset]
        gusts = GustConfig(
            tau_s=g.number("tau_s", base.tau_s, 1e-3, 100.0, "s"),
            rho=g.number("rho", base.rho, 0.0, 1000.0, "rad/s^2/sqrt(s)"),
            k_rp=g.number("roll_pitch_scale", base.k_rp, 0.0, 100.0),
            k_yaw=g.number("yaw_scale", base.k_yaw, 0.0, 100.0),
            k_z=g.number("z_scale", base.k_z, 0.0, 100.0, "(m/s^2)/(rad/s^2)"),
        )
        g.done()

    schedule = MassSchedule()
    if dist.has("mass_schedule"):
        schedule = _mass_schedule(dist, duration)

    noise: SensorNoise | None = None
    if dist.has("sensor_noise"):
        n = dist.section("sensor_noise")
        noise = SensorNoise(
            attitude_rad=n.number("attitude_rad", 0.0, 0.0, 1.0, "rad"),
            rate_rad_s=n.number("rate_rad_s", 0.0, 0.0, 10.0, "rad/s"),
            position_m=n.number("position_m", 0.0, 0.0, 10.0, "m"),
        )
        n.done()
    latency = (
        dist.integer("telemetry_latency_periods", -1, 0, 100)
        if dist.has("telemetry_latency_periods")
        else None
    )
    dist.done()
    return Scenario(airframe, seed, duration, gusts, schedule, noise, latency)


def _airframe_relative_to_file(scenario: Path, airframe: str) -> str:
    """An airframe path given in a scenario file is relative to that file's directory, not to the
    current one; it is made absolute, so that it still holds in a copy elsewhere. A name stays a name."""
    if resolve_airframe(airframe).is_absolute():  # a name (configs/airframes/NAME.yaml) or an absolute path
        return airframe
    return str((scenario.parent / airframe).resolve())


def _mass_schedule(dist: Section, duration_s: float) -> MassSchedule:
    """``mass_schedule: STEPS`` or ``mass_schedule: {steps: STEPS, scale_inertia: BOOL}``."""
    raw = dist.raw("mass_schedule")
    if not isinstance(raw, dict):
        return _mass_steps(dist, "mass_schedule", raw, duration_s)
    sub = dist.section("mass_schedule")
    scale = sub.raw("scale_inertia", False)
    if not isinstance(scale, bool):
        raise sub.error("scale_inertia", f"expected true or false, got {scale!r}")
    steps = _mass_steps(sub, "steps", sub.raw("steps", "none"), duration_s)
    sub.done()
    return dataclasses.replace(steps, scale_inertia=scale)


def _mass_steps(dist: Section, key: str, raw: object, duration_s: float) -> MassSchedule:
    expect = (
        "'paper', 'none', or a list of [t_s, mass_factor] pairs with finite increasing t_s >= 0 and "
        "factor in (0, 10]"
    )
    if raw in ("none", None):
        return MassSchedule()
    if raw == "paper":
        return paper_mass_schedule(duration_s)
    if not isinstance(raw, list) or not raw:
        raise dist.error(key, f"expected {expect}, got {raw!r}")
    times: list[float] = []
    factors: list[float] = []
    for item in raw:
        ok = isinstance(item, list | tuple) and len(item) == 2
        ok = ok and all(isinstance(v, int | float) and not isinstance(v, bool) for v in item)
        # NaN compares False with everything, so it must be refused by name: bisect over a NaN time
        # would give the wrong factors.
        ok = ok and all(math.isfinite(v) for v in item)
        if (
            not ok
            or not 0.0 < float(item[1]) <= 10.0
            or float(item[0]) < 0.0
            or (times and item[0] <= times[-1])
        ):
            raise dist.error(key, f"expected {expect}, got {item!r}")
        times.append(float(item[0]))
        factors.append(float(item[1]))
    return MassSchedule(tuple(times), tuple(factors))
