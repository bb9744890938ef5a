"""Configuration: one tree of frozen dataclasses loaded and validated from YAML."""

from __future__ import annotations

from pathlib import Path

from a2cpid_mav.config.model import (
    AXIS_NAMES,
    AxesConfig,
    AxisConfig,
    Config,
    ControlConfig,
    LearnerConfig,
    PidGains,
)
from a2cpid_mav.config.schema import FieldDoc, from_mapping, iter_field_docs, load_yaml_mapping, to_mapping

__all__ = [
    "AXIS_NAMES",
    "AxesConfig",
    "AxisConfig",
    "Config",
    "ControlConfig",
    "FieldDoc",
    "LearnerConfig",
    "PidGains",
    "field_docs",
    "load_config",
    "to_mapping",
]


def load_config(path: Path | None = None) -> Config:
    """Load ``path`` (keys not given keep their defaults); ``None`` gives the defaults."""
    if path is None:
        return Config()
    return from_mapping(Config, load_yaml_mapping(path), source=str(path))


def field_docs() -> list[FieldDoc]:
    """Every configuration key with unit, documentation, default and bounds."""
    return list(iter_field_docs(Config()))
