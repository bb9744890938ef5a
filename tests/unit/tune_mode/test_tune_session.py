"""TuneSession against an in-memory vehicle (real MAVLink framing): what arrives during a parameter
exchange reaches the session, a gain changed by someone else stops tuning, and an unusable backup
directory is refused before anything is read."""

from __future__ import annotations

import dataclasses
import io
import math
import threading
from pathlib import Path

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from a2cpid_mav.config import Config
from a2cpid_mav.daemon.connect import open_connection
from a2cpid_mav.errors import ConfigError, RollbackFailedError
from a2cpid_mav.transport import memory_pair
from a2cpid_mav.tune_mode import TuneExit, TuneSession
from a2cpid_mav.tune_mode import session as session_module
from a2cpid_mav.tune_mode.rate_model import gain_params

from ..gains.fakes import MemoryVehicle
from .test_tune_parts import DEFAULTS

PARAMS = {**DEFAULTS, "GCS_PID_MASK": 0.0}  # the session first sets the mask: one PARAM_SET before tuning


def _session(vehicle: MemoryVehicle, backup_dir: Path, guard_window_s: float = 3.0) -> TuneSession:
    base = Config()
    config = dataclasses.replace(
        base,
        tune=dataclasses.replace(base.tune, backup_dir=str(backup_dir), guard_window_s=guard_window_s),
        logging=dataclasses.replace(base.logging, tlog=False),
    )
    return TuneSession(config, open_connection(config, None, transport=vehicle.near), out=None)


def _autotune_off(vehicle: MemoryVehicle, _name: str, _value: float) -> bool:
    """The pilot's abort from the ground station, arriving while the set awaits its echo."""
    vehicle.send_from_gcs(
        mavlink2.MAVLink_command_long_message(0, 0, mavlink2.MAV_CMD_DO_AUTOTUNE_ENABLE, 0, *[0.0] * 7)
    )
    return True


def test_the_pilots_abort_during_a_parameter_set_stops_the_session(tmp_path: Path) -> None:
    with MemoryVehicle(PARAMS, on_set=_autotune_off) as vehicle:
        session = _session(vehicle, tmp_path)
        # Without the abort the session waits for the vehicle to arm: stop it after 3 s so that a lost
        # abort fails the test instead of hanging it.
        timer = threading.Timer(3.0, session.request_stop)
        timer.start()
        try:
            summary = session.run()
        finally:
            timer.cancel()
        assert summary.reason is TuneExit.PILOT and "DO_AUTOTUNE_ENABLE 0" in summary.detail
        acks = [m for m in vehicle.vehicle.received if m.get_type() == "COMMAND_ACK"]
        assert [int(m.command) for m in acks][:1] == [mavlink2.MAV_CMD_DO_AUTOTUNE_ENABLE]
        assert summary.restored and vehicle.vehicle.params["GCS_PID_MASK"] == 0.0
        session.conn.close()


def test_an_unusable_backup_dir_is_refused_before_anything_is_read(tmp_path: Path) -> None:
    (tmp_path / "notadir").write_text("")
    with MemoryVehicle(PARAMS) as vehicle:
        session = _session(vehicle, tmp_path / "notadir" / "sub")
        with pytest.raises(ConfigError, match=r"tune\.backup_dir"):
            session.run()
        assert vehicle.vehicle.received == []
        session.conn.close()


def test_a_stop_before_the_vehicle_is_heard_reads_and_changes_nothing(tmp_path: Path) -> None:
    base = Config()
    config = dataclasses.replace(
        base,
        tune=dataclasses.replace(base.tune, backup_dir=str(tmp_path)),
        logging=dataclasses.replace(base.logging, tlog=False),
        link=dataclasses.replace(base.link, heartbeat_wait_s=10.0),
    )
    ours, _ = memory_pair()
    session = TuneSession(config, open_connection(config, None, transport=ours), out=None)
    session.request_stop()  # Ctrl-C while it waits for the vehicle
    summary = session.run()
    assert summary.reason is TuneExit.STOPPED and summary.backup_path is None and summary.writes == 0
    assert session.conn.messages_out == 0
    session.conn.close()


@pytest.mark.parametrize("failure", ["stopped", "nan"])
def test_pid_tuning_that_stops_or_turns_nan_ends_tuning_and_restores(tmp_path: Path, failure: str) -> None:
    # Without PID_TUNING the in-flight checks would have nothing to run on while the written gains stay.
    healthy = threading.Event()
    healthy.set()

    def stream(vehicle: MemoryVehicle, time_boot_ms: int) -> list[mavlink2.MAVLink_message]:
        t_s = time_boot_ms / 1000.0
        messages = [mavlink2.MAVLink_attitude_message(time_boot_ms, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)]
        if healthy.is_set() or failure == "nan":
            desired = 20.0 * math.sin(2.0 * t_s) if healthy.is_set() else math.nan
            messages += [
                mavlink2.MAVLink_pid_tuning_message(axis, desired, 0.8 * desired, 0.0, 0.0, 0.0, 0.0)
                for axis in (1, 2, 3)
            ]
        return messages

    with MemoryVehicle(PARAMS, stream=stream) as vehicle:
        vehicle.armed = True
        session = _session(vehicle, tmp_path)
        session.duration_s = 20.0  # the bound if the failure went unnoticed
        threading.Timer(1.5, healthy.clear).start()
        summary = session.run()
        session.conn.close()
    assert summary.reason is TuneExit.ABNORMAL, summary.detail
    assert "no complete, finite PID_TUNING frame" in summary.detail
    gap_s = float(summary.detail.split(" for ")[1].split(" s")[0])
    assert gap_s < 1.0, "stopped soon after the gap passed its limit (0.5 s at the default rate)"
    assert summary.restored and summary.tuned_path is None
    assert (summary.rejected_pid_tuning > 0) == (failure == "nan")
    assert all(vehicle.vehicle.params[name] == value for name, value in PARAMS.items())


def test_a_write_whose_echo_is_lost_twice_is_no_pid_tuning_gap(tmp_path: Path) -> None:
    # The write waits 0.3 s per lost echo, and no step runs meanwhile: the frames that keep coming
    # are what the PID_TUNING check watches, not the steps (0.6 s of lost echoes read as a 0.6 s gap).
    lost: list[str] = []

    def lose_two_echoes(_vehicle: MemoryVehicle, name: str, _value: float) -> bool:
        if name in gain_params() and len(lost) < 2:
            lost.append(name)
            return False
        return True

    with MemoryVehicle(PARAMS, on_set=lose_two_echoes, stream=lambda _v, ms: _rate_stream(ms)) as vehicle:
        vehicle.armed = True
        session = _session(vehicle, tmp_path, guard_window_s=0.0)
        session.duration_s = 3.0
        summary = session.run()
        session.conn.close()
    assert len(lost) == 2 and lost[0] == lost[1], "the first tuning write lost its first two echoes"
    assert summary.reason is TuneExit.DURATION, summary.detail
    assert summary.writes > 0 and summary.restored


def test_the_streams_go_back_to_the_defaults_also_when_the_restore_fails(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    def restore_fails(*args: object, **kwargs: object) -> None:
        raise RollbackFailedError("ATC_RAT_RLL_P not confirmed (the test's vehicle)")

    monkeypatch.setattr(session_module, "restore_originals", restore_fails)
    with MemoryVehicle(PARAMS) as vehicle:
        session = _session(vehicle, tmp_path)
        threading.Timer(0.5, session.request_stop).start()
        with pytest.raises(RollbackFailedError):
            session.run()
        session.conn.close()
    intervals = [
        (int(m.param1), float(m.param2))
        for m in vehicle.vehicle.received
        if m.get_type() == "COMMAND_LONG" and m.command == mavlink2.MAV_CMD_SET_MESSAGE_INTERVAL
    ]
    asked = {msg_id for msg_id, interval_us in intervals if interval_us > 0}
    assert asked, "the session asked for its streams"
    assert {msg_id for msg_id, interval_us in intervals if interval_us == 0} == asked


def _rate_stream(time_boot_ms: int) -> list[mavlink2.MAVLink_message]:
    """ATTITUDE and a PID_TUNING frame whose achieved rate lags the desired one: the tuner moves gains."""
    desired = 20.0 * math.sin(2.0 * time_boot_ms / 1000.0)
    return [
        mavlink2.MAVLink_attitude_message(time_boot_ms, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0),
        *(
            mavlink2.MAVLink_pid_tuning_message(axis, desired, 0.8 * desired, 0.0, 0.0, 0.0, 0.0)
            for axis in (1, 2, 3)
        ),
    ]


def _param_value(vehicle: MemoryVehicle, name: str) -> mavlink2.MAVLink_message:
    names = list(vehicle.vehicle.params)
    value = vehicle.vehicle.params[name]
    return mavlink2.MAVLink_param_value_message(name.encode(), value, 9, len(names), names.index(name))


def test_a_gain_set_back_by_a_ground_station_mid_tune_stops_tuning_and_restores(tmp_path: Path) -> None:
    moved: list[tuple[str, float]] = []  # (gain, the tuner's value the ground station overwrote)

    def stream(vehicle: MemoryVehicle, time_boot_ms: int) -> list[mavlink2.MAVLink_message]:
        messages = _rate_stream(time_boot_ms)
        params = vehicle.vehicle.params
        changed = [n for n in gain_params() if params[n] != PARAMS[n]]
        if changed and not moved:  # the ground station's PARAM_SET, applied; its echo goes to every output
            moved.append((changed[0], params[changed[0]]))
            params[changed[0]] = PARAMS[changed[0]]
            messages.append(_param_value(vehicle, changed[0]))
        return messages

    with MemoryVehicle(PARAMS, stream=stream) as vehicle:
        vehicle.armed = True
        session = _session(vehicle, tmp_path, guard_window_s=0.0)
        session.duration_s = 20.0  # the bound if the change went unnoticed
        summary = session.run()
        session.conn.close()
    assert moved, "the tuner had changed a gain"
    (name, tuners_value), seen = moved[0], PARAMS[moved[0][0]]
    assert summary.reason is TuneExit.ABNORMAL, summary.detail
    expected = f"the tuner expected {tuners_value:.6g}, the vehicle reports {seen:.6g}"
    assert summary.detail == f"{name} changed by someone else: {expected}"
    assert summary.restored and summary.tuned_path is None, "no tuned-gains file of values that did not fly"
    assert all(vehicle.vehicle.params[n] == pytest.approx(v) for n, v in PARAMS.items())


def test_the_tuners_own_echoes_and_a_ground_stations_reads_do_not_stop_tuning(tmp_path: Path) -> None:
    def stream(vehicle: MemoryVehicle, time_boot_ms: int) -> list[mavlink2.MAVLink_message]:
        messages = _rate_stream(time_boot_ms)
        if time_boot_ms % 300 < 20:  # a ground station reads the gains: the answers reach every output
            messages += [_param_value(vehicle, n) for n in gain_params()]
        return messages

    with MemoryVehicle(PARAMS, stream=stream) as vehicle:
        vehicle.armed = True
        session = _session(vehicle, tmp_path, guard_window_s=0.0)
        session.duration_s = 3.0
        summary = session.run()
        session.conn.close()
    assert summary.reason is TuneExit.DURATION, summary.detail
    assert summary.writes > 0 and summary.restored and summary.tuned_path is not None


@pytest.mark.parametrize("status_interval_s", [0.5, 0.0])
def test_a_status_line_tells_the_tuning_and_the_guard_and_quiet_keeps_the_events(
    tmp_path: Path, status_interval_s: float
) -> None:
    # Before: nothing between "tuning" and the summary, so a session that wrote nothing never said why;
    # and --quiet (status interval 0) silenced every event too.
    base = Config()
    config = dataclasses.replace(
        base,
        tune=dataclasses.replace(base.tune, backup_dir=str(tmp_path), guard_window_s=1.0),
        logging=dataclasses.replace(base.logging, tlog=False, status_interval_s=status_interval_s),
    )
    out = io.StringIO()
    with MemoryVehicle(PARAMS, stream=lambda _v, ms: _rate_stream(ms)) as vehicle:
        vehicle.armed = True
        session = TuneSession(config, open_connection(config, None, transport=vehicle.near), out=out)
        session.duration_s = 2.5
        session.run()
        session.conn.close()
    lines = out.getvalue().splitlines()
    status = [line for line in lines if "] tuning " in line]
    assert any("original gains backed up to" in line for line in lines)
    if status_interval_s == 0.0:
        assert status == []
        return
    assert len(status) >= 3, lines
    assert " Hz  steps " in status[-1] and " gain writes " in status[-1]
    for axis in ("roll", "pitch", "yaw"):  # a baseline after the first 1 s window, then trusted
        assert f"{axis} held, no baseline (windows: 0 originals, 0 better, 0 worse, 0 quiet)" in status[0]
        assert f"{axis} trust 1.00 (windows: 1 originals, " in status[-1]
