"""argparse types shared by the command lines: numbers that must be positive, or not negative (and finite),
and file paths that are not empty."""

from __future__ import annotations

import argparse
import math
from pathlib import Path

__all__ = ["file_path", "non_negative_float", "non_negative_int", "positive_float", "positive_int"]


def positive_int(text: str) -> int:
    """An argparse type: an integer > 0 (counts: seeds, jobs, steps, evaluations)."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {text!r}") from None
    if value <= 0:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {value}")
    return value


def non_negative_int(text: str) -> int:
    """An argparse type: an integer >= 0 (seeds)."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer >= 0, got {text!r}") from None
    if value < 0:
        raise argparse.ArgumentTypeError(f"expected an integer >= 0, got {value}")
    return value


def positive_float(text: str) -> float:
    """An argparse type: a finite number > 0 (durations, rates, factors: with 0 or less a run ends at
    once or a loop never advances, with NaN or inf it never ends)."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a positive number, got {text!r}") from None
    if not (math.isfinite(value) and value > 0.0):
        raise argparse.ArgumentTypeError(f"expected a positive finite number, got {text!r}")
    return value


def non_negative_float(text: str) -> float:
    """An argparse type: a finite number >= 0 (an offset in time from a start)."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number >= 0, got {text!r}") from None
    if not (math.isfinite(value) and value >= 0.0):
        raise argparse.ArgumentTypeError(f"expected a finite number >= 0, got {text!r}")
    return value


def file_path(text: str) -> Path:
    """An argparse type: the path of a file; an empty one (``--state ""``, an unset shell variable) is
    refused, where ``Path("")`` would be the current directory."""
    if not text:
        raise argparse.ArgumentTypeError("expected a file path, got an empty string")
    return Path(text)
