"""Typed errors of the SITL; the CLI turns each into one line and exit code 2."""

from __future__ import annotations

__all__ = ["ConfigError", "ParamFileError", "SitlError"]


class SitlError(Exception):
    """Base of every error the SITL raises on purpose."""


class ConfigError(SitlError, ValueError):
    """An airframe or scenario file is missing, malformed, or has an unknown / out-of-range key."""


class ParamFileError(SitlError, ValueError):
    """The persisted parameter file cannot be read back."""
