"""The shared intake: gate, link monitor and loss tracker fed from one place, with real pymavlink messages."""

from __future__ import annotations

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from a2cpid_mav.mavlink.intake import TelemetryIntake
from a2cpid_mav.mavlink.link import LinkEventKind, LinkMonitor, LinkQuality
from a2cpid_mav.mavlink.telemetry import Attitude, Heartbeat

_VEHICLE = mavlink2.MAVLink(None, srcSystem=1, srcComponent=1)
_GIMBAL = mavlink2.MAVLink(None, srcSystem=1, srcComponent=154)


def _decoded(mav: mavlink2.MAVLink, msg: mavlink2.MAVLink_message) -> mavlink2.MAVLink_message:
    frame = msg.pack(mav)
    mav.seq = (mav.seq + 1) % 256
    decoded = mavlink2.MAVLink(None).parse_char(frame)
    assert decoded is not None
    return decoded


def _heartbeat(mav: mavlink2.MAVLink) -> mavlink2.MAVLink_message:
    return _decoded(mav, mav.heartbeat_encode(2, 3, 128 | 1, 20, 4))


def _attitude(time_boot_ms: int) -> mavlink2.MAVLink_message:
    return _decoded(_VEHICLE, _VEHICLE.attitude_encode(time_boot_ms, 0.1, 0.0, 0.0, 0.0, 0.0, 0.0))


def _intake() -> TelemetryIntake:
    return TelemetryIntake(LinkMonitor(3.5, 0.5), LinkQuality(0.2))


def test_nothing_passes_before_the_vehicle_is_known() -> None:
    intake = _intake()
    assert intake.offer(_attitude(100), 1.0) is None
    assert intake.monitor.telemetry_age_s(1.0) == float("inf")


def test_vehicle_telemetry_passes_and_feeds_the_monitor() -> None:
    intake = _intake()
    hb = _heartbeat(_VEHICLE)
    intake.start(Heartbeat(1, 1, 2, 3, 129, 20, 4, True), 0.0)
    assert isinstance(intake.offer(hb, 1.0), Heartbeat)
    assert intake.monitor.heartbeat_age_s(1.5) == 0.5
    sample = intake.offer(_attitude(100), 2.0)
    assert isinstance(sample, Attitude) and abs(sample.roll_rad - 0.1) < 1e-7  # float32 on the wire
    assert intake.monitor.telemetry_age_s(2.0) == 0.0
    assert intake.offer(_attitude(100), 2.1) is None  # the same sample again: out of order
    assert abs(intake.monitor.telemetry_age_s(2.1) - 0.1) < 1e-9  # it does not keep the link up
    assert intake.quality is not None and intake.quality.tracker.received == 3


def test_another_components_heartbeat_is_not_the_vehicles() -> None:
    intake = _intake()
    intake.start(Heartbeat(1, 1, 2, 3, 129, 20, 4, True), 0.0)
    assert intake.offer(_heartbeat(_GIMBAL), 5.0) is None
    assert intake.monitor.heartbeat_age_s(5.0) == 5.0


def test_restart_forgets_the_stream_order() -> None:
    intake = _intake()
    intake.start(Heartbeat(1, 1, 2, 3, 129, 20, 4, True), 0.0)
    assert intake.offer(_attitude(90_000), 1.0) is not None
    assert intake.offer(_attitude(100), 1.1) is None  # older than the last sample
    intake.restart()
    assert isinstance(intake.offer(_attitude(200), 1.2), Attitude)


def test_a_vehicle_sending_only_refused_samples_is_a_lost_link() -> None:
    intake = _intake()
    intake.start(Heartbeat(1, 1, 2, 3, 129, 20, 4, True), 0.0)
    assert intake.offer(_attitude(1000), 0.1) is not None
    intake.monitor.update(0.1)
    nan = _decoded(_VEHICLE, _VEHICLE.attitude_encode(1010, float("nan"), 0.0, 0.0, 0.0, 0.0, 0.0))
    now = 0.1
    for _ in range(7):
        now += 0.1
        intake.offer(_heartbeat(_VEHICLE), now)
        assert intake.offer(nan, now) is None
    events = intake.monitor.update(now)
    assert [e.kind for e in events] == [LinkEventKind.LOST]
    assert "no usable telemetry for 0.70 s" in events[0].detail


def test_refused_samples_still_show_a_restart() -> None:
    intake = _intake()
    intake.start(Heartbeat(1, 1, 2, 3, 129, 20, 4, True), 0.0)
    assert intake.offer(_attitude(90_000), 1.0) is not None
    assert intake.offer(_attitude(100), 1.1) is None  # the new boot's first sample: refused by the gate
    assert LinkEventKind.RESTART in [e.kind for e in intake.monitor.update(1.1)]


def _position(time_boot_ms: int) -> mavlink2.MAVLink_message:
    return _decoded(_VEHICLE, _VEHICLE.local_position_ned_encode(time_boot_ms, 0.0, 0.0, -1.0, 0.0, 0.0, 0.0))


def test_another_component_of_the_vehicle_with_its_own_clock_is_no_restart() -> None:
    """A gimbal (1/154) booted later than the flight controller: its samples are far behind the
    vehicle's clock, which from the vehicle's own component would be a reboot."""
    intake = _intake()
    intake.start(Heartbeat(1, 1, 2, 3, 129, 20, 4, True), 0.0)
    assert intake.offer(_attitude(60_000), 0.0) is not None
    for i in range(10):
        late = _decoded(_GIMBAL, _GIMBAL.attitude_encode(1 + i, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0))
        assert intake.offer(late, 0.01 * i) is None
    assert LinkEventKind.RESTART not in [e.kind for e in intake.monitor.update(0.1)]
    assert intake.monitor.restarts == 0


def test_a_position_stream_alone_does_not_keep_the_link_up() -> None:
    """The attitudes NaN (refused) while positions keep coming: no usable attitude is a lost link."""
    intake = _intake()
    intake.start(Heartbeat(1, 1, 2, 3, 129, 20, 4, True), 0.0)
    assert intake.offer(_attitude(1_000), 0.0) is not None
    assert [e.kind for e in intake.monitor.update(0.0)] == [LinkEventKind.UP]
    for i in range(1, 80):
        t_ms = 1_000 + 10 * i
        intake.offer(
            _decoded(_VEHICLE, _VEHICLE.attitude_encode(t_ms, float("nan"), 0, 0, 0, 0, 0)), 0.01 * i
        )
        assert intake.offer(_position(t_ms), 0.01 * i) is not None
        intake.monitor.on_heartbeat(0.01 * i)
    assert intake.monitor.telemetry_age_s(0.79) > 0.5
    assert LinkEventKind.LOST in [e.kind for e in intake.monitor.update(0.8)]
