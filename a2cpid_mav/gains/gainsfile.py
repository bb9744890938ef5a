"""``gains push --from FILE``: gains to push from a file instead of a learner state.

Two forms are read (YAML or JSON, JSON being YAML):

* the output of ``gains dump --format yaml|json``: each axis' ``effective`` gains are pushed, the mode
  and torque full scale are taken from the axis entries' ``mode`` and ``full_scale``, the ``static``
  gains (if there) tell the review the part of each change that is learned;
* a simple mapping::

      mode: torque                 # the control mode the gains are for: rates | torque
      roll:  {kp: 0.5, ki: 0.0, kd: 0.2}
      pitch: {kp: 0.5, ki: 0.0, kd: 0.2}
      yaw:   {kp: 3.0, ki: 0.0, kd: 0.3}
      full_scale: {roll_n: 3.188, pitch_n: 3.188, yaw_nm: 0.1528}   # optional, torque mode

Axes may be left out (nothing is pushed for them). Every fault is one ConfigError naming file and key.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from a2cpid_mav.config import AXIS_NAMES
from a2cpid_mav.config.schema import is_finite_number, load_yaml_mapping, where_key_written
from a2cpid_mav.errors import ConfigError
from a2cpid_mav.gains.conversion import Gains
from a2cpid_mav.gains.report import COMMAND_UNITS, GainSet

__all__ = ["load_gains_file", "parse_gains_mapping"]

_FULL_SCALE_KEYS = {"roll_n": "roll", "pitch_n": "pitch", "yaw_nm": "yaw"}


def load_gains_file(path: Path) -> GainSet:
    """Read ``path`` (see the module docstring); raises ConfigError naming the file and the key."""
    return parse_gains_mapping(load_yaml_mapping(path), source=str(path))


def _number(raw: Any, key: str, errors: list[str], *, positive: bool = False) -> float | None:
    if not is_finite_number(raw):
        errors.append(f"{key}: expected a finite number, got {raw!r}")
        return None
    if positive and raw <= 0:
        errors.append(f"{key}: expected a positive number, got {raw!r}")
        return None
    return float(raw)


def _gains(raw: Any, key: str, errors: list[str]) -> Gains | None:
    if not isinstance(raw, dict) or set(raw) != set(Gains._fields):
        errors.append(f"{key}: expected a mapping with exactly kp, ki, kd, got {raw!r}")
        return None
    values = [_number(raw[k], f"{key}.{k}", errors) for k in Gains._fields]
    return None if any(v is None for v in values) else Gains(*(float(v or 0.0) for v in values))


def _dump_entry(
    axis: str,
    entry: dict[str, Any],
    modes: set[str],
    full_scales: dict[str, float],
    static: dict[str, Gains],
    errors: list[str],
) -> Gains | None:
    """The effective gains of one axis entry of ``gains dump`` output; its mode, full scale and static
    gains are added to ``modes``, ``full_scales`` and ``static``."""
    if "mode" in entry:
        modes.add(str(entry["mode"]))
    if "full_scale" in entry:
        fs = _number(entry["full_scale"], f"{axis}.full_scale", errors, positive=True)
        if fs is not None:
            full_scales[axis] = fs
    static_gains = _gains(entry["static"], f"{axis}.static", errors) if "static" in entry else None
    if static_gains is not None:
        static[axis] = static_gains
    return _gains(entry["effective"], f"{axis}.effective", errors)


def parse_gains_mapping(data: dict[str, Any], *, source: str) -> GainSet:
    """A :class:`GainSet` from already parsed file content."""
    errors: list[str] = []
    known = {"mode", "full_scale", *AXIS_NAMES}
    errors += [f"{k}: unknown key (known keys: {', '.join(sorted(known))})" for k in data if k not in known]
    modes: set[str] = set()
    if "mode" in data:
        modes.add(str(data["mode"]))
    gains: dict[str, Gains] = {}
    static: dict[str, Gains] = {}
    full_scales: dict[str, float] = {}
    for axis in AXIS_NAMES:
        if axis not in data:
            continue
        entry = data[axis]
        if isinstance(entry, dict) and "effective" in entry:  # the dump form
            g = _dump_entry(axis, entry, modes, full_scales, static, errors)
        else:
            g = _gains(entry, axis, errors)
        if g is not None:
            gains[axis] = g
    raw_fs = data.get("full_scale", {})
    if not isinstance(raw_fs, dict):
        errors.append(f"full_scale: expected a mapping of roll_n, pitch_n, yaw_nm, got {raw_fs!r}")
        raw_fs = {}
    for key, raw in raw_fs.items():
        if key not in _FULL_SCALE_KEYS:
            errors.append(f"full_scale.{key}: unknown key (known keys: roll_n, pitch_n, yaw_nm)")
            continue
        fs = _number(raw, f"full_scale.{key}", errors, positive=True)
        if fs is not None:
            full_scales[_FULL_SCALE_KEYS[key]] = fs
    if not modes:
        errors.append(
            "mode: missing, expected 'rates' or 'torque' (the control mode the gains were flown in)"
        )
    elif len(modes) > 1:
        errors.append(f"mode: the axes disagree ({', '.join(sorted(modes))}), expected one mode")
    elif next(iter(modes)) not in COMMAND_UNITS:
        errors.append(f"mode: expected 'rates' or 'torque', got {next(iter(modes))!r}")
    if not gains and not errors:
        errors.append(f"no axis gains: expected at least one of {', '.join(AXIS_NAMES)}")
    if errors:  # each fault starts with its dotted key, which names its line in the file
        lines = (f"{source}: {e}{where_key_written(data, e.split(':', 1)[0], source)}" for e in errors)
        raise ConfigError("\n".join(lines))
    return GainSet(next(iter(modes)), gains, full_scales, source, static)
