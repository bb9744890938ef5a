from __future__ import annotations

import pytest
from mav_peers import COMPANION, FakeVehicle, drive, wire
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from a2cpid_mav.errors import CommandError
from a2cpid_mav.mavlink.commands import CommandTransaction, command_name, result_name
from a2cpid_mav.mavlink.exchange import RetryPolicy

FAST = RetryPolicy(timeout_s=0.5, retries=2)


def _arm() -> CommandTransaction:
    return CommandTransaction(
        1, 1, 400, (1.0,), own_system=COMPANION[0], own_component=COMPANION[1], policy=FAST
    )


def test_accepted() -> None:
    vehicle = FakeVehicle()
    txn = _arm()
    drive(txn, vehicle)
    ack = txn.result()
    assert (ack.command, ack.result) == (400, 0)
    (cmd,) = vehicle.received
    assert (cmd.command, cmd.param1, cmd.confirmation) == (400, 1.0, 0)


def test_refused_names_command_and_result() -> None:
    txn = _arm()
    drive(txn, FakeVehicle(ack_result=4))
    with pytest.raises(CommandError, match=r"MAV_CMD_COMPONENT_ARM_DISARM \(400\).*MAV_RESULT_FAILED \(4\)"):
        txn.result()


def test_retries_increment_confirmation() -> None:
    vehicle = FakeVehicle()
    lost = [0]

    def drop_two(_msg: object) -> bool:
        lost[0] += 1
        return lost[0] <= 2

    txn = _arm()
    drive(txn, vehicle, drop_reply=drop_two)
    assert txn.result().result == 0
    assert [m.confirmation for m in vehicle.received] == [0, 1, 2]


def test_timeout() -> None:
    txn = _arm()
    drive(txn, FakeVehicle(), drop_reply=lambda _m: True)
    with pytest.raises(CommandError, match=r"no COMMAND_ACK.*3 sends"):
        txn.result()


def test_acks_for_someone_else_are_ignored() -> None:
    txn = _arm()
    txn.start(0.0)
    for_gcs = wire(mavlink2.MAVLink_command_ack_message(400, 4, 0, 0, 255, 190))
    other_cmd = wire(mavlink2.MAVLink_command_ack_message(176, 0, 0, 0, *COMPANION))
    other_vehicle = wire(mavlink2.MAVLink_command_ack_message(400, 0, 0, 0, *COMPANION), (2, 1))
    for msg in (for_gcs, other_cmd, other_vehicle):
        assert txn.on_message(msg, 0.1) == []
    assert not txn.done
    untargeted = wire(mavlink2.MAVLink_command_ack_message(400, 0, 0, 0, 0, 0))  # old autopilots
    txn.on_message(untargeted, 0.2)
    assert txn.result().result == 0


def test_in_progress_waits_without_resending() -> None:
    txn = _arm()
    txn.start(0.0)
    txn.on_message(wire(mavlink2.MAVLink_command_ack_message(400, 5, 50, 0, *COMPANION)), 0.4)
    assert txn.deadline_s == pytest.approx(0.4 + txn.in_progress_timeout_s)
    for now in (0.6, 1.0, 2.0, 4.0):  # past every resend time of the policy: still no resend
        assert txn.on_tick(now) == []
    txn.on_message(wire(mavlink2.MAVLink_command_ack_message(400, 0, 100, 0, *COMPANION)), 4.2)
    assert txn.result().progress == 100 and txn.attempts == 1


def test_in_progress_then_silence_fails_without_a_resend() -> None:
    txn = _arm()
    txn.start(0.0)
    txn.on_message(wire(mavlink2.MAVLink_command_ack_message(400, 5, 50, 0, *COMPANION)), 0.4)
    assert txn.on_tick(0.4 + txn.in_progress_timeout_s) == [] and txn.done
    with pytest.raises(
        CommandError, match=r"answered IN_PROGRESS, then no final COMMAND_ACK .*5\.4 s in all"
    ):
        txn.result()
    assert txn.attempts == 1


def test_bad_params_refused() -> None:
    with pytest.raises(CommandError, match="non-finite"):
        CommandTransaction(1, 1, 400, (float("nan"),), own_system=1, own_component=191)
    with pytest.raises(CommandError, match="at most 7"):
        CommandTransaction(1, 1, 400, tuple(range(8)), own_system=1, own_component=191)


def test_names() -> None:
    assert command_name(511) == "MAV_CMD_SET_MESSAGE_INTERVAL"
    assert command_name(65000) == "command 65000"
    assert result_name(0) == "MAV_RESULT_ACCEPTED" and result_name(99) == "result 99"
