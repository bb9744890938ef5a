"""Airframe description: the physical constants of the paper's plant, from `configs/airframes/*.yaml`."""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

from .yamlcheck import Section, load_mapping

__all__ = [
    "AIRFRAME_DIR",
    "Airframe",
    "known_airframes",
    "load_airframe",
    "missing_airframe",
    "resolve_airframe",
]

AIRFRAME_DIR = Path(__file__).resolve().parent.parent / "configs" / "airframes"


@dataclass(frozen=True)
class Airframe:
    """Physical constants (SI units). Derived speeds follow from thrust-to-weight at the nominal mass."""

    name: str
    mass_kg: float  # m, nominal take-off mass
    gravity_m_s2: float  # g
    arm_length_m: float  # l, centre to rotor axis
    jx_kg_m2: float
    jy_kg_m2: float
    jz_kg_m2: float
    thrust_coeff_n_s2: float  # b: rotor thrust = b Omega^2
    drag_coeff_n_m_s2: float  # d: rotor reaction torque = d Omega^2
    thrust_to_weight: float = 2.0  # 4 b Omega_max^2 = twr m g
    omega_min_rad_s: float = 0.0
    motor_tau_s: float = 0.0  # first-order motor lag on Omega, 0 = none

    @property
    def omega_max_rad_s(self) -> float:
        return math.sqrt(
            self.thrust_to_weight * self.mass_kg * self.gravity_m_s2 / (4.0 * self.thrust_coeff_n_s2)
        )

    @property
    def omega_hover_rad_s(self) -> float:
        return math.sqrt(self.mass_kg * self.gravity_m_s2 / (4.0 * self.thrust_coeff_n_s2))

    @property
    def full_thrust_n(self) -> float:
        """u1 at actuator thrust 1.0: 4 b Omega_max^2."""
        return 4.0 * self.thrust_coeff_n_s2 * self.omega_max_rad_s**2

    @property
    def full_roll_n(self) -> float:
        """u2 at actuator roll 1.0 (and u3 at pitch 1.0): b Omega_max^2."""
        return self.thrust_coeff_n_s2 * self.omega_max_rad_s**2

    @property
    def full_yaw_n_m(self) -> float:
        """u4 at actuator yaw 1.0: 2 d Omega_max^2."""
        return 2.0 * self.drag_coeff_n_m_s2 * self.omega_max_rad_s**2


def resolve_airframe(name_or_path: str) -> Path:
    """A bare name (`paper`) means configs/airframes/paper.yaml; anything else is a path."""
    p = Path(name_or_path)
    if p.suffix in (".yaml", ".yml") or p.parent != Path("."):
        return p
    return AIRFRAME_DIR / f"{name_or_path}.yaml"


def known_airframes() -> list[str]:
    """The airframe names: the files in configs/airframes, without their suffix."""
    return sorted(p.stem for p in AIRFRAME_DIR.glob("*.yaml"))


def missing_airframe(name_or_path: str) -> str | None:
    """Why ``name_or_path`` (a name or a path) names no airframe file, listing the names; None if it does."""
    path = resolve_airframe(name_or_path)
    if path.is_file():
        return None
    return f"no airframe file {path} (airframe names: {', '.join(known_airframes())})"


def load_airframe(name_or_path: str = "paper") -> Airframe:
    path = resolve_airframe(name_or_path)
    s = Section(load_mapping(path), path)
    s.ignore("description", "source")
    af = Airframe(
        name=s.string("name", path.stem),
        mass_kg=s.number("mass_kg", None, 1e-3, 1e4, "kg"),
        gravity_m_s2=s.number("gravity_m_s2", 9.81, 0.1, 100.0, "m/s^2"),
        arm_length_m=s.number("arm_length_m", None, 1e-3, 100.0, "m"),
        jx_kg_m2=s.number("jx_kg_m2", None, 1e-9, 1e4, "kg m^2"),
        jy_kg_m2=s.number("jy_kg_m2", None, 1e-9, 1e4, "kg m^2"),
        jz_kg_m2=s.number("jz_kg_m2", None, 1e-9, 1e4, "kg m^2"),
        thrust_coeff_n_s2=s.number("thrust_coeff_n_s2", None, 1e-12, 1.0, "N s^2"),
        drag_coeff_n_m_s2=s.number("drag_coeff_n_m_s2", None, 1e-14, 1.0, "N m s^2"),
        thrust_to_weight=s.number("thrust_to_weight", 2.0, 1.05, 20.0),
        omega_min_rad_s=s.number("omega_min_rad_s", 0.0, 0.0, 1e5, "rad/s"),
        motor_tau_s=s.number("motor_tau_s", 0.0, 0.0, 1.0, "s"),
    )
    s.done()
    if af.omega_min_rad_s >= af.omega_max_rad_s:
        raise s.error("omega_min_rad_s", f"must be below omega_max = {af.omega_max_rad_s:.1f} rad/s")
    return af
