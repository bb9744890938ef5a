"""The autopilot's rate loop as PID_TUNING reports it (ArduPilot semantics), converted once at the edge.

PID_TUNING (194): ``axis`` 1 roll, 2 pitch, 3 yaw; ``desired`` and ``achieved`` body rates in deg/s;
``FF``, ``P``, ``I``, ``D`` the rate controller's terms in normalised torque (-1..1), so the rate loop's
output is u = FF + P + I + D. Which axes are sent is GCS_PID_MASK (1 roll, 2 pitch, 4 yaw).
"""

from __future__ import annotations

import math
from typing import NamedTuple

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from a2cpid_mav.mavlink.codec import MavMessage

__all__ = [
    "RATE_AXES",
    "RateFrame",
    "RateSample",
    "gain_param",
    "gain_params",
    "rate_sample",
]

RATE_AXES = ("roll", "pitch", "yaw")
_PARAM_AXES = ("RLL", "PIT", "YAW")
_TERMS = ("P", "I", "D")


def gain_param(axis: int, term: int) -> str:
    """``ATC_RAT_{RLL,PIT,YAW}_{P,I,D}`` of axis 0..2 and term 0..2 (P, I, D)."""
    return f"ATC_RAT_{_PARAM_AXES[axis]}_{_TERMS[term]}"


def gain_params() -> tuple[str, ...]:
    """The nine rate-gain parameter names, axis-major (roll P, I, D, pitch P, ...)."""
    return tuple(gain_param(a, t) for a in range(3) for t in range(3))


class RateSample(NamedTuple):
    """One axis of one PID_TUNING: axis 0..2, rates in rad/s (FRD), the loop output in normalised torque."""

    axis: int
    desired_rad_s: float
    achieved_rad_s: float
    output: float

    @property
    def error_rad_s(self) -> float:
        return self.desired_rad_s - self.achieved_rad_s


def rate_sample(msg: MavMessage) -> RateSample | None:
    """The :class:`RateSample` of a PID_TUNING message, None for anything else or a non-finite one."""
    if msg.get_msgId() != mavlink2.MAVLINK_MSG_ID_PID_TUNING:
        return None
    axis = int(msg.axis) - 1
    if not 0 <= axis < 3:
        return None
    values = (
        float(msg.desired),
        float(msg.achieved),
        float(msg.FF),
        float(msg.P),
        float(msg.I),
        float(msg.D),
    )
    if not all(math.isfinite(v) for v in values):
        return None
    desired, achieved, ff, p, i, d = values
    return RateSample(axis, math.radians(desired), math.radians(achieved), ff + p + i + d)


class RateFrame:
    """The newest sample of each axis since the last :meth:`take`; complete once every wanted axis came."""

    def __init__(self, mask: int = 7) -> None:
        self.mask = mask
        self._samples: list[RateSample | None] = [None, None, None]

    def offer(self, sample: RateSample) -> None:
        self._samples[sample.axis] = sample

    @property
    def complete(self) -> bool:
        return all(s is not None for k, s in enumerate(self._samples) if self.mask & (1 << k))

    def take(self) -> tuple[RateSample, RateSample, RateSample]:
        """The three samples (an axis not in the mask is an all-zero sample) and start a new frame."""
        out = tuple(s if s is not None else RateSample(k, 0.0, 0.0, 0.0) for k, s in enumerate(self._samples))
        self._samples = [None, None, None]
        return (out[0], out[1], out[2])
