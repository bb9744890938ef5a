"""The vehicle's RC input: a radio with sticks centred and switches at rest, and ArduPilot's overrides.

No I/O: the endpoint hands in RC_CHANNELS_OVERRIDE fields and reads the channels back for RC_CHANNELS.
Semantics of RC_CHANNELS_OVERRIDE (70) as ArduPilot (GCS_MAVLINK::handle_rc_channels_override):

* only from the ground station of system SYSID_MYGCS (default 255); others are ignored;
* chan1..chan8: UINT16_MAX = leave the channel as it is, 0 = release it back to the radio, any other
  value overrides it;
* chan9..chan16: 0 and UINT16_MAX = leave it, UINT16_MAX - 1 = release it, any other value overrides
  (the vehicle has 16 channels, as ArduPilot; chan17 and chan18 are ignored);
* an override lapses RC_OVERRIDE_TIME seconds (default 3) after it was last set; -1 never, 0 disables
  overrides altogether. Each channel keeps its own time stamp.

The radio (what a channel shows without an override): roll, pitch and yaw sticks (1, 2, 4) at 1500,
throttle (3) at 1000, every other channel at SIM_RC_DEF_PWM. RC_CHANNELS reports these 16 channels
(chancount 16; chan17_raw and chan18_raw UINT16_MAX = unused) with rssi SIM_RC_RSSI.
"""

from __future__ import annotations

from collections.abc import Sequence

from .params import ParamStore

__all__ = ["CHANNELS", "RcInput"]

CHANNELS = 16  # ArduPilot's NUM_RC_CHANNELS: chan17 and chan18 of an override are ignored
_IGNORE = 0xFFFF
_RELEASE_HIGH = 0xFFFE  # chan9..18 only
_STICK_CENTRE_US = 1500
_THROTTLE_LOW_US = 1000


class RcInput:
    """Radio values and per-channel overrides; times are the vehicle's [us]."""

    def __init__(self, params: ParamStore) -> None:
        self.params = params
        self._override: list[int] = [0] * CHANNELS  # 0 = none
        self._set_us: list[int] = [0] * CHANNELS

    def radio(self, index: int) -> int:
        """What channel ``index`` (0-based) shows without an override [us]."""
        if index in (0, 1, 3):
            return _STICK_CENTRE_US
        if index == 2:
            return _THROTTLE_LOW_US
        return int(self.params["SIM_RC_DEF_PWM"])

    def override(self, t_us: int, sender_sysid: int, values: Sequence[int]) -> bool:
        """Apply one RC_CHANNELS_OVERRIDE's chan1..chan18 (beyond 16 ignored); False if ignored."""
        if sender_sysid != int(self.params["SYSID_MYGCS"]) or self.params["RC_OVERRIDE_TIME"] == 0.0:
            return False
        for i, raw in enumerate(list(values)[:CHANNELS]):
            v = int(raw)
            if i < 8:
                if v == _IGNORE:
                    continue
                value = v  # 0 releases
            else:
                if v in (0, _IGNORE):
                    continue
                value = 0 if v == _RELEASE_HIGH else v
            self._override[i] = value
            self._set_us[i] = t_us
        return True

    def overridden(self, index: int, t_us: int) -> bool:
        """True while channel ``index`` holds a live override."""
        if self._override[index] == 0:
            return False
        timeout_s = self.params["RC_OVERRIDE_TIME"]
        if timeout_s == 0.0:
            return False
        if timeout_s > 0.0 and t_us - self._set_us[index] > timeout_s * 1e6:
            self._override[index] = 0  # lapsed
            return False
        return True

    def channels(self, t_us: int) -> list[int]:
        """The 16 channel values [us] at vehicle time ``t_us``: the live override, else the radio."""
        return [self._override[i] if self.overridden(i, t_us) else self.radio(i) for i in range(CHANNELS)]
