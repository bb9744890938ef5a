from __future__ import annotations

import math

import pytest
from mav_peers import COMPANION, wire

from a2cpid_mav.errors import ProtocolError
from a2cpid_mav.mavlink import messages as m


def test_companion_heartbeat() -> None:
    hb = wire(m.companion_heartbeat(), COMPANION)
    assert (hb.type, hb.autopilot, hb.base_mode, hb.system_status) == (18, 8, 0, 4)
    assert hb.get_srcComponent() == m.COMPANION_COMPONENT_ID == 191


def test_set_attitude_target_body_rates() -> None:
    msg = wire(m.set_attitude_target_rates(2**32 + 5, 1, 1, 0.1, -0.2, 0.3, 1.7), COMPANION)
    assert msg.type_mask == 128 and not msg.type_mask & 64
    assert list(msg.q) == [1.0, 0.0, 0.0, 0.0]
    assert math.isclose(sum(q * q for q in msg.q), 1.0)
    assert [round(v, 6) for v in (msg.body_roll_rate, msg.body_pitch_rate, msg.body_yaw_rate)] == [
        0.1,
        -0.2,
        0.3,
    ]
    assert msg.thrust == 1.0  # clipped
    assert msg.time_boot_ms == 5  # wrapped to uint32
    assert wire(m.set_attitude_target_rates(0, 1, 1, 0, 0, 0, -0.5)).thrust == 0.0


@pytest.mark.parametrize("bad", [float("nan"), float("inf"), -float("inf")])
def test_non_finite_commands_are_refused(bad: float) -> None:
    with pytest.raises(ProtocolError):
        m.set_attitude_target_rates(0, 1, 1, bad, 0, 0, 0.5)
    with pytest.raises(ProtocolError):
        m.set_actuator_control_target(0, 1, 1, 0, 0, 0, bad)
    with pytest.raises(ProtocolError):
        m.set_message_interval(1, 1, 30, bad)


def test_actuator_control_target_group_0_clipped() -> None:
    msg = wire(m.set_actuator_control_target(123, 1, 1, 2.0, -3.0, 0.25, 1.5), COMPANION)
    assert msg.group_mlx == 0 and msg.time_usec == 123
    assert list(msg.controls) == [1.0, -1.0, 0.25, 1.0, 0.0, 0.0, 0.0, 0.0]


def test_commands() -> None:
    mode = wire(m.do_set_mode(1, 1, 20))
    assert (mode.command, mode.param1, mode.param2) == (176, 1.0, 20.0)
    arm = wire(m.arm_disarm(1, 1, True, force=True))
    assert (arm.command, arm.param1, arm.param2) == (400, 1.0, 2989.0)  # ArduPilot's forced arm
    disarm = wire(m.arm_disarm(1, 1, False))
    assert (disarm.param1, disarm.param2) == (0.0, 0.0)
    forced = wire(m.arm_disarm(1, 1, False, force=True))
    assert (forced.param1, forced.param2) == (0.0, 21196.0)  # ... and forced disarm
    interval = wire(m.set_message_interval(1, 1, 30, 10_000))
    assert (interval.command, interval.param1, interval.param2) == (511, 30.0, 10_000.0)
    with pytest.raises(ProtocolError):
        m.command_long(1, 1, 400, *range(8))


def test_statustext_short_long_and_truncated() -> None:
    (one,) = m.statustext(4, "link lost")
    assert (wire(one).text, one.id) == ("link lost", 0)
    long_text = "x" * 120
    chunks = [wire(c) for c in m.statustext(6, long_text, chunk_id=9)]
    assert [c.chunk_seq for c in chunks] == [0, 1, 2]
    assert {c.id for c in chunks} == {9}
    assert "".join(c.text for c in chunks) == long_text
    exact = m.statustext(6, "y" * 100)
    assert [len(wire(c).text) for c in exact] == [50, 50, 0]  # empty terminator chunk
    capped = [wire(c).text for c in m.statustext(6, "z" * 500)]
    assert len(capped) == m.STATUSTEXT_MAX_CHUNKS and "".join(capped).endswith("...")
    assert len("".join(capped)) == 199
    assert wire(m.statustext(6, "température")[0]).text == "temp?rature"
    with pytest.raises(ProtocolError):
        m.statustext(9, "bad severity")
