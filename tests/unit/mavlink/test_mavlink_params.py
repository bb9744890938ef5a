from __future__ import annotations

import math

import pytest
from mav_peers import FakeVehicle, drive, wire
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from a2cpid_mav.errors import ParamError, ParamRefusedError
from a2cpid_mav.mavlink.codec import MavMessage
from a2cpid_mav.mavlink.exchange import RetryPolicy
from a2cpid_mav.mavlink.params import (
    ParamListFetcher,
    ParamReader,
    ParamSetTransaction,
    decode_param_name,
    encode_param_name,
    to_float32,
    values_match,
)

FAST = RetryPolicy(timeout_s=0.5, retries=2)


def test_names_on_the_wire() -> None:
    assert encode_param_name("ATC_RAT_RLL_P") == b"ATC_RAT_RLL_P"
    assert encode_param_name("A" * 16) == b"A" * 16
    assert decode_param_name(b"ATC_RAT_RLL_P\x00\x00\x00") == "ATC_RAT_RLL_P"
    assert decode_param_name("SYSID_THISMAV") == "SYSID_THISMAV"
    assert decode_param_name(b"A" * 16) == "A" * 16
    for bad in ("", "A" * 17, "GAIN\x00X", "GAIN_É"):
        with pytest.raises(ParamError):
            encode_param_name(bad)


def test_float32_tolerance() -> None:
    assert values_match(0.1, to_float32(0.1))
    assert values_match(0.0, 0.0)
    assert not values_match(0.1, 0.1001)
    assert not values_match(0.135, 0.0)


def test_read_by_name() -> None:
    reader = ParamReader(1, 1, "ATC_RAT_RLL_P", FAST)
    vehicle = FakeVehicle()
    drive(reader, vehicle)
    pv = reader.result()
    assert pv.name == "ATC_RAT_RLL_P" and math.isclose(pv.value, 0.135, rel_tol=1e-6)
    (req,) = vehicle.received
    assert (req.get_type(), req.param_index, req.param_id) == ("PARAM_REQUEST_READ", -1, "ATC_RAT_RLL_P")


def test_read_retries_after_a_lost_reply() -> None:
    lost = [0]

    def drop_first(_msg: object) -> bool:
        lost[0] += 1
        return lost[0] == 1

    reader = ParamReader(1, 1, "ATC_RAT_RLL_I", FAST)
    drive(reader, FakeVehicle(), drop_reply=drop_first)
    assert reader.attempts == 2
    assert math.isclose(reader.result().value, 0.09, rel_tol=1e-6)


def test_read_times_out_with_param_error() -> None:
    reader = ParamReader(1, 1, "NO_SUCH_PARAM", FAST)
    elapsed = drive(reader, FakeVehicle())
    with pytest.raises(ParamError, match=r"NO_SUCH_PARAM.*3 requests"):
        reader.result()
    assert 1.5 <= elapsed <= 1.6


def test_read_ignores_other_names_and_systems() -> None:
    reader = ParamReader(1, 1, "ATC_RAT_RLL_P", FAST)
    reader.start(0.0)
    other_name = wire(mavlink2.MAVLink_param_value_message(b"ATC_RAT_RLL_I", 1.0, 9, 2, 1))
    other_sys = wire(mavlink2.MAVLink_param_value_message(b"ATC_RAT_RLL_P", 1.0, 9, 2, 0), (2, 1))
    assert reader.on_message(other_name, 0.1) == [] and reader.on_message(other_sys, 0.1) == []
    assert not reader.done


def test_set_confirmed_by_echo() -> None:
    vehicle = FakeVehicle()
    txn = ParamSetTransaction(1, 1, "ATC_RAT_RLL_P", 0.2, policy=FAST)
    drive(txn, vehicle)
    assert math.isclose(txn.result().value, 0.2, rel_tol=1e-6)
    assert math.isclose(vehicle.params["ATC_RAT_RLL_P"], 0.2, rel_tol=1e-6)
    (sent,) = vehicle.received
    assert (sent.get_type(), sent.param_type, sent.param_id) == ("PARAM_SET", 9, "ATC_RAT_RLL_P")


def test_set_retries_when_echoes_are_lost() -> None:
    vehicle = FakeVehicle()
    lost = [0]

    def drop_two(_msg: object) -> bool:
        lost[0] += 1
        return lost[0] <= 2

    txn = ParamSetTransaction(1, 1, "ATC_RAT_RLL_P", 0.15, policy=FAST)
    drive(txn, vehicle, drop_reply=drop_two)
    assert txn.attempts == 3 and len(vehicle.received) == 3
    assert math.isclose(txn.result().value, 0.15, rel_tol=1e-6)


def test_set_refused_names_param_and_echoed_value() -> None:
    vehicle = FakeVehicle(refuse={"ATC_RAT_RLL_P"})
    txn = ParamSetTransaction(1, 1, "ATC_RAT_RLL_P", 0.5, policy=FAST)
    drive(txn, vehicle)
    with pytest.raises(ParamRefusedError, match="ATC_RAT_RLL_P") as info:
        txn.result()
    assert info.value.name == "ATC_RAT_RLL_P"
    assert math.isclose(info.value.echoed, 0.135, rel_tol=1e-6) and info.value.requested == 0.5
    assert txn.attempts == 1  # a refusal is final, not retried


def test_set_without_echo_fails_after_retries() -> None:
    txn = ParamSetTransaction(1, 1, "ATC_RAT_RLL_P", 0.2, policy=FAST)
    drive(txn, FakeVehicle(), drop_reply=lambda _m: True)
    with pytest.raises(ParamError, match=r"not confirmed.*3 sends"):
        txn.result()
    assert not isinstance(txn.error, ParamRefusedError)


def test_set_refuses_non_finite_values_before_sending() -> None:
    with pytest.raises(ParamError, match="non-finite"):
        ParamSetTransaction(1, 1, "ATC_RAT_RLL_P", float("nan"))


def test_exchange_lifecycle_errors() -> None:
    txn = ParamReader(1, 1, "X", FAST)
    with pytest.raises(RuntimeError):
        txn.result()
    txn.start(0.0)
    with pytest.raises(RuntimeError):
        txn.start(0.0)
    assert txn.on_tick(0.1) == [] and txn.deadline_s == 0.5


def _big_vehicle(n: int) -> FakeVehicle:
    return FakeVehicle(params={f"P{i:03d}": float(i) for i in range(n)})


def test_list_fetch_collects_every_index() -> None:
    fetcher = ParamListFetcher(1, 1, FAST)
    drive(fetcher, _big_vehicle(40))
    result = fetcher.result()
    assert list(result) == [f"P{i:03d}" for i in range(40)]
    assert result["P007"].value == 7.0 and result["P007"].count == 40


def test_list_fetch_rerequests_missing_indices_by_index() -> None:
    vehicle = _big_vehicle(30)
    seen: set[int] = set()

    def drop_first_time_of_odd(msg: MavMessage) -> bool:
        idx = int(msg.param_index)
        first = idx not in seen
        seen.add(idx)
        return first and idx % 2 == 1

    fetcher = ParamListFetcher(1, 1, FAST, batch=4)
    elapsed = drive(fetcher, vehicle, drop_reply=drop_first_time_of_odd)
    assert elapsed < 2 * FAST.timeout_s  # one silence, then the four batches back to back
    assert len(fetcher.result()) == 30
    reads = [m for m in vehicle.received if m.get_type() == "PARAM_REQUEST_READ"]
    assert sorted(m.param_index for m in reads) == list(range(1, 30, 2))
    assert [m.get_type() for m in vehicle.received].count("PARAM_REQUEST_LIST") == 1


def test_list_fetch_fails_naming_missing_count() -> None:
    def drop_index_3(msg: MavMessage) -> bool:
        return int(msg.param_index) == 3

    fetcher = ParamListFetcher(1, 1, FAST)
    drive(fetcher, _big_vehicle(10), drop_reply=drop_index_3)
    with pytest.raises(ParamError, match=r"1 of 10 missing.*indices 3"):
        fetcher.result()


def test_list_fetch_without_any_answer_fails() -> None:
    fetcher = ParamListFetcher(1, 1, FAST)
    drive(fetcher, _big_vehicle(5), drop_reply=lambda _m: True)
    with pytest.raises(ParamError, match="no PARAM_VALUE"):
        fetcher.result()
    assert fetcher.attempts == 3


def test_list_fetch_restarts_when_the_vehicles_list_changes_size() -> None:
    def value(names: list[str], i: int) -> MavMessage:
        return wire(mavlink2.MAVLink_param_value_message(names[i].encode(), float(i), 9, len(names), i))

    old = [f"A{i}" for i in range(10)]
    new = [*old[:2], "NEW", *old[2:]]  # a parameter inserted: every index from 2 on moves
    fetcher = ParamListFetcher(1, 1, RetryPolicy(0.5, 3))
    fetcher.start(0.0)
    for i in range(5):
        fetcher.on_message(value(old, i), 0.01 * i)
    for i in range(11):
        fetcher.on_message(value(new, i), 0.1 + 0.01 * i)
    assert list(fetcher.result()) == new, "nothing of the old numbering may stand in for the new"
