"""The hand-back latch: after a hand-back control is taken again only once our mode was left."""

from __future__ import annotations

from a2cpid_mav.daemon.vehicle_mode import VehicleMode

GUIDED_NOGPS, LOITER, ALT_HOLD = 20, 5, 2


def test_armed_in_our_mode_needs_both() -> None:
    modes = VehicleMode(GUIDED_NOGPS)
    modes.observe(GUIDED_NOGPS, False)
    assert modes.in_our_mode and not modes.armed_in_our_mode and not modes.may_take_control
    modes.observe(GUIDED_NOGPS, True)
    assert modes.armed_in_our_mode and modes.may_take_control
    modes.observe(LOITER, True)
    assert not modes.in_our_mode and not modes.armed_in_our_mode


def test_a_mode_change_by_the_pilot_is_itself_leaving_our_mode() -> None:
    modes = VehicleMode(GUIDED_NOGPS)
    modes.observe(GUIDED_NOGPS, True)
    modes.observe(LOITER, True)  # the heartbeat that makes the hand-back
    modes.handed_back()
    modes.pilot_took_over()
    assert modes.left_since_handback
    modes.observe(GUIDED_NOGPS, True)
    assert modes.may_take_control


def test_a_disarm_in_our_mode_stays_latched_until_the_mode_is_left() -> None:
    modes = VehicleMode(GUIDED_NOGPS)
    modes.observe(GUIDED_NOGPS, False)
    modes.handed_back()
    modes.pilot_took_over()
    assert not modes.left_since_handback
    modes.observe(GUIDED_NOGPS, True)  # re-armed in our mode: still latched
    assert modes.armed_in_our_mode and not modes.may_take_control
    modes.observe(ALT_HOLD, True)
    modes.observe(GUIDED_NOGPS, True)
    assert modes.may_take_control


def test_a_daemon_hand_back_waits_for_the_mode_to_be_left() -> None:
    modes = VehicleMode(GUIDED_NOGPS)
    modes.observe(GUIDED_NOGPS, True)
    modes.handed_back()  # e.g. the attitude error passed its limit, or the link degraded
    modes.observe(GUIDED_NOGPS, True)
    assert modes.latched and not modes.may_take_control
    modes.observe(LOITER, True)
    modes.observe(GUIDED_NOGPS, True)
    assert modes.may_take_control
    modes.took_control()
    assert not modes.latched


def test_a_restart_forgets_the_arming_but_keeps_the_latch() -> None:
    modes = VehicleMode(GUIDED_NOGPS)
    modes.observe(GUIDED_NOGPS, True)
    modes.forget()  # the vehicle rebooted: its old arming does not count
    assert not modes.may_take_control and modes.mode is None
    modes.handed_back()
    modes.forget()
    modes.observe(GUIDED_NOGPS, True)  # a new boot that comes up in our mode, armed: still latched
    assert modes.latched and not modes.may_take_control
