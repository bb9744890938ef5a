"""A .tlog in which nothing was ever written is removed when it is closed; one with records is kept."""

from __future__ import annotations

from pathlib import Path

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from a2cpid_mav.config import Config
from a2cpid_mav.daemon.connect import open_connection
from a2cpid_mav.mavlink.codec import Codec
from a2cpid_mav.mavlink.tlog import TlogReader, TlogWriter
from a2cpid_mav.transport import memory_pair

T0_US = 1_700_000_000_000_000


def _frame() -> bytes:
    return Codec(1, 1).encode(mavlink2.MAVLink_heartbeat_message(2, 3, 0, 0, 3, 3))


def test_a_tlog_closed_with_nothing_in_it_is_removed(tmp_path: Path) -> None:
    path = tmp_path / "empty.tlog"
    log = TlogWriter(path)
    assert path.exists(), "created at once: an unwritable log is told at start-up"
    log.close()
    assert not path.exists()
    log.close()  # still idempotent


def test_a_tlog_with_records_is_kept(tmp_path: Path) -> None:
    path = tmp_path / "one.tlog"
    with TlogWriter(path) as log:
        log.write_frame(_frame(), T0_US)
    assert [m.get_type() for _, m in TlogReader(path)] == ["HEARTBEAT"]


def test_appending_nothing_keeps_the_old_records(tmp_path: Path) -> None:
    path = tmp_path / "old.tlog"
    with TlogWriter(path) as log:
        log.write_frame(_frame(), T0_US)
    TlogWriter(path, append=True).close()
    assert [m.get_type() for _, m in TlogReader(path)] == ["HEARTBEAT"]


def test_a_connection_that_recorded_nothing_leaves_no_tlog(tmp_path: Path) -> None:
    ours, _ = memory_pair()
    connection = open_connection(Config(), tmp_path, transport=ours)
    assert len(list(tmp_path.glob("a2cpid-*.tlog"))) == 1
    connection.close()
    assert list(tmp_path.iterdir()) == []


def test_a_connection_that_only_spoke_and_never_heard_leaves_no_tlog(tmp_path: Path) -> None:
    ours, _ = memory_pair()
    connection = open_connection(Config(), tmp_path, transport=ours)
    connection.send(mavlink2.MAVLink_heartbeat_message(18, 8, 0, 0, 4, 3))  # a hello nobody answered
    connection.close()
    assert list(tmp_path.iterdir()) == []


def test_a_connection_that_heard_its_vehicle_keeps_both_directions(tmp_path: Path) -> None:
    ours, theirs = memory_pair()
    connection = open_connection(Config(), tmp_path, transport=ours)
    connection.send(mavlink2.MAVLink_heartbeat_message(18, 8, 0, 0, 4, 3))
    theirs.send(_frame())
    assert connection.poll(0.1)
    connection.close()
    (tlog,) = tmp_path.glob("a2cpid-*.tlog")
    assert len(list(TlogReader(tlog))) == 2


def test_discarding_an_appended_log_takes_back_only_its_own_records(tmp_path: Path) -> None:
    path = tmp_path / "old.tlog"
    with TlogWriter(path) as log:
        log.write_frame(_frame(), T0_US)
    appended = TlogWriter(path, append=True)
    appended.write_frame(_frame(), T0_US + 1)
    appended.discard()
    assert [t for t, _ in TlogReader(path)] == [T0_US]
    fresh = TlogWriter(tmp_path / "new.tlog")
    fresh.write_frame(_frame(), T0_US)
    fresh.discard()
    assert not (tmp_path / "new.tlog").exists()
