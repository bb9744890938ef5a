"""RC input: ArduPilot's RC_CHANNELS_OVERRIDE semantics (known answers) and RC_CHANNELS over real UDP."""

from __future__ import annotations

from pathlib import Path

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from sitl.params import INT32, REAL32, ParamStore
from sitl.rc import RcInput

from .conftest import Gcs, run_sitl

GCS = 255
KEEP = 0xFFFF


def chans(**set_: int) -> list[int]:
    """chan1..chan18 all 'leave as is' (UINT16_MAX on 1..8, 0 on 9..18) except the given ``cN=value``."""
    values = [KEEP] * 8 + [0] * 10
    for key, v in set_.items():
        values[int(key[1:]) - 1] = v
    return values


def test_radio_defaults_sticks_centred_throttle_low_switches_at_default() -> None:
    params = ParamStore()
    rc = RcInput(params)
    assert rc.channels(0) == [1500, 1500, 1000, 1500] + [1000] * 12
    params.force("SIM_RC_DEF_PWM", 1200)
    assert rc.channels(0)[4:] == [1200] * 12


def test_override_keep_release_and_the_two_channel_ranges() -> None:
    rc = RcInput(ParamStore())
    assert rc.override(0, GCS, chans(c7=2000, c10=1800))
    assert rc.channels(0)[6] == 2000 and rc.channels(0)[9] == 1800
    rc.override(0, GCS, chans())  # UINT16_MAX on 1..8 and 0 on 9..18: nothing changes
    assert rc.channels(0)[6] == 2000 and rc.channels(0)[9] == 1800
    rc.override(0, GCS, chans(c7=0, c10=0))  # 0 releases chan7, but only 'leaves' chan10
    assert rc.channels(0)[6] == 1000 and rc.channels(0)[9] == 1800
    rc.override(0, GCS, chans(c10=0xFFFE))  # UINT16_MAX - 1 releases chan9..18
    assert rc.channels(0)[9] == 1000
    rc.override(0, GCS, chans(c17=1900, c18=1900))  # beyond the 16 channels: ignored
    assert len(rc.channels(0)) == 16


def test_override_only_from_sysid_mygcs() -> None:
    params = ParamStore()
    rc = RcInput(params)
    assert not rc.override(0, 1, chans(c7=2000))
    assert rc.channels(0)[6] == 1000
    params.force("SYSID_MYGCS", 1)
    assert rc.override(0, 1, chans(c7=2000)) and rc.channels(0)[6] == 2000


def test_override_times_out_per_channel_never_at_minus_one_and_off_at_zero() -> None:
    params = ParamStore()
    rc = RcInput(params)
    rc.override(0, GCS, chans(c7=2000))
    rc.override(2_000_000, GCS, chans(c8=1900))
    assert rc.channels(3_000_000)[6:8] == [2000, 1900]  # RC_OVERRIDE_TIME 3 s: both still live
    assert rc.channels(3_000_001)[6:8] == [1000, 1900]  # chan7 lapsed, chan8 was set later
    assert rc.channels(5_000_001)[7] == 1000
    params.force("RC_OVERRIDE_TIME", -1)
    rc.override(0, GCS, chans(c7=2000))
    assert rc.channels(10**10)[6] == 2000
    params.force("RC_OVERRIDE_TIME", 0)
    assert rc.channels(0)[6] == 1000  # 0 disables overrides, also those already set
    assert not rc.override(0, GCS, chans(c7=2000))


def test_rc_channels_stream_override_and_timeout_over_udp(gcs: Gcs, tmp_path: Path) -> None:
    with run_sitl(gcs.port, tmp_path / "p", "--speedup", "4"):
        first = gcs.wait_type("RC_CHANNELS", 5.0)  # SR_RC_CHAN_HZ 4 Hz by default
        assert first.chancount == 16 and first.rssi == 254
        radio = (first.chan1_raw, first.chan3_raw, first.chan7_raw, first.chan17_raw)
        assert radio == (1500, 1000, 1000, KEEP)
        ack = gcs.command(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, mavlink.MAVLINK_MSG_ID_RC_CHANNELS, 20_000)
        assert ack.result == mavlink.MAV_RESULT_ACCEPTED
        gcs.send(gcs.mav.param_set_encode(1, 1, b"RC_OVERRIDE_TIME", 0.5, REAL32))
        gcs.wait_type("PARAM_VALUE", pred=lambda m: m.param_id == "RC_OVERRIDE_TIME")
        gcs.send(gcs.mav.rc_channels_override_encode(1, 1, *chans(c7=2000)))
        m = gcs.wait_type("RC_CHANNELS", 5.0, lambda m: m.chan7_raw == 2000)
        t_set = m.time_boot_ms
        back = gcs.wait_type("RC_CHANNELS", 5.0, lambda m: m.chan7_raw == 1000)
        assert 500 <= back.time_boot_ms - t_set <= 600, "the override lapsed after RC_OVERRIDE_TIME"
        # Another system's override is ignored.
        other = Gcs(sysid=42)
        try:
            other.peer = gcs.peer
            other.send(other.mav.rc_channels_override_encode(1, 1, *chans(c7=2000)))
        finally:
            other.close()
        gcs.send(gcs.mav.param_set_encode(1, 1, b"SIM_RC_DEF_PWM", 1300, INT32))
        m = gcs.wait_type("RC_CHANNELS", 5.0, lambda m: m.chan5_raw == 1300)
        assert m.chan7_raw == 1300, "the other system's override did not take"
        with pytest.raises(AssertionError):
            gcs.wait_type("RC_CHANNELS", 0.5, lambda m: m.chan7_raw == 2000)
