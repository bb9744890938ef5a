"""Bounded gain writes: which ATC_RAT_* values to send now, in which steps, within which band; pure.

Each gain stays within [original (1 - min(band, max_decrease)), original (1 + band)] and the
parameter's own range (rate P 0.01..2 as AutoTune, I 0..2, D 0..0.2); it moves by at most
``max_step_pct`` of its original per write and is written only when it moved more than
``deadband_pct``; write rounds come at most ``write_rate_hz`` times per second of vehicle time.
A gain whose original is 0 is never moved. The writer also knows what the vehicle should hold, so a
PARAM_VALUE of a gain that is neither that nor the set in flight tells that someone else changed it.
"""

from __future__ import annotations

import math
from collections.abc import Mapping

import numpy as np
from numpy.typing import NDArray

from a2cpid_mav.config.model import TuneConfig
from a2cpid_mav.mavlink.params import values_match
from a2cpid_mav.tune_mode.rate_model import gain_param

__all__ = ["PARAM_RANGES", "GainWriter"]

#: (min, max) per term P, I, D: ArduPilot AutoTune's rate P 0.01..2.0, D <= 0.2; I the param range.
PARAM_RANGES = ((0.01, 2.0), (0.0, 2.0), (0.0, 0.2))


class GainWriter:
    """Plans the PARAM_SETs of the tuned axes from the tuner's proposals.

    Parameters
    ----------
    originals:
        The vehicle's values before tuning, by parameter name (all nine ATC_RAT_*_{P,I,D}).
    tune:
        Band, step, dead band and write rate.
    """

    def __init__(self, originals: Mapping[str, float], tune: TuneConfig) -> None:
        self.originals = dict(originals)
        self.current = dict(originals)  # what the vehicle holds (confirmed by echo)
        self.in_flight: tuple[str, float] | None = None  # the set sent and not confirmed yet
        self.period_s = 1.0 / tune.write_rate_hz
        self.step_fraction = tune.max_step_pct / 100.0
        self.deadband_fraction = tune.deadband_pct / 100.0
        self._next_s: float | None = None
        self.bounds: dict[str, tuple[float, float]] = {}
        for axis in range(3):
            tuned = bool(tune.axes_mask & (1 << axis))
            band = (tune.yaw_domain_pct if axis == 2 else tune.domain_pct) / 100.0 if tuned else 0.0
            for term in range(3):
                name = gain_param(axis, term)
                orig = self.originals[name]
                lo, hi = PARAM_RANGES[term]
                down = min(band, tune.max_decrease_pct / 100.0)
                low, high = max(orig * (1.0 - down), lo), min(orig * (1.0 + band), hi)
                # An original outside the param's range or a zero original: that gain is left alone.
                self.bounds[name] = (low, high) if band > 0 and orig > 0 and low <= high else (orig, orig)

    def due(self, now_s: float) -> bool:
        """True when a write round may start at vehicle time ``now_s`` [s]."""
        return self._next_s is None or now_s >= self._next_s

    def plan(self, gains: NDArray[np.float64], now_s: float) -> list[tuple[str, float]]:
        """The (name, value) sets of this round for proposals ``gains`` (3, 3); empty if none needed."""
        self._next_s = now_s + self.period_s
        out = []
        for axis in range(3):
            for term in range(3):
                name = gain_param(axis, term)
                low, high = self.bounds[name]
                if low == high:
                    continue
                orig, cur = self.originals[name], self.current[name]
                target = float(gains[axis, term])
                if not math.isfinite(target):
                    continue
                target = self._within_band(name, target)
                step = self.step_fraction * orig
                new = min(max(target, cur - step), cur + step)
                if abs(new - cur) > self.deadband_fraction * orig:
                    out.append((name, new))
        return out

    def clamp(self, gains: NDArray[np.float64]) -> NDArray[np.float64]:
        """Proposals (3, 3) within each gain's band (a non-finite proposal is left as it is)."""
        out = np.array(gains, dtype=np.float64)
        for axis in range(3):
            for term in range(3):
                if math.isfinite(out[axis, term]):
                    out[axis, term] = self._within_band(gain_param(axis, term), out[axis, term])
        return out

    def _within_band(self, name: str, value: float) -> float:
        low, high = self.bounds[name]
        return min(max(float(value), low), high)

    def at_originals(self) -> NDArray[np.bool_]:
        """Per axis (3,): every gain of the axis is at its original on the vehicle."""
        return np.array(
            [
                all(self.current[gain_param(a, t)] == self.originals[gain_param(a, t)] for t in range(3))
                for a in range(3)
            ]
        )

    def sending(self, name: str, value: float) -> None:
        """Record a set about to be sent: its echo is expected until :meth:`confirmed`."""
        self.in_flight = (name, value)

    def confirmed(self, name: str, value: float) -> None:
        """Record a set the vehicle confirmed by its echo."""
        self.current[name] = value
        self.in_flight = None

    def foreign_change(self, name: str, value: float) -> str | None:
        """Why a PARAM_VALUE ``name`` = ``value`` from the vehicle shows the gain changed by someone
        else, or None: not one of the nine gains, what the writer last set or confirmed (within float32
        rounding), or the echo of the set in flight (a refused set echoes the old value, which matches)."""
        expected = self.current.get(name)
        if expected is None or values_match(expected, value):
            return None
        pending = self.in_flight
        if pending is not None and pending[0] == name and values_match(pending[1], value):
            return None
        return (
            f"{name} changed by someone else: the tuner expected {expected:.6g}, the vehicle reports "
            f"{value:.6g}"
        )
