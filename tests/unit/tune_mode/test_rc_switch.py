"""The pilot's RC abort switch: RC_CHANNELS readings against the configured channel and threshold."""

from __future__ import annotations

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from a2cpid_mav.config.model import TuneConfig
from a2cpid_mav.tune_mode.safety import rc_switch_abort


def _rc(chancount: int, **set_: int) -> object:
    chans = [1500] * 18
    for key, v in set_.items():
        chans[int(key[1:]) - 1] = v
    return mavlink2.MAVLink_rc_channels_message(1000, chancount, *chans, 254)


def test_the_switch_aborts_only_above_its_threshold_on_its_own_channel() -> None:
    assert TuneConfig().abort_rc_channel == 0, "off by default"
    assert rc_switch_abort(_rc(16, c7=2000), 0, 1800.0) is None  # type: ignore[arg-type]
    reason = rc_switch_abort(_rc(16, c7=2000), 7, 1800.0)  # type: ignore[arg-type]
    assert reason is not None and "channel 7 at 2000" in reason
    assert rc_switch_abort(_rc(16, c7=1800), 7, 1800.0) is None  # type: ignore[arg-type]
    assert rc_switch_abort(_rc(16, c8=2000), 7, 1800.0) is None  # type: ignore[arg-type]


def test_unreported_or_unused_channels_are_no_reading() -> None:
    assert rc_switch_abort(_rc(6, c7=2000), 7, 1800.0) is None  # type: ignore[arg-type]
    assert rc_switch_abort(_rc(16, c7=0xFFFF), 7, 1800.0) is None  # type: ignore[arg-type]
    assert rc_switch_abort(_rc(16, c7=0), 7, 1800.0) is None  # type: ignore[arg-type]
    hb = mavlink2.MAVLink_heartbeat_message(2, 3, 0, 0, 4, 3)
    assert rc_switch_abort(hb, 7, 1800.0) is None  # type: ignore[arg-type]
