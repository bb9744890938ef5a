from __future__ import annotations

import math

from hypothesis import given, settings
from hypothesis import strategies as st
from mav_peers import wire
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from a2cpid_mav.mavlink.codec import Codec
from a2cpid_mav.mavlink.telemetry import (
    Attitude,
    Heartbeat,
    LocalPositionNed,
    RejectReason,
    TelemetryGate,
    from_mavlink,
    is_autopilot_heartbeat,
)


def _att(t_ms: int, roll: float = 0.1, rate: float = 0.2, src: tuple[int, int] = (1, 1)) -> object:
    return wire(mavlink2.MAVLink_attitude_message(t_ms, roll, -0.1, 1.0, rate, 0.0, -0.3), src)


def _pos(t_ms: int, z: float = -2.0) -> object:
    return wire(mavlink2.MAVLink_local_position_ned_message(t_ms, 1.0, 2.0, z, 0.1, 0.2, -0.3))


def test_conversion_to_typed_samples() -> None:
    att = from_mavlink(_att(100))
    assert isinstance(att, Attitude)
    assert att.time_boot_ms == 100
    assert math.isclose(att.roll_rad, 0.1, rel_tol=1e-6)
    assert math.isclose(att.yawspeed_rad_s, -0.3, rel_tol=1e-6)
    pos = from_mavlink(_pos(5))
    assert isinstance(pos, LocalPositionNed)
    assert math.isclose(pos.z_m, -2.0) and math.isclose(pos.vz_m_s, -0.3, rel_tol=1e-6)
    hb = from_mavlink(wire(mavlink2.MAVLink_heartbeat_message(2, 3, 129, 4, 4, 3)))
    assert hb == Heartbeat(1, 1, 2, 3, 129, 4, 4, True)
    assert from_mavlink(wire(mavlink2.MAVLink_statustext_message(6, b"x", 0, 0))) is None


def test_autopilot_heartbeat_excludes_gcs_and_onboard_computers() -> None:
    base = Heartbeat(1, 1, 2, 3, 0, 0, 3, False)
    assert is_autopilot_heartbeat(base)
    assert not is_autopilot_heartbeat(Heartbeat(255, 190, 6, 8, 0, 0, 3, False))  # GCS
    assert not is_autopilot_heartbeat(Heartbeat(1, 191, 18, 8, 0, 0, 4, False))  # companion
    assert not is_autopilot_heartbeat(Heartbeat(1, 1, 2, 8, 0, 0, 3, False))  # autopilot INVALID


def test_gate_accepts_only_newer_samples_per_stream() -> None:
    gate = TelemetryGate(1, 1)
    assert gate.offer(_att(100)) is not None
    assert gate.offer(_att(100)) is None  # duplicate
    assert gate.offer(_att(90)) is None  # reordered
    assert gate.offer(_pos(50)) is not None  # other stream has its own clock
    assert gate.offer(_att(110)) is not None
    assert gate.rejects == {RejectReason.OUT_OF_ORDER: 2}
    assert gate.accepted == 3


def test_gate_rejects_non_finite_absurd_and_foreign_samples() -> None:
    gate = TelemetryGate(1, 1)
    assert gate.offer(_att(1, roll=float("nan"))) is None
    assert gate.offer(_att(2, rate=float("inf"))) is None
    assert gate.offer(_att(3, roll=4.0)) is None
    assert gate.offer(_att(4, rate=60.0)) is None
    assert gate.offer(_pos(5, z=-2e5)) is None
    assert gate.offer(_att(6, src=(2, 1))) is None
    assert gate.offer(_att(7, src=(1, 2))) is None
    assert gate.rejects == {
        RejectReason.NON_FINITE: 2,
        RejectReason.ABSURD: 3,
        RejectReason.WRONG_SOURCE: 2,
    }
    # A rejected sample does not advance the stream clock.
    assert gate.offer(_att(3)) is not None
    # A ground station's heartbeat is not the vehicle's, and not telemetry refused either.
    gcs = mavlink2.MAVLink(None, srcSystem=255, srcComponent=190)
    (heartbeat,) = Codec(1, 191).decode(mavlink2.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3).pack(gcs))
    assert gate.offer(heartbeat) is None and gate.rejects[RejectReason.WRONG_SOURCE] == 2


def test_gate_component_zero_accepts_any_component_and_heartbeats_pass() -> None:
    gate = TelemetryGate(1, 0)
    assert gate.offer(_att(1, src=(1, 7))) is not None
    hb = gate.offer(wire(mavlink2.MAVLink_heartbeat_message(2, 3, 1, 0, 3, 3)))
    assert isinstance(hb, Heartbeat) and not hb.armed


def test_gate_reset_accepts_a_new_boot() -> None:
    gate = TelemetryGate(1, 1)
    assert gate.offer(_att(60_000)) is not None
    assert gate.offer(_att(100)) is None
    gate.reset()
    assert gate.offer(_att(100)) is not None


@settings(max_examples=200, deadline=None)
@given(
    st.floats(width=32, allow_nan=True, allow_infinity=True),
    st.floats(width=32, allow_nan=True, allow_infinity=True),
)
def test_gate_passes_exactly_the_finite_plausible_samples(roll: float, rate: float) -> None:
    gate = TelemetryGate(1, 1)
    out = gate.offer(_att(1, roll=roll, rate=rate))
    ok = math.isfinite(roll) and math.isfinite(rate) and abs(roll) <= math.pi + 1e-3 and abs(rate) <= 50.0
    assert (out is not None) == ok
    if out is not None:
        assert isinstance(out, Attitude)
        assert all(math.isfinite(v) for v in (out.roll_rad, out.rollspeed_rad_s))
