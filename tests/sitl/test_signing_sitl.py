"""MAVLink 2 signing on the SITL: over real UDP, every command needs our key and a fresh timestamp."""

from __future__ import annotations

import socket
import threading
import time
from pathlib import Path
from typing import Any

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from sitl.airframe import load_airframe
from sitl.autopilot import Mode
from sitl.cli import build_sitl, run_parser
from sitl.endpoint import Endpoint
from sitl.errors import SitlError
from sitl.params import REAL32, ParamStore
from sitl.signing import SIGNING_EPOCH_UNIX_S, Signer, key_from_file, key_from_passphrase
from sitl.vehicle import Vehicle
from sitl.wire import pack_fields

from .conftest import Gcs, run_sitl

PASSPHRASE = "correct horse battery staple"
KEY = key_from_passphrase(PASSPHRASE)
ARM, MODE = mavlink.MAV_CMD_COMPONENT_ARM_DISARM, mavlink.MAV_CMD_DO_SET_MODE


def _now_10us() -> int:
    return int((time.time() - SIGNING_EPOCH_UNIX_S) * 100_000)


def sign(mav: Any, key: bytes = KEY, timestamp: int | None = None) -> None:
    mav.signing.secret_key = key
    mav.signing.sign_outgoing = True
    mav.signing.timestamp = _now_10us() if timestamp is None else timestamp


def key_file(tmp_path: Path, text: str = PASSPHRASE + "\n") -> Path:
    path = tmp_path / "signing.key"
    path.write_text(text)
    return path


def controls(mav: Any) -> list[Any]:
    """The five commands that must never be taken unsigned: arm, mode, PARAM_SET, attitude, actuator."""
    return [
        mav.command_long_encode(1, 1, MODE, 0, 1, 20, 0, 0, 0, 0, 0),
        mav.command_long_encode(1, 1, ARM, 0, 1, 2989, 0, 0, 0, 0, 0),
        mav.param_set_encode(1, 1, b"ATC_RAT_RLL_P", 0.3, REAL32),
        mav.set_attitude_target_encode(0, 1, 1, 128, [1, 0, 0, 0], 0.5, 0, 0, 0.9),
        mav.set_actuator_control_target_encode(0, 0, 1, 1, [0.5, 0, 0, 0.9, 0, 0, 0, 0]),
    ]


def _state(sitl: Any) -> tuple[Any, ...]:
    ap = sitl.v.autopilot
    return (ap.armed, ap.mode, sitl.v.params["ATC_RAT_RLL_P"], sitl.ep.count.rx_control)


def test_key_is_sha256_of_the_one_line_and_bad_files_are_clear_errors(tmp_path: Path) -> None:
    import hashlib

    assert (
        key_from_file(key_file(tmp_path, f"  {PASSPHRASE}  \n"))
        == hashlib.sha256(PASSPHRASE.encode()).digest()
    )
    for text, expected in (("", "empty"), ("\n \n", "empty"), ("a\nb\n", "2 lines")):
        with pytest.raises(SitlError, match=expected):
            key_from_file(key_file(tmp_path, text))
    with pytest.raises(SitlError, match="cannot read"):
        key_from_file(tmp_path / "missing.key")
    args = run_parser().parse_args(
        ["--signing-key", str(tmp_path / "missing.key"), "--params", str(tmp_path / "p")]
    )
    with pytest.raises(SitlError, match=r"--signing-key .*missing\.key"):
        build_sitl(args)


def test_fast_framer_signs_exactly_like_pymavlink() -> None:
    ours, ref = (mavlink.MAVLink(None, srcSystem=1, srcComponent=1) for _ in range(2))
    for mav in (ours, ref):
        sign(mav, timestamp=123_456_789)
    values = (1234, 0.1, -0.2, 0.3, 0.01, -0.02, 0.03)
    fast = pack_fields(ours, mavlink.MAVLink_attitude_message, *values)
    slow = bytes(mavlink.MAVLink_attitude_message(*values).pack(ref))
    assert fast == slow and fast[2] & mavlink.MAVLINK_IFLAG_SIGNED
    assert ours.signing.timestamp == ref.signing.timestamp == 123_456_790


def test_unsigned_wrong_key_and_replayed_commands_are_rejected_and_counted(tmp_path: Path) -> None:
    gcs = Gcs()
    try:
        with run_sitl(gcs.port, tmp_path / "p", "--signing-key", str(key_file(tmp_path))) as sitl:
            gcs.wait_type("HEARTBEAT")
            before = _state(sitl)
            for msg in controls(gcs.mav):  # unsigned
                gcs.send(msg)
            wrong = mavlink.MAVLink(None, srcSystem=255, srcComponent=190)
            sign(wrong, key_from_passphrase("guess"))
            for msg in controls(wrong):
                gcs.send_raw(bytes(msg.pack(wrong)))
            deadline = time.monotonic() + 5.0
            c = sitl.ep.count
            while (c.rx_unsigned, c.rx_bad_signature) != (5, 5) and time.monotonic() < deadline:
                time.sleep(0.01)
            assert (c.rx_unsigned, c.rx_bad_signature, c.rx_replayed) == (5, 5, 0)
            assert _state(sitl) == before, "nothing unsigned or wrongly signed was acted on"
            assert c.rx_bad == 0

            # With the key: accepted. Keep the signed ARM datagram for the replay below.
            sign(gcs.mav)
            assert gcs.command(MODE, 1, 20).result == mavlink.MAV_RESULT_ACCEPTED
            arm_frame = bytes(gcs.mav.command_long_encode(1, 1, ARM, 0, 1, 2989, 0, 0, 0, 0, 0).pack(gcs.mav))
            gcs.mav.seq += 1
            gcs.send_raw(arm_frame)
            assert gcs.wait_type("COMMAND_ACK", pred=lambda m: m.command == ARM).result == 0
            assert sitl.v.autopilot.armed
            assert gcs.command(ARM, 0, 21196).result == mavlink.MAV_RESULT_ACCEPTED
            assert not sitl.v.autopilot.armed
            gcs.send_raw(arm_frame)  # a recorded, genuinely signed ARM, sent again
            gcs.send_raw(arm_frame)
            deadline = time.monotonic() + 5.0
            while c.rx_replayed < 2 and time.monotonic() < deadline:
                time.sleep(0.01)
            assert c.rx_replayed == 2 and not sitl.v.autopilot.armed
            # A genuine command after the replays still works: the replay did not poison the stream.
            gcs.send(gcs.mav.param_set_encode(1, 1, b"ATC_RAT_RLL_P", 0.2, REAL32))
            echo = gcs.wait_type("PARAM_VALUE", pred=lambda m: m.param_id == "ATC_RAT_RLL_P")
            assert echo.param_value == pytest.approx(0.2)
    finally:
        gcs.close()


def test_everything_sent_is_signed_and_verifies_only_with_the_key(tmp_path: Path) -> None:
    gcs = Gcs()
    try:
        with run_sitl(gcs.port, tmp_path / "p", "--signing-key", str(key_file(tmp_path))):
            datagrams = []
            deadline = time.monotonic() + 1.0
            while time.monotonic() < deadline:
                gcs.sock.settimeout(0.2)
                try:
                    datagrams.append(gcs.sock.recvfrom(65535)[0])
                except TimeoutError:
                    continue
        right, wrong = mavlink.MAVLink(None), mavlink.MAVLink(None)
        sign(right)
        sign(wrong, key_from_passphrase("guess"))
        for parser in (right, wrong):
            parser.robust_parsing = True
        good = [m for d in datagrams for m in right.parse_buffer(d) or []]
        bad = [m for d in datagrams for m in wrong.parse_buffer(d) or []]
        assert len(good) > 50 and all(m.get_type() != "BAD_DATA" for m in good)
        assert {m.get_type() for m in good} >= {
            "HEARTBEAT",
            "ATTITUDE",
            "LOCAL_POSITION_NED",
            "ATTITUDE_QUATERNION",
        }
        assert len(bad) == len(good) and all(m.get_type() == "BAD_DATA" for m in bad)
    finally:
        gcs.close()


def _endpoint(key: bytes = KEY) -> Endpoint:
    return Endpoint(Vehicle(load_airframe("paper"), ParamStore(None)), ["test"], signer=Signer(key))


def test_forged_future_timestamp_does_not_lock_out_the_genuine_sender() -> None:
    ep = _endpoint()
    forger = mavlink.MAVLink(None, srcSystem=255, srcComponent=190)
    sign(forger, key_from_passphrase("guess"), timestamp=_now_10us() + 10**12)
    ep.receive(0, bytes(forger.command_long_encode(1, 1, MODE, 0, 1, 4, 0, 0, 0, 0, 0).pack(forger)))
    assert ep.count.rx_bad_signature == 1 and ep.ap.mode == Mode.STABILIZE
    genuine = mavlink.MAVLink(None, srcSystem=255, srcComponent=190)
    sign(genuine)
    assert ep.receive(0, bytes(genuine.command_long_encode(1, 1, MODE, 0, 1, 4, 0, 0, 0, 0, 0).pack(genuine)))
    assert ep.ap.mode == Mode.GUIDED and ep.count.rx_replayed == 0


def test_stale_new_stream_and_setup_signing_are_refused() -> None:
    ep = _endpoint()
    old = mavlink.MAVLink(None, srcSystem=255, srcComponent=190)
    sign(old, timestamp=_now_10us() - 2 * 6_000_000)  # two minutes old: a recording
    assert not ep.receive(0, bytes(old.command_long_encode(1, 1, MODE, 0, 1, 4, 0, 0, 0, 0, 0).pack(old)))
    assert ep.count.rx_replayed == 1 and ep.ap.mode == Mode.STABILIZE
    gcs = mavlink.MAVLink(None, srcSystem=255, srcComponent=190)
    sign(gcs)
    new_key = list(key_from_passphrase("attacker"))
    assert ep.receive(0, bytes(gcs.setup_signing_encode(1, 1, new_key, 0).pack(gcs)))
    assert ep.count.rx_setup_signing == 1 and ep.signer is not None and ep.signer.state.secret_key == KEY


def test_unsigned_datagram_cannot_redirect_a_udpin_output(tmp_path: Path) -> None:
    probe = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    probe.bind(("127.0.0.1", 0))
    port = probe.getsockname()[1]
    probe.close()
    args = run_parser().parse_args(
        [
            "--out",
            f"udpin:127.0.0.1:{port}",
            "--params",
            str(tmp_path / "p"),
            "--quiet",
            "--signing-key",
            str(key_file(tmp_path)),
        ]
    )
    sitl = build_sitl(args)
    stop = threading.Event()
    th = threading.Thread(target=sitl.serve, args=(stop.is_set,), daemon=True)
    th.start()
    owner, intruder = Gcs(), Gcs()
    try:
        for g in (owner, intruder):
            g.peer = ("127.0.0.1", port)
        sign(owner.mav)
        owner.send(owner.mav.heartbeat_encode(6, 8, 0, 0, 0))
        owner.wait_type("HEARTBEAT", 3.0)
        intruder.send(intruder.mav.heartbeat_encode(6, 8, 0, 0, 0))  # unsigned
        time.sleep(0.3)  # let the intruder's datagram be processed before looking
        owner.pending.clear()
        owner.wait_type("ATTITUDE", 2.0)  # telemetry still comes to the owner
        assert intruder.poll(0.3) == [] and sitl.ep.count.rx_unsigned >= 1
    finally:
        stop.set()
        th.join(5)
        sitl.t.close()
        owner.close()
        intruder.close()
