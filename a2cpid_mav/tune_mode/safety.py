"""The abort conditions of tune mode, each a small pure check that returns a reason or None.

* oscillation: the low-passed magnitude of the rate-error slew |d(desired - achieved)/dt| of any axis
  above ``max_error_slew_rad_s2`` (the spirit of QuikTune's SMAX: an oscillating loop makes the error
  swing fast and keep swinging, a step makes it jump once and decay);
* attitude error: roll or pitch further than ``max_attitude_error_rad`` from ATTITUDE_TARGET;
* a non-finite learner state or gain proposal;
* the pilot: a mode change or a disarm after tuning started, MAV_CMD_DO_AUTOTUNE_ENABLE (212) with
  param1 0 addressed to us, or the abort switch: RC_CHANNELS channel ``abort_rc_channel`` above
  ``abort_rc_pwm_us`` (a channel the vehicle does not report, or reports as 0 / UINT16_MAX = unused,
  is no reading).
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from a2cpid_mav.config.model import TuneConfig
from a2cpid_mav.daemon.vehicle_setup import mode_name
from a2cpid_mav.mavlink.codec import MavMessage
from a2cpid_mav.mavlink.telemetry import Heartbeat

__all__ = ["OscillationMonitor", "attitude_error", "is_autotune_off", "pilot_abort", "rc_switch_abort"]

_RC_UNUSED = (0, 0xFFFF)


class OscillationMonitor:
    """Low-passed |d(rate error)/dt| per axis (3,) [rad/s^2] against a limit."""

    def __init__(self, tune: TuneConfig) -> None:
        self.limit = tune.max_error_slew_rad_s2
        self.tau_s = tune.slew_filter_s
        self.slew = np.zeros(3)
        self._previous: NDArray[np.float64] | None = None

    def reset(self) -> None:
        self.slew[:] = 0.0
        self._previous = None

    def update(self, errors_rad_s: NDArray[np.float64], dt_s: float) -> str | None:
        """Feed this period's rate errors (3,) [rad/s]; a reason when the slew is over the limit."""
        errors = np.asarray(errors_rad_s, dtype=np.float64)
        if self._previous is not None and dt_s > 0:
            raw = np.abs(errors - self._previous) / dt_s
            keep = self.tau_s / (self.tau_s + dt_s)
            self.slew = keep * self.slew + (1.0 - keep) * raw
        self._previous = errors
        worst = int(np.argmax(self.slew))
        if self.slew[worst] > self.limit:
            axis = ("roll", "pitch", "yaw")[worst]
            return (
                f"oscillation on {axis}: rate-error slew {self.slew[worst]:.1f} rad/s^2 over {self.limit:g}"
            )
        return None


def attitude_error(
    roll_rad: float, pitch_rad: float, target_roll_rad: float, target_pitch_rad: float, limit_rad: float
) -> str | None:
    """A reason when roll or pitch is further than ``limit_rad`` from its target."""
    error = max(abs(target_roll_rad - roll_rad), abs(target_pitch_rad - pitch_rad))
    if not math.isfinite(error) or error > limit_rad:
        return f"attitude error {math.degrees(error):.0f} deg over {math.degrees(limit_rad):.0f} deg"
    return None


def pilot_abort(started: Heartbeat, now: Heartbeat) -> str | None:
    """A reason when the pilot changed the mode or disarmed since tuning started in ``started``."""
    if not now.armed:
        return "pilot disarmed"
    if now.custom_mode != started.custom_mode:
        return f"pilot changed mode ({mode_name(started.custom_mode)} -> {mode_name(now.custom_mode)})"
    return None


def is_autotune_off(msg: MavMessage, sysid: int, compid: int) -> bool:
    """COMMAND_LONG / COMMAND_INT DO_AUTOTUNE_ENABLE (212) with param1 0 addressed to ``sysid/compid``."""
    if msg.get_msgId() not in (mavlink2.MAVLINK_MSG_ID_COMMAND_LONG, mavlink2.MAVLINK_MSG_ID_COMMAND_INT):
        return False
    if int(msg.command) != mavlink2.MAV_CMD_DO_AUTOTUNE_ENABLE or float(msg.param1) != 0.0:
        return False
    return int(msg.target_system) in (0, sysid) and int(msg.target_component) in (0, compid)


def rc_switch_abort(msg: MavMessage, channel: int, threshold_us: float) -> str | None:
    """A reason when RC_CHANNELS ``msg`` shows ``channel`` (1..18; 0 = off) over ``threshold_us``."""
    if channel <= 0 or msg.get_msgId() != mavlink2.MAVLINK_MSG_ID_RC_CHANNELS:
        return None
    if channel > int(msg.chancount):
        return None
    value = int(getattr(msg, f"chan{channel}_raw"))
    if value in _RC_UNUSED or value <= threshold_us:
        return None
    return f"RC switch: channel {channel} at {value} us (over {threshold_us:g})"
