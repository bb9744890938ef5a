"""The companion's view of a scenario file: name, duration, seed, reference and controller overrides.

A scenario file holds airframe + disturbances + reference + duration + seed + controller overrides.
The SITL reads ``airframe``, ``seed``, ``duration_s`` and ``disturbances`` (see docs/sitl.md); this
module reads ``name``, ``description``, ``duration_s``, ``seed``, ``metrics_from_s``, ``reference``
(the keys of the config's ``reference`` section) and ``controller`` (any part of the daemon's config,
merged over the defaults). Every key is validated here or by the SITL; an error names file and key.
"""

from __future__ import annotations

import dataclasses
import math
import re
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from a2cpid_mav.config import Config, ReferenceConfig, to_mapping
from a2cpid_mav.config.schema import as_float, deep_merge, from_mapping, load_yaml_mapping, where_written
from a2cpid_mav.errors import ConfigError
from sitl.airframe import load_airframe
from sitl.errors import SitlError
from sitl.scenario import load_scenario as load_sitl_scenario

__all__ = [
    "DURATION_EXPECTED",
    "MIN_DURATION_S",
    "SCENARIO_DIR",
    "Scenario",
    "check_duration",
    "check_sitl_side",
    "load_scenario",
    "resolve_scenario",
    "write_scenario_copy",
]

SCENARIO_DIR = Path(__file__).resolve().parents[2] / "configs" / "scenarios"
MIN_DURATION_S = 0.1  # the shortest scenario duration, here and in the SITL [s]
MAX_DURATION_S = 1e6  # the longest, which the SITL allows [s]
DURATION_EXPECTED = (
    f"expected a finite number of seconds >= {MIN_DURATION_S:g} and <= {MAX_DURATION_S:g} (the shortest "
    "and the longest scenario duration)"
)
# A name is part of the run directories' names (runs/NAME-CONTROLLER-seedN): nothing that leaves --out.
_NAME = re.compile(r"[A-Za-z0-9_-][A-Za-z0-9_.-]*")
_SITL_KEYS = ("airframe", "disturbances")
_KEYS = (
    "name",
    "description",
    "duration_s",
    "seed",
    "metrics_from_s",
    "reference",
    "controller",
    *_SITL_KEYS,
)


@dataclass(frozen=True)
class Scenario:
    path: Path
    name: str
    description: str
    duration_s: float
    seed: int
    metrics_from_s: float  # metrics ignore the take-off before this time [s]
    reference: ReferenceConfig
    controller: Mapping[str, Any]  # overrides of the daemon config, validated

    def config(self, base: Config) -> Config:
        """``base`` with this scenario's controller overrides and reference."""
        merged = deep_merge(to_mapping(base), self.controller)
        config = from_mapping(Config, merged, source=f"{self.path} (controller)")
        return dataclasses.replace(config, reference=self.reference)


def check_duration(duration_s: float) -> float:
    """``--duration``: a finite number of seconds, at least a scenario's shortest duration."""
    if not (math.isfinite(duration_s) and MIN_DURATION_S <= duration_s <= MAX_DURATION_S):
        raise ConfigError(f"--duration {duration_s:g}: {DURATION_EXPECTED}")
    return duration_s


def resolve_scenario(name_or_path: str) -> Path:
    """A scenario name in configs/scenarios (``gusts``) or a path to a YAML file. A bare name of a
    bundled scenario is that scenario, whatever the current directory holds (an --out directory
    named ``gusts``, say); a file of that name is given as ``./gusts``."""
    path = Path(name_or_path)
    candidate = SCENARIO_DIR / f"{name_or_path}.yaml"
    if "/" not in name_or_path and path.suffix not in (".yaml", ".yml") and candidate.exists():
        return candidate
    if path.suffix in (".yaml", ".yml") or path.exists():
        return path
    known = ", ".join(sorted(p.stem for p in SCENARIO_DIR.glob("*.yaml")))
    raise ConfigError(f"scenario {name_or_path!r}: no such file, and not one of: {known}")


def load_scenario(path: Path) -> Scenario:
    data = load_yaml_mapping(path)
    if not data:
        raise ConfigError(f"{path}: empty scenario file")
    errors = [
        f"{path}: {key}: unknown key (known: {', '.join(_KEYS)}){where_written(data, key, str(path))}"
        for key in data
        if key not in _KEYS
    ]
    if errors:
        raise ConfigError("\n".join(errors))

    def line_of(key: str) -> str:
        return where_written(data, key, str(path))

    def number(key: str, default: float, minimum: float) -> float:
        """A finite number >= ``minimum`` (NaN compares False with everything, so it is named here)."""
        value = data.get(key, default)
        ok = isinstance(value, int | float) and not isinstance(value, bool)
        number = as_float(value) if ok else math.nan
        if not math.isfinite(number) or number < minimum:
            raise ConfigError(
                f"{path}: {key}: expected a finite number >= {minimum:g}, got {value!r}{line_of(key)}"
            )
        return number

    seed = data.get("seed", 0)
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise ConfigError(f"{path}: seed: expected a non-negative integer, got {seed!r}{line_of('seed')}")
    controller = data.get("controller", {}) or {}
    if not isinstance(controller, Mapping):
        raise ConfigError(f"{path}: controller: expected a mapping of config sections{line_of('controller')}")
    reference = from_mapping(ReferenceConfig, data.get("reference", {}) or {}, source=f"{path} (reference)")
    name = data.get("name", path.stem)
    if "name" in data and not (isinstance(name, str) and _NAME.fullmatch(name)):
        raise ConfigError(
            f"{path}: name: expected letters, digits, '_', '-' and '.', not starting with '.' (it names "
            f"the run directories), got {name!r}{line_of('name')}"
        )
    scenario = Scenario(
        path=path,
        name=name,
        description=str(data.get("description", "")),
        duration_s=number("duration_s", 100.0, MIN_DURATION_S),
        seed=seed,
        metrics_from_s=number("metrics_from_s", 0.0, 0.0),
        reference=reference,
        controller=controller,
    )
    # The overrides are validated now, not in the middle of a run; and a run is measured on its step log.
    if not scenario.config(Config()).logging.step_log:
        raise ConfigError(
            f"{path}: controller.logging.step_log: must stay true (a run's metrics come from its step log)"
        )
    return scenario


def write_scenario_copy(source: Path, copy: Path, *, name: str, duration_s: float, **keys: Any) -> Path:
    """Write the scenario file ``source`` to ``copy`` (the SITL reads the copy too) with its ``name``,
    its ``duration_s`` and any other top-level ``keys`` replaced; returns ``copy``. An airframe path,
    which the SITL reads relative to the scenario's file, is written as the SITL's reader makes it
    (absolute), so the copy flies the same airframe wherever it lives."""
    import yaml

    data = load_yaml_mapping(source)
    data.update(name=name, duration_s=float(duration_s), **keys)
    if "airframe" in data:
        data["airframe"] = load_sitl_scenario(source).airframe
    copy.parent.mkdir(parents=True, exist_ok=True)
    copy.write_text(yaml.safe_dump(data, sort_keys=False))
    return copy


def check_sitl_side(path: Path) -> None:
    """The SITL's part of the scenario (airframe, disturbances) is read before any run, so that a bad
    file fails at once rather than after each run's wait for a vehicle that refused it."""
    try:
        load_airframe(load_sitl_scenario(path).airframe)
    except SitlError as err:
        message = str(err)  # the scenario's own errors name it already; the airframe's name theirs
        raise ConfigError(message if message.startswith(f"{path}:") else f"{path}: {message}") from None
