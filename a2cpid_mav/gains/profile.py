"""Autopilot gain profiles: which parameter each learned gain becomes, by which conversion, in which bounds.

A profile (``configs/profiles/NAME.yaml``) is validated like the rest of the configuration: unknown keys,
wrong types and out-of-range values are one :class:`~a2cpid_mav.errors.ConfigError` naming the file, the
key and the expectation. On top of the generic checks a profile must name valid MAVLink parameters
(1..16 ASCII characters, each at most once per control mode), have ``min <= max``, and use only the
conversions that make sense in a mode (``rates``: ``kp`` only; ``torque``: the three cascade formulas).
The formulas themselves live in :mod:`a2cpid_mav.gains.conversion` and are derived in docs/gains.md.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

from a2cpid_mav.config.schema import from_mapping, load_yaml_mapping, section, setting
from a2cpid_mav.errors import ConfigError

__all__ = [
    "CONVERSIONS",
    "PROFILE_DIR",
    "AxisMap",
    "Conversion",
    "FullScaleSource",
    "ModeMap",
    "ParamIO",
    "ParamMap",
    "Profile",
    "RateGainMap",
    "RateParam",
    "TunedMap",
    "load_profile",
    "resolve_profile",
]

PROFILE_DIR = Path(__file__).resolve().parent.parent.parent / "configs" / "profiles"

#: The conversions a profile entry may name (see conversion.py and docs/gains.md for the derivations).
Conversion = Literal["kp", "kp/kd", "kd/full_scale", "ki*kd/(kp*full_scale)"]
CONVERSIONS: tuple[str, ...] = ("kp", "kp/kd", "kd/full_scale", "ki*kd/(kp*full_scale)")
_MODE_CONVERSIONS = {"rates": ("kp",), "torque": ("kp/kd", "kd/full_scale", "ki*kd/(kp*full_scale)")}
_PARAM_NAME_LEN = 16


@dataclass(frozen=True)
class ParamMap:
    """One autopilot parameter fed from the learned gains of one axis (``param`` null: nothing pushed)."""

    param: str | None = setting(None, unit="1", doc="autopilot parameter name; null = no counterpart")
    conversion: Conversion = setting(
        "kp", unit="1", doc="formula from the axis gains (kp, ki, kd) and the torque full scale"
    )
    min: float = setting(0.0, unit="param unit", doc="smallest value that may be pushed")
    max: float = setting(math.inf, unit="param unit", doc="largest value that may be pushed")


@dataclass(frozen=True)
class AxisMap:
    """The cascade parameters of one attitude axis: angle P, then the rate loop's P and I."""

    angle_p: ParamMap = section(ParamMap, doc="angle error -> rate demand, (rad/s)/rad")
    rate_p: ParamMap = section(ParamMap, doc="rate error -> normalised torque, 1/(rad/s)")
    rate_i: ParamMap = section(ParamMap, doc="rate error integral -> normalised torque, 1/rad")


@dataclass(frozen=True)
class ModeMap:
    """Per attitude axis mapping for one control mode (z has no counterpart in the cascades)."""

    roll: AxisMap = section(AxisMap, doc="roll")
    pitch: AxisMap = section(AxisMap, doc="pitch")
    yaw: AxisMap = section(AxisMap, doc="yaw")

    def axis(self, name: str) -> AxisMap:
        mapping: AxisMap = getattr(self, name)
        return mapping


@dataclass(frozen=True)
class RateParam:
    """A rate gain pushed as it is (a tune-mode result is already in the autopilot's units)."""

    param: str | None = setting(None, unit="1", doc="autopilot parameter name; null = not pushable")
    min: float = setting(0.0, unit="param unit", doc="smallest value that may be pushed")
    max: float = setting(math.inf, unit="param unit", doc="largest value that may be pushed")


@dataclass(frozen=True)
class RateGainMap:
    """The rate PID of one axis."""

    p: RateParam = section(RateParam, doc="rate P, normalised torque per rad/s")
    i: RateParam = section(RateParam, doc="rate I, normalised torque per rad")
    d: RateParam = section(RateParam, doc="rate D, normalised torque per rad/s^2")


@dataclass(frozen=True)
class TunedMap:
    """The rate gains ``gains push --tuned FILE`` may set, and their bounds."""

    roll: RateGainMap = section(RateGainMap, doc="roll")
    pitch: RateGainMap = section(RateGainMap, doc="pitch")
    yaw: RateGainMap = section(RateGainMap, doc="yaw")

    def entries(self) -> list[tuple[str, RateParam]]:
        """(dotted key, entry) of every named parameter, roll P first."""
        out = []
        for axis in ("roll", "pitch", "yaw"):
            for term in ("p", "i", "d"):
                entry: RateParam = getattr(getattr(self, axis), term)
                if entry.param is not None:
                    out.append((f"tuned.{axis}.{term}", entry))
        return out

    def bounds(self) -> dict[str, tuple[float, float]]:
        """(min, max) by parameter name."""
        return {e.param: (e.min, e.max) for _, e in self.entries() if e.param is not None}


@dataclass(frozen=True)
class FullScaleSource:
    """Torque full scales (normalised torque 1.0 in N or N m): vehicle param, else here, else state."""

    roll_param: str | None = setting(None, unit="1", doc="vehicle param holding the roll full scale [N]")
    pitch_param: str | None = setting(None, unit="1", doc="vehicle param holding the pitch full scale [N]")
    yaw_param: str | None = setting(None, unit="1", doc="vehicle param holding the yaw full scale [N m]")
    roll_n: float | None = setting(
        None,
        unit="N",
        doc="roll full scale if the vehicle has no param (null: the state's vehicle section)",
        min=0.0,
        min_exclusive=True,
    )
    pitch_n: float | None = setting(
        None,
        unit="N",
        doc="pitch full scale if the vehicle has no param (null: from the state)",
        min=0.0,
        min_exclusive=True,
    )
    yaw_nm: float | None = setting(
        None,
        unit="N m",
        doc="yaw full scale if the vehicle has no param (null: from the state)",
        min=0.0,
        min_exclusive=True,
    )


@dataclass(frozen=True)
class ParamIO:
    """How parameter reads and sets are retried."""

    timeout_s: float = setting(
        0.5, unit="s", doc="wait this long for a PARAM_VALUE before resending", min=0.0, min_exclusive=True
    )
    retries: int = setting(3, unit="1", doc="resends after the first try", min=0, max=20)
    probe_timeout_s: float = setting(
        0.3,
        unit="s",
        doc="wait for an optional param (full scales) before taking the fallback",
        min=0.0,
        min_exclusive=True,
    )


@dataclass(frozen=True)
class Profile:
    """A whole profile file."""

    name: str = setting("", unit="1", doc="profile name")
    autopilot: str = setting("", unit="1", doc="autopilot family and versions the names and bounds are from")
    mav_autopilot: int = setting(
        0,
        unit="1",
        doc="MAV_AUTOPILOT of the vehicles it is for, as their HEARTBEAT says (3 ArduPilot, 12 PX4): a "
        "vehicle of another is refused before any parameter is read; 0: not checked",
        min=0,
        max=255,
    )
    description: str = setting("", unit="1", doc="free text")
    max_change_pct: float = setting(
        50.0,
        unit="%",
        doc="largest change of one param in one push (--max-change overrides)",
        min=0.0,
        min_exclusive=True,
    )
    full_scale: FullScaleSource = section(FullScaleSource, doc="torque full scales")
    params: ParamIO = section(ParamIO, doc="parameter protocol timing")
    rates: ModeMap = section(ModeMap, doc="gains flown in control.mode rates")
    torque: ModeMap = section(ModeMap, doc="gains flown in control.mode torque")
    tuned: TunedMap = section(TunedMap, doc="rate gains of a tune-mode result (gains push --tuned)")

    def mode(self, name: str) -> ModeMap:
        if name not in _MODE_CONVERSIONS:
            raise ConfigError(f"control mode {name!r} unknown, expected 'rates' or 'torque'")
        mapping: ModeMap = getattr(self, name)
        return mapping


def resolve_profile(name_or_file: str) -> Path:
    """A bare name (``ardupilot``) means configs/profiles/NAME.yaml; anything else is a path."""
    if "/" not in name_or_file and not name_or_file.endswith((".yaml", ".yml")):
        return PROFILE_DIR / f"{name_or_file}.yaml"
    return Path(name_or_file)


def load_profile(name_or_file: str) -> Profile:
    """Load and validate a profile; one ConfigError lists every fault with file and key."""
    path = resolve_profile(name_or_file)
    if not path.is_file():
        known = ", ".join(sorted(p.stem for p in PROFILE_DIR.glob("*.yaml")))
        raise ConfigError(f"{path}: no such profile file (profile names: {known})")
    profile = from_mapping(Profile, load_yaml_mapping(path), source=str(path))
    errors = _check(profile)
    if errors:
        raise ConfigError("\n".join(f"{path}: {e}" for e in errors))
    return profile


def _check(profile: Profile) -> list[str]:
    errors: list[str] = []
    for key in ("roll_param", "pitch_param", "yaw_param"):
        name = getattr(profile.full_scale, key)
        if name is not None and not _valid_name(name):
            errors.append(f"full_scale.{key}: {name!r} is not a parameter name (1..16 ASCII characters)")
    for mode, allowed in _MODE_CONVERSIONS.items():
        seen: dict[str, str] = {}
        for axis in ("roll", "pitch", "yaw"):
            axis_map = profile.mode(mode).axis(axis)
            for role in ("angle_p", "rate_p", "rate_i"):
                entry: ParamMap = getattr(axis_map, role)
                key = f"{mode}.{axis}.{role}"
                if entry.param is None:
                    continue
                if not _valid_name(entry.param):
                    errors.append(f"{key}.param: {entry.param!r} is not a parameter name (1..16 ASCII)")
                elif entry.param in seen:
                    errors.append(f"{key}.param: {entry.param} is already fed by {seen[entry.param]}")
                else:
                    seen[entry.param] = key
                if entry.conversion not in allowed:
                    errors.append(
                        f"{key}.conversion: {entry.conversion!r} does not apply to {mode} mode gains, "
                        f"expected one of {', '.join(repr(c) for c in allowed)}"
                    )
                if not entry.min <= entry.max:
                    errors.append(f"{key}: min {entry.min!r} is above max {entry.max!r}")
    tuned_seen: dict[str, str] = {}
    for key, rate in profile.tuned.entries():
        assert rate.param is not None
        if not _valid_name(rate.param):
            errors.append(f"{key}.param: {rate.param!r} is not a parameter name (1..16 ASCII)")
        elif rate.param in tuned_seen:
            errors.append(f"{key}.param: {rate.param} is already {tuned_seen[rate.param]}")
        tuned_seen[rate.param] = key
        if not rate.min <= rate.max:
            errors.append(f"{key}: min {rate.min!r} is above max {rate.max!r}")
    return errors


def _valid_name(name: str) -> bool:
    return (
        name.isascii() and 1 <= len(name) <= _PARAM_NAME_LEN and "\x00" not in name and name.strip() == name
    )
