"""From the daemon's per-axis PID gains to an autopilot's cascade parameters, by the profile's formulas.

Notation (docs/gains.md has the derivation): e = angle reference - angle [rad], r = body rate [rad/s],
FS = the torque full scale [N or N m] (normalised torque 1.0). The daemon's PID is
u = Kp e + Ki int(e) + Kd e', with e' = -r for a constant reference.

* ``rates`` mode: u is a rate demand [rad/s] into the autopilot's rate loop, as the angle P's output
  is, so ``angle_p = Kp`` one to one. Ki and Kd have no counterpart in a P-only angle loop.
* ``torque`` mode: the autopilot computes normalised torque = RATE_P (ANG_P e - r) + RATE_I int(ANG_P e - r)
  + RATE_D d/dt(...). Matching u / FS term by term for a constant reference gives
  ``rate_p = Kd / FS``, ``angle_p = Kp / Kd`` and, from RATE_I ANG_P int(e) = Ki int(e) / FS,
  ``rate_i = Ki / (ANG_P FS) = Ki Kd / (Kp FS)``. The rate I also adds RATE_I (e - e0), a proportional
  term the paper's PID does not have (small while RATE_I << RATE_P ANG_P); RATE_D acts on the angular
  acceleration, which the paper's PID does not use: it is left as it is.

A zero divisor gives a non-finite value, which the plan refuses (it is never sent).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import NamedTuple

from a2cpid_mav.config import AXIS_NAMES
from a2cpid_mav.gains.profile import ModeMap, ParamMap

__all__ = ["ATTITUDE_AXES", "ConversionResult", "Gains", "Target", "Unmapped", "apply_formula", "convert"]

ATTITUDE_AXES = ("roll", "pitch", "yaw")
_ROLES = ("angle_p", "rate_p", "rate_i")
#: Which of the axis gains each formula carries to the autopilot.
_USES = {"kp": ("kp",), "kp/kd": ("kp", "kd"), "kd/full_scale": ("kd",), "ki*kd/(kp*full_scale)": ("ki",)}


class Gains(NamedTuple):
    """PID gains of one axis in the daemon's units (command unit per axis unit, per unit s, per unit/s)."""

    kp: float
    ki: float
    kd: float


@dataclass(frozen=True)
class Target:
    """One parameter value computed from the gains of ``axis``; ``value`` may be non-finite (then refused)."""

    axis: str
    role: str
    param: str
    conversion: str
    value: float
    min: float
    max: float


@dataclass(frozen=True)
class Unmapped:
    """A learned gain with no counterpart in the profile: shown in the review, never pushed."""

    axis: str
    gain: str
    value: float
    reason: str


@dataclass(frozen=True)
class ConversionResult:
    targets: tuple[Target, ...]
    unmapped: tuple[Unmapped, ...]


def _div(num: float, den: float) -> float:
    if den != 0.0:
        return num / den
    return math.nan if num == 0.0 else math.copysign(math.inf, num)


def apply_formula(conversion: str, gains: Gains, full_scale: float | None) -> float:
    """The value of one profile ``conversion`` for ``gains``; ``full_scale`` [N or N m] for torque ones."""
    if conversion == "kp":
        return float(gains.kp)
    if conversion == "kp/kd":
        return _div(gains.kp, gains.kd)
    if full_scale is None:
        raise ValueError(f"conversion {conversion!r} needs the torque full scale")
    if conversion == "kd/full_scale":
        return _div(gains.kd, full_scale)
    if conversion == "ki*kd/(kp*full_scale)":
        # No integral gain means no rate I, whatever Kp and Kd are.
        return 0.0 if gains.ki == 0.0 else _div(gains.ki * gains.kd, gains.kp * full_scale)
    raise ValueError(f"unknown conversion {conversion!r}")


def convert(
    mode: str,
    gains: Mapping[str, Gains],
    mapping: ModeMap,
    full_scales: Mapping[str, float] | None = None,
) -> ConversionResult:
    """The parameter targets of ``gains`` (keyed by axis name) flown in ``mode``, and what is not pushed.

    ``full_scales`` [N, N, N m] keyed ``roll``, ``pitch``, ``yaw`` is needed in torque mode.
    """
    targets: list[Target] = []
    unmapped: list[Unmapped] = []
    for axis in AXIS_NAMES:
        if axis not in gains:
            continue
        g = gains[axis]
        if axis not in ATTITUDE_AXES:
            unmapped += [
                Unmapped(axis, name, float(v), "no counterpart: the altitude cascade is not mapped")
                for name, v in zip(Gains._fields, g, strict=True)
            ]
            continue
        used: set[str] = set()
        for role in _ROLES:
            entry: ParamMap = getattr(mapping.axis(axis), role)
            if entry.param is None:
                continue
            fs = None if full_scales is None else full_scales.get(axis)
            value = apply_formula(entry.conversion, g, fs)
            targets.append(Target(axis, role, entry.param, entry.conversion, value, entry.min, entry.max))
            used.update(_USES[entry.conversion])
        for name, v in zip(Gains._fields, g, strict=True):
            if name not in used:
                reason = (
                    f"no counterpart in {mode} mode: the autopilot's angle loop is P only"
                    if mode == "rates"
                    else "no counterpart in this profile"
                )
                unmapped.append(Unmapped(axis, name, float(v), reason))
    return ConversionResult(tuple(targets), tuple(unmapped))
