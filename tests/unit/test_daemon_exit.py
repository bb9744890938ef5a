"""On the way out the daemon undoes its set-up of the vehicle: GUID_OPTIONS back to what it was if the
run changed it (rates mode sets bit 3, raw thrust), streams back to the defaults; also after a set-up
that failed part way. When the link is already known to be lost it skips both at once with one warning,
so a dead link does not delay the exit."""

from __future__ import annotations

import dataclasses
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from a2cpid_mav.config import Config
from a2cpid_mav.daemon import Daemon, RunOptions, RunSummary, vehicle_setup
from a2cpid_mav.daemon.records import Phase
from a2cpid_mav.errors import CommandError, ParamError
from a2cpid_mav.mavlink.codec import Codec, MavMessage
from a2cpid_mav.mavlink.connection import Connection
from a2cpid_mav.mavlink.link import LinkState

from .gains.fakes import MemoryVehicle

ORIGINAL = 1.0  # a GUID_OPTIONS with another bit set: it is restored exactly, not just bit 3 cleared
RAW_THRUST = ORIGINAL + vehicle_setup.GUID_OPTIONS_RAW_THRUST


def _attitude(_vehicle: MemoryVehicle, time_boot_ms: int) -> list[MavMessage]:
    return [mavlink2.MAVLink_attitude_message(time_boot_ms, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)]


def _rates_config(*, arm: bool = False) -> Config:
    config = Config()
    return dataclasses.replace(
        config,
        control=dataclasses.replace(config.control, mode="rates"),
        flight=dataclasses.replace(config.flight, raw_thrust=True, take_control=arm, arm=arm),
        logging=dataclasses.replace(config.logging, status_interval_s=0.0),
    )


@contextmanager
def _streaming_vehicle() -> Iterator[MemoryVehicle]:
    with MemoryVehicle({"GUID_OPTIONS": ORIGINAL}, stream=_attitude) as vehicle:
        yield vehicle


class _Run:
    """``daemon.run()`` in a thread."""

    def __init__(self, daemon: Daemon) -> None:
        self.daemon = daemon
        self.summary: RunSummary | None = None
        self._thread = threading.Thread(target=self._target, daemon=True)
        self._thread.start()

    def _target(self) -> None:
        self.summary = self.daemon.run()

    def wait_for_link(self, state: LinkState, timeout_s: float = 5.0) -> None:
        deadline = time.monotonic() + timeout_s
        while self.daemon.monitor.state is not state:
            assert time.monotonic() < deadline, f"link never {state.value}"
            time.sleep(0.01)

    def stop(self) -> RunSummary:
        self.daemon.request_stop()
        self._thread.join(10.0)
        assert self.summary is not None
        return self.summary


def _warnings(summary: RunSummary) -> list[str]:
    return [e.text for e in summary.events if "not reset" in e.text or "not restored" in e.text]


def test_guid_options_goes_back_to_what_it_was_when_the_daemon_stops() -> None:
    with _streaming_vehicle() as vehicle:
        run = _Run(Daemon(_rates_config(), Connection(vehicle.near, Codec(1, 191)), RunOptions(), out=None))
        run.wait_for_link(LinkState.UP)
        assert vehicle.vehicle.params["GUID_OPTIONS"] == RAW_THRUST, "bit 3 set, the other bits kept"
        summary = run.stop()
        assert vehicle.vehicle.params["GUID_OPTIONS"] == ORIGINAL
    assert [value for name, value in vehicle.sets if name == "GUID_OPTIONS"] == [RAW_THRUST, ORIGINAL]
    assert _warnings(summary) == []


def test_guid_options_already_set_is_left_alone() -> None:
    with MemoryVehicle({"GUID_OPTIONS": RAW_THRUST}, stream=_attitude) as vehicle:
        run = _Run(Daemon(_rates_config(), Connection(vehicle.near, Codec(1, 191)), RunOptions(), out=None))
        run.wait_for_link(LinkState.UP)
        run.stop()
    assert vehicle.sets == [], "not changed by this run, so not restored either"


def test_a_set_up_that_fails_after_guid_options_was_set_restores_it(monkeypatch: pytest.MonkeyPatch) -> None:
    def refuse(conn: Connection, observer: object) -> None:
        raise CommandError("COMPONENT_ARM_DISARM refused (MAV_RESULT_DENIED)")

    monkeypatch.setattr(vehicle_setup, "arm", refuse)
    with _streaming_vehicle() as vehicle:
        daemon = Daemon(
            _rates_config(arm=True), Connection(vehicle.near, Codec(1, 191)), RunOptions(), out=None
        )
        with pytest.raises(CommandError, match="refused"):
            daemon.run()
        assert vehicle.vehicle.params["GUID_OPTIONS"] == ORIGINAL


def test_a_raw_thrust_set_whose_echo_is_lost_is_still_undone() -> None:
    # The vehicle applies the set but every echo is lost: the start-up fails, and the value the
    # vehicle may now hold (it does) is set back all the same.
    def lose_the_echo(vehicle: MemoryVehicle, name: str, value: float) -> bool:
        if name == "GUID_OPTIONS" and value == RAW_THRUST:
            vehicle.vehicle.params[name] = value
            return False
        return True

    with MemoryVehicle({"GUID_OPTIONS": ORIGINAL}, on_set=lose_the_echo, stream=_attitude) as vehicle:
        daemon = Daemon(_rates_config(), Connection(vehicle.near, Codec(1, 191)), RunOptions(), out=None)
        with pytest.raises(ParamError, match="not confirmed"):
            daemon.run()
        assert vehicle.vehicle.params["GUID_OPTIONS"] == ORIGINAL


def test_with_the_link_known_lost_the_exit_skips_the_resets_at_once_with_one_warning() -> None:
    with _streaming_vehicle() as vehicle:
        run = _Run(Daemon(_rates_config(), Connection(vehicle.near, Codec(1, 191)), RunOptions(), out=None))
        run.wait_for_link(LinkState.UP)
    # The vehicle has fallen silent: it never answers again.
    run.wait_for_link(LinkState.LOST)
    started = time.monotonic()
    summary = run.stop()
    assert time.monotonic() - started < 0.4, "a reset that waits for an answer takes up to 1 s"
    (warning,) = _warnings(summary)
    assert "the link is lost" in warning
    assert "GUID_OPTIONS not restored to 1" in warning and "stream rates not reset" in warning
    assert vehicle.vehicle.params["GUID_OPTIONS"] == RAW_THRUST


@pytest.mark.parametrize(
    ("learn", "said"), [(True, r"control steps$"), (False, r"control steps \(learning off\)$")]
)
def test_the_stop_says_how_many_control_steps_and_whether_it_learned(learn: bool, said: str) -> None:
    """Without a state file there is no other count to give; with --no-learn nothing was learned."""
    import re

    with _streaming_vehicle() as vehicle:
        options = RunOptions(learn=learn)
        run = _Run(Daemon(_rates_config(), Connection(vehicle.near, Codec(1, 191)), options, out=None))
        run.wait_for_link(LinkState.UP)
        summary = run.stop()
    (stop,) = [e.text for e in summary.events if "stopped after" in e.text]
    assert re.search(rf"^a2cpid: stopped after \d+ {said}", stop), stop


def test_a_hand_back_to_a_vehicle_whose_link_is_lost_does_not_wait_out_every_resend() -> None:
    """A vehicle lost while flying in our mode: on the way out the hand-back mode switch is still sent
    (the vehicle may hear us without being heard), but a few quick tries, not the 4 s of resends."""
    with _streaming_vehicle() as vehicle:
        run = _Run(
            Daemon(_rates_config(arm=True), Connection(vehicle.near, Codec(1, 191)), RunOptions(), out=None)
        )
        run.wait_for_link(LinkState.UP)
        deadline = time.monotonic() + 5.0
        while run.daemon.phase is not Phase.ACTIVE:
            assert time.monotonic() < deadline, "never took control"
            time.sleep(0.01)
    run.wait_for_link(LinkState.LOST)
    started = time.monotonic()
    summary = run.stop()
    assert time.monotonic() - started < 1.6, "the full resends of a mode switch take 4 s"
    said = [e.text for e in summary.events]
    assert any(text.startswith("a2cpid: handing back: daemon stopping") for text in said), said
    assert any(text.startswith("a2cpid: could not switch to ALT_HOLD") for text in said), said
