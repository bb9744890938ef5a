"""A hand-back mode switch that failed (command and resends lost) is tried again until the vehicle has left
the companion's mode; a fake clock drives the daemon and the switch itself is replaced by a recorder."""

from __future__ import annotations

import dataclasses

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from a2cpid_mav.config import Config
from a2cpid_mav.daemon import Daemon, DaemonExit, Phase, RunOptions, vehicle_setup
from a2cpid_mav.errors import CommandRefusedError, LinkError
from a2cpid_mav.mavlink.codec import Codec
from a2cpid_mav.mavlink.connection import Connection
from a2cpid_mav.mavlink.link import LinkEventKind
from a2cpid_mav.mavlink.telemetry import Attitude, Heartbeat, LocalPositionNed, TelemetryGate, from_mavlink
from a2cpid_mav.transport import memory_pair

MODES = vehicle_setup.ARDUCOPTER_MODES
GUIDED_NOGPS, ALT_HOLD = MODES["GUIDED_NOGPS"], MODES["ALT_HOLD"]


Flying = tuple[Daemon, list[float], list[str], list[bool | str]]


def _heartbeat(custom_mode: int, armed: bool = True) -> Heartbeat:
    return Heartbeat(1, 1, 2, 3, 128 if armed else 0, custom_mode, 4, armed)


@pytest.fixture
def flying(monkeypatch: pytest.MonkeyPatch) -> Flying:
    """An active daemon whose vehicle is armed in GUIDED_NOGPS; ``answers`` says whether each next
    set_mode gets through (True), times out (False) or is refused ("refused")."""
    now = [100.0]
    a, _ = memory_pair()
    daemon = Daemon(Config(), Connection(a, Codec(1, 191)), RunOptions(), out=None, clock=lambda: now[0])
    calls: list[str] = []
    answers: list[bool | str] = []

    def set_mode(conn: Connection, mode: str, observer: object, *, quick: bool = False) -> None:
        calls.append(mode)
        answer = answers.pop(0)
        if answer == "refused":
            raise CommandRefusedError(f"{mode} refused: MAV_RESULT_FAILED (4)", 4)
        if not answer:
            raise LinkError("COMMAND_ACK for 176 not received after 4 tries")

    monkeypatch.setattr(vehicle_setup, "set_mode", set_mode)
    daemon._on_heartbeat(_heartbeat(GUIDED_NOGPS))
    assert daemon.phase is Phase.ACTIVE
    return daemon, now, calls, answers


def test_a_failed_switch_is_retried_every_second_until_it_gets_through(flying: Flying) -> None:
    daemon, now, calls, answers = flying
    answers.extend([False, False, True])
    daemon._hand_back("link degraded", switch_mode=True)
    assert calls == ["ALT_HOLD"] and daemon.phase is Phase.HANDED_BACK
    daemon._retry_mode_switch(now[0] + 0.5)
    assert len(calls) == 1, "not before a second has passed"
    now[0] += 1.0
    daemon._retry_mode_switch(now[0])
    now[0] += 1.0
    daemon._retry_mode_switch(now[0])
    assert calls == ["ALT_HOLD"] * 3
    now[0] += 5.0
    daemon._retry_mode_switch(now[0])
    assert len(calls) == 3, "it got through: no more tries"
    assert sum("could not switch to ALT_HOLD" in e.text for e in daemon.summary.events) == 2


@pytest.mark.parametrize(("mode", "fallback"), [("RTL", "LAND"), ("LOITER", "ALT_HOLD"), ("ALT_HOLD", None)])
def test_a_refused_switch_falls_back_once_and_is_not_tried_again(
    flying: Flying, mode: str, fallback: str | None
) -> None:
    # Before: a vehicle that refused both RTL and LAND got both again every second, with two warnings
    # each time (sent as STATUSTEXT to the ground stations too), for as long as it stayed in our mode.
    daemon, now, calls, answers = flying
    daemon.config = dataclasses.replace(
        daemon.config, flight=dataclasses.replace(daemon.config.flight, handback_mode=mode)
    )
    answers.extend(["refused", "refused"] if fallback else ["refused"])
    daemon._hand_back("attitude error", switch_mode=True)
    assert calls == ([mode, fallback] if fallback else [mode])
    for _ in range(3):
        now[0] += 1.0
        daemon._retry_mode_switch(now[0])
    assert len(calls) == (2 if fallback else 1), "a refusal is final"
    warnings = [e.text for e in daemon.summary.events if "refused" in e.text]
    assert len(warnings) == (2 if fallback else 1), warnings
    assert warnings[-1].endswith("not tried again (in GUIDED_NOGPS)")


@pytest.mark.parametrize("heartbeat", [_heartbeat(ALT_HOLD), _heartbeat(GUIDED_NOGPS, armed=False)])
def test_no_retry_once_the_vehicle_left_the_mode_or_disarmed(flying: Flying, heartbeat: Heartbeat) -> None:
    daemon, now, calls, answers = flying
    answers.append(False)
    daemon._hand_back("link degraded", switch_mode=True)
    daemon._on_heartbeat(heartbeat)  # the switch did happen (only its ACK was lost), or the pilot disarmed
    now[0] += 2.0
    daemon._retry_mode_switch(now[0])
    assert calls == ["ALT_HOLD"]


def test_the_pilot_selecting_the_mode_again_after_a_mode_change_takes_control_again(flying: Flying) -> None:
    daemon, _, calls, _ = flying
    daemon._on_heartbeat(_heartbeat(ALT_HOLD))
    assert daemon.phase is Phase.HANDED_BACK and calls == [], "the pilot's mode is not fought"
    daemon._on_heartbeat(_heartbeat(ALT_HOLD))
    assert daemon.phase is Phase.HANDED_BACK
    daemon._on_heartbeat(_heartbeat(GUIDED_NOGPS))
    assert daemon.phase is Phase.ACTIVE
    assert [e.text for e in daemon.summary.events].count("a2cpid: taking control") == 2


def test_a_disarm_in_the_mode_stays_latched_until_the_mode_is_left_and_selected_again(flying: Flying) -> None:
    daemon, _, _, _ = flying
    daemon._on_heartbeat(_heartbeat(GUIDED_NOGPS, armed=False))
    assert daemon.phase is Phase.HANDED_BACK
    daemon._on_heartbeat(_heartbeat(GUIDED_NOGPS))  # re-armed in the mode: not enough
    assert daemon.phase is Phase.HANDED_BACK
    daemon._on_heartbeat(_heartbeat(ALT_HOLD))
    daemon._on_heartbeat(_heartbeat(GUIDED_NOGPS))
    assert daemon.phase is Phase.ACTIVE


def test_after_the_daemons_own_hand_back_the_mode_must_be_left_and_selected_again(flying: Flying) -> None:
    daemon, _, calls, answers = flying
    answers.append(True)
    daemon._hand_back("attitude error 40 deg over the limit", switch_mode=True)
    assert calls == ["ALT_HOLD"]
    daemon._on_heartbeat(_heartbeat(GUIDED_NOGPS))  # the heartbeat sent before the switch took effect
    assert daemon.phase is Phase.HANDED_BACK
    daemon._on_heartbeat(_heartbeat(ALT_HOLD))
    assert daemon.phase is Phase.HANDED_BACK
    daemon._on_heartbeat(_heartbeat(GUIDED_NOGPS))
    assert daemon.phase is Phase.ACTIVE


def test_the_latch_holds_through_a_link_loss(flying: Flying, monkeypatch: pytest.MonkeyPatch) -> None:
    daemon, _, _, _ = flying
    monkeypatch.setattr(vehicle_setup, "request_streams", lambda *args, **kwargs: None)
    daemon._on_heartbeat(_heartbeat(GUIDED_NOGPS, armed=False))  # the pilot disarms in our mode
    daemon._on_heartbeat(_heartbeat(GUIDED_NOGPS))  # and re-arms there: latched
    daemon._on_link_event(LinkEventKind.LOST, "no telemetry for 0.6 s")
    daemon._on_link_event(LinkEventKind.UP, "heartbeat and telemetry fresh")
    assert daemon.phase is Phase.HANDED_BACK, "a telemetry gap must not release the pilot's latch"
    daemon._on_heartbeat(_heartbeat(GUIDED_NOGPS))
    assert daemon.phase is Phase.HANDED_BACK
    daemon._on_heartbeat(_heartbeat(ALT_HOLD))
    daemon._on_heartbeat(_heartbeat(GUIDED_NOGPS))
    assert daemon.phase is Phase.ACTIVE


def test_a_restart_waits_for_the_new_boots_heartbeat(flying: Flying, monkeypatch: pytest.MonkeyPatch) -> None:
    daemon, _, _, _ = flying
    monkeypatch.setattr(vehicle_setup, "request_streams", lambda *args, **kwargs: None)
    daemon._on_link_event(LinkEventKind.RESTART, "vehicle restarted: time_boot_ms went from 60000 to 300")
    assert daemon.phase is Phase.WAITING, "the old boot's arming must not count for the new one"
    daemon._on_heartbeat(_heartbeat(MODES["STABILIZE"], armed=False))  # how a new boot comes up
    assert daemon.phase is Phase.WAITING
    daemon._on_heartbeat(_heartbeat(GUIDED_NOGPS))  # a ground station set our mode and armed
    assert daemon.phase is Phase.ACTIVE


def test_a_stop_while_the_link_is_lost_still_switches_to_the_hand_back_mode(flying: Flying) -> None:
    daemon, _, calls, answers = flying
    answers.append(True)
    daemon._on_link_event(LinkEventKind.LOST, "no usable telemetry for 0.6 s")
    daemon._finish()  # the vehicle still sits armed in our mode with nobody commanding it
    assert calls == ["ALT_HOLD"]


def _attitude_and_position(roll_rad: float, time_boot_ms: int = 5000) -> tuple[Attitude, LocalPositionNed]:
    att = from_mavlink(mavlink2.MAVLink_attitude_message(time_boot_ms, roll_rad, 0.0, 0.0, 0.0, 0.0, 0.0))
    pos = from_mavlink(mavlink2.MAVLink_local_position_ned_message(time_boot_ms, 0, 0, -1, 0, 0, 0))
    assert isinstance(att, Attitude) and isinstance(pos, LocalPositionNed)
    return att, pos


def test_an_attitude_error_over_the_limit_hands_back_and_switches_mode(flying: Flying) -> None:
    daemon, _, calls, answers = flying
    answers.append(True)
    limit = daemon.config.safety.max_attitude_error_rad
    daemon.intake.gate = TelemetryGate(1, 1)
    daemon._attitude, daemon._position = _attitude_and_position(limit + 0.2)  # level reference
    daemon._attitude_arrival_s = daemon.clock()  # just arrived
    daemon._control_step()
    assert daemon.phase is Phase.HANDED_BACK and calls == ["ALT_HOLD"]
    assert daemon.summary.steps == 0 and daemon.conn.messages_out == 0, "no command for that period"
    assert any("attitude error" in e.text and "over the limit" in e.text for e in daemon.summary.events)
    assert daemon.mode_state.latched


def test_no_control_is_taken_while_the_link_is_degraded(flying: Flying) -> None:
    daemon, _, _, answers = flying
    answers.append(True)
    daemon._on_heartbeat(_heartbeat(ALT_HOLD))  # the pilot takes over ...
    daemon.quality.degraded = True  # ... the link is degraded meanwhile
    daemon._on_heartbeat(_heartbeat(GUIDED_NOGPS))  # ... and selects our mode again
    assert daemon.phase is Phase.HANDED_BACK, "not while the link is degraded"
    daemon.quality.degraded = False
    daemon._update_phase()  # what _check_quality does once the link is restored
    assert daemon.phase is Phase.ACTIVE


def test_restarts_seconds_apart_are_a_reboot_each_and_control_goes_on(flying: Flying) -> None:
    daemon, now, calls, _ = flying
    daemon._on_link_event(LinkEventKind.RESTART, "vehicle restarted: time_boot_ms went from 9000 to 5")
    now[0] += 5.0
    daemon._on_link_event(LinkEventKind.RESTART, "vehicle restarted: time_boot_ms went from 5000 to 5")
    assert daemon._stop is None and calls == []


def test_restarts_milliseconds_apart_are_two_vehicles_and_end_the_run(flying: Flying) -> None:
    # A second vehicle with the same ids on the link: its clock and the first's take turns, each a
    # "restart" of the other; its heartbeats (disarmed, another mode) can not be told from the first's.
    daemon, now, calls, answers = flying
    daemon.summary.steps = 100  # it flew one of them: that one may still sit in the companion's mode
    answers.append(True)
    daemon._on_link_event(LinkEventKind.RESTART, "vehicle restarted: time_boot_ms went from 9000 to 5")
    now[0] += 0.02
    daemon._on_link_event(LinkEventKind.RESTART, "vehicle restarted: time_boot_ms went from 60 to 9010")
    assert daemon._stop is DaemonExit.TWO_VEHICLES
    assert daemon.phase is Phase.HANDED_BACK and calls == ["ALT_HOLD"]
    assert any("0.02 s after the last restart" in e.text for e in daemon.summary.events)


def test_with_two_vehicles_the_hand_back_goes_to_each_address_in_our_mode(
    flying: Flying, monkeypatch: pytest.MonkeyPatch
) -> None:
    # The exchange goes to whichever vehicle the listener heard last, which may not be the one flown.
    daemon, now, _, answers = flying
    daemon.conn.target_system, daemon.conn.target_component = 1, 1
    sent: list[tuple[float, int]] = []

    def to_vehicles_in_mode(msg: object, custom_mode: int) -> int:
        sent.append((msg.param2, custom_mode))  # type: ignore[attr-defined]
        return 1

    monkeypatch.setattr(daemon.conn, "send_to_vehicles_in_mode", to_vehicles_in_mode)
    daemon.summary.steps = 100
    answers.append(True)
    daemon._on_link_event(LinkEventKind.RESTART, "vehicle restarted: time_boot_ms went from 9000 to 5")
    now[0] += 0.02
    daemon._on_link_event(LinkEventKind.RESTART, "vehicle restarted: time_boot_ms went from 60 to 9010")
    assert sent == [(float(ALT_HOLD), GUIDED_NOGPS)] * 3  # before the exchange, to the one in our mode
    assert any("ALT_HOLD sent to the 1 vehicle address(es)" in e.text for e in daemon.summary.events)
