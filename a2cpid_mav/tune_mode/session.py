"""The tune-mode session: watch the autopilot's rate loops, adapt their gains, always restore them.

1. Wait for the vehicle; read the nine ATC_RAT_*_{P,I,D} and GCS_PID_MASK; refuse to start while
   ``tune.backup_dir`` holds an unfinished tune backup of this vehicle (:mod:`.restore`); write the
   backup file before anything changes; enable PID_TUNING on all axes; ask for ATTITUDE, PID_TUNING and
   ATTITUDE_TARGET at ``tune.rate_hz``.
2. Once the vehicle is armed, in whatever mode the pilot chose, one learner step per PID_TUNING frame
   (stamped with the newest ATTITUDE time); a write round of bounded gain changes at most
   ``tune.write_rate_hz`` times per second of vehicle time, each PARAM_SET confirmed by its echo.
3. Stop on the duration, a stop request (SIGINT / SIGTERM), link loss, the pilot (mode change, disarm,
   DO_AUTOTUNE_ENABLE 0) or an abnormality (:mod:`.safety`; also a PARAM_VALUE showing one of the
   nine gains changed by someone else); then restore every original and verify it (retrying while
   the link is down), mark the backup restored, and set the streams asked for back to the vehicle's
   default rates (best effort). After a clean stop the gains that flew last are written to a
   tuned-gains file that ``a2cpid-mav gains push --tuned FILE`` applies after review.
"""

from __future__ import annotations

import contextlib
import enum
import math
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import TextIO

import numpy as np
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from a2cpid_mav.config import Config
from a2cpid_mav.daemon import vehicle_setup
from a2cpid_mav.daemon.status import StatusClock
from a2cpid_mav.errors import A2cpidError
from a2cpid_mav.fileio import make_output_dir, newly_stopped_logs
from a2cpid_mav.gains.backup import (
    TUNE_RESULT,
    Backup,
    BackupParam,
    default_backup_path,
    mark_finished,
    new_stamped_path,
    write_backup,
)
from a2cpid_mav.gains.transaction import ConnectionParamLink
from a2cpid_mav.mavlink.codec import MavMessage
from a2cpid_mav.mavlink.connection import Connection, StopRequestedError
from a2cpid_mav.mavlink.exchange import RetryPolicy
from a2cpid_mav.mavlink.intake import TelemetryIntake
from a2cpid_mav.mavlink.link import LinkEventKind, LinkMonitor
from a2cpid_mav.mavlink.messages import companion_heartbeat
from a2cpid_mav.mavlink.params import decode_param_name
from a2cpid_mav.mavlink.telemetry import Attitude, Heartbeat, TelemetryGate
from a2cpid_mav.signals import print_or_silence
from a2cpid_mav.tune_mode.guard import PerformanceGuard
from a2cpid_mav.tune_mode.rate_model import RateFrame, gain_params, rate_sample
from a2cpid_mav.tune_mode.restore import (
    param_backup,
    read_originals,
    refuse_unfinished_tune,
    restore_originals,
    write_param_file,
)
from a2cpid_mav.tune_mode.safety import (
    OscillationMonitor,
    attitude_error,
    is_autotune_off,
    pilot_abort,
    rc_switch_abort,
)
from a2cpid_mav.tune_mode.status import tune_status_line
from a2cpid_mav.tune_mode.tuner import RateLoopTuner
from a2cpid_mav.tune_mode.writer import GainWriter

__all__ = ["TuneExit", "TuneSession", "TuneSummary"]

_PID_MASK_ALL = 7
_MAX_GAP_PERIODS = 5.0
_MIN_FRAME_GAP_S = 0.5  # tuning with no complete PID_TUNING frame for this long (or 5 periods) stops
_STREAMS = (mavlink2.MAVLINK_MSG_ID_PID_TUNING, mavlink2.MAVLINK_MSG_ID_ATTITUDE_TARGET)
_RC_RATE_HZ = 10.0  # RC_CHANNELS, for the abort switch: a flip acts within 0.1 s
_SEVERITY = {"info": mavlink2.MAV_SEVERITY_INFO, "warning": mavlink2.MAV_SEVERITY_WARNING}
_BACKUP_DIR = "tune.backup_dir"  # the key that chose where the backups go, named when one cannot be written


class TuneExit(enum.Enum):
    DURATION = "duration reached"
    STOPPED = "stop requested"
    PILOT = "pilot took over"
    LINK_LOST = "link lost"
    ABNORMAL = "abnormality"


@dataclass
class TuneSummary:
    reason: TuneExit | None = None
    detail: str = ""
    steps: int = 0
    writes: int = 0
    backup_path: Path | None = None
    tuned_path: Path | None = None
    restored: bool = False
    originals: dict[str, float] = field(default_factory=dict)
    final_gains: dict[str, float] = field(default_factory=dict)  # on the vehicle just before restoring
    events: list[str] = field(default_factory=list)
    rejected_pid_tuning: int = 0  # PID_TUNING samples with a non-finite field (or an unknown axis)


class TuneSession:
    """One ``run --mode tune`` against the vehicle on ``connection`` (already open)."""

    def __init__(
        self,
        config: Config,
        connection: Connection,
        *,
        duration_s: float | None = None,
        clock: Callable[[], float] = time.monotonic,
        out: TextIO | None = sys.stderr,
    ) -> None:
        self.config = config
        self.tune = config.tune
        self.conn = connection
        self.duration_s = duration_s
        self.clock = clock
        self.out = out
        self.summary = TuneSummary()
        self.monitor = LinkMonitor(config.link.heartbeat_timeout_s, config.link.telemetry_timeout_s)
        self.frame = RateFrame(_PID_MASK_ALL)
        self.oscillation = OscillationMonitor(self.tune)
        self.guard = PerformanceGuard(self.tune)
        self.intake = TelemetryIntake(self.monitor)
        self.link: ConnectionParamLink | None = None
        self.tuner: RateLoopTuner | None = None
        self.writer: GainWriter | None = None
        self._stop: TuneExit | None = None
        self._heartbeat: Heartbeat | None = None
        self._started: Heartbeat | None = None  # the vehicle's state when tuning began
        self._attitude: Attitude | None = None
        self._stopped_logs: set[Path] = set()  # logs whose write failed, told once each
        self._backup: Backup | None = None  # of the originals, as written before the first change
        self._target_rp: tuple[float, float] | None = None
        self._first_ms: int | None = None
        self._stepped_ms: int | None = None
        self._frame_ms: int | None = None  # vehicle time of the last complete frame seen (or of tuning start)
        self._originals: list[BackupParam] = []
        self._streams_hz: dict[int, float] | None = None  # the stream rates asked for, reset at the end

    def request_stop(self) -> None:
        """Finish: restore the originals and return (signal handlers call this)."""
        if self._stop is None:
            self._stop = TuneExit.STOPPED
            self.summary.detail = "stop requested"

    def run(self) -> TuneSummary:
        # An unusable directory is told before anything is read or changed (ConfigError, exit 2).
        directory = make_output_dir(Path(self.tune.backup_dir), "tune.backup_dir")
        try:
            hb = self.conn.wait_heartbeat(
                self.config.link.heartbeat_wait_s,
                observer=self._on_message,
                stop=lambda: self._stop is not None,
                hello=companion_heartbeat(),
            )
        except StopRequestedError:  # Ctrl-C before any vehicle was heard: nothing read or changed
            self.summary.reason = self._stop
            return self.summary
        self.intake.start(hb, self.clock())
        self._heartbeat = hb
        policy = RetryPolicy(0.3, 3)
        # Forwarded: what arrives while a PARAM_SET awaits its echo (the pilot's DO_AUTOTUNE_ENABLE 0,
        # a disarm) reaches the session as if its own loop had read it.
        self.link = ConnectionParamLink(self.conn, policy, forward=self._on_message)
        names = [*gain_params(), "GCS_PID_MASK"]
        self._originals = read_originals(self.link, names)
        self.summary.originals = {p.name: p.value for p in self._originals}
        refuse_unfinished_tune(
            directory,
            hb.sysid,
            self.summary.originals,
            url=self.conn.url,
            log=lambda line: self._event(f"a2cpid tune: {line}"),
        )
        self.summary.backup_path = path = default_backup_path(directory, hb.sysid, "tune")
        self._backup = param_backup(
            self._originals,
            sysid=hb.sysid,
            compid=hb.compid,
            url=self.conn.url,
            reason="tune",
            finished=False,  # until the restore is verified
        )
        write_backup(path, self._backup, what=_BACKUP_DIR)
        self._event(f"a2cpid tune: original gains backed up to {path}")
        try:
            self._set_up()
            self._loop()
        finally:
            self._finish()
        return self.summary

    # -- set-up and loop -------------------------------------------------------------------------

    def _set_up(self) -> None:
        assert self.link is not None
        originals = self.summary.originals
        if int(originals["GCS_PID_MASK"]) & _PID_MASK_ALL != _PID_MASK_ALL:
            mask = float(int(originals["GCS_PID_MASK"]) | _PID_MASK_ALL)
            self.link.set("GCS_PID_MASK", mask, self._type("GCS_PID_MASK"))
        streams_hz = {msg_id: self.tune.rate_hz for msg_id in _STREAMS}
        if self.tune.abort_rc_channel:
            streams_hz[mavlink2.MAVLINK_MSG_ID_RC_CHANNELS] = _RC_RATE_HZ
        self._streams_hz = streams_hz  # set first: a request that fails part way has changed some
        vehicle_setup.request_streams(self.conn, self.tune.rate_hz, self._on_message, streams_hz)
        gains = np.array([[originals[n] for n in gain_params()[3 * a : 3 * a + 3]] for a in range(3)])
        self.tuner = RateLoopTuner(gains, self.tune, seed=self.config.learner.seed)
        self.writer = GainWriter({n: originals[n] for n in gain_params()}, self.tune)

    def _loop(self) -> None:
        next_heartbeat = self.clock()
        status = StatusClock(self.config.logging.status_interval_s, next_heartbeat, self.summary.steps)
        while self._stop is None:
            now = self.clock()
            if now >= next_heartbeat:
                self.conn.send(companion_heartbeat())
                next_heartbeat = now + 1.0
            rate_hz = status.due(now, self.summary.steps)
            if rate_hz is not None:
                self._print(tune_status_line(rate_hz, self.summary.steps, self.summary.writes, self.guard))
            for event in self.monitor.update(now, self.conn.transport.send_error):
                if event.kind is LinkEventKind.LOST:
                    self._abort(TuneExit.LINK_LOST, event.detail)
            for msg in self.conn.poll(0.02):
                self._on_message(msg)
            if self._stop is None and self._started is not None and self.frame.complete:
                self._step()
            self._check_duration()
            self._check_tlog()

    def _check_tlog(self) -> None:
        """A .tlog that could no longer be written (a full disk) is told once; the tuning goes on."""
        for why in newly_stopped_logs((self.conn.tlog,), self._stopped_logs):
            self._event(f"a2cpid tune: {why}; tuning on without it", "warning")

    @property
    def gate(self) -> TelemetryGate | None:
        """The vehicle's telemetry gate (None until its heartbeat was heard)."""
        return self.intake.gate

    def _on_message(self, msg: MavMessage) -> None:
        gate = self.gate
        if gate is None:
            return
        if is_autotune_off(msg, self.conn.codec.source_system, self.conn.codec.source_component):
            self._ack(msg)
            self._abort(TuneExit.PILOT, "DO_AUTOTUNE_ENABLE 0 received")
            return
        if msg.get_srcSystem() != gate.target_system:
            return
        accepted = self.intake.offer(msg, self.clock())
        if isinstance(accepted, Heartbeat):
            self._on_heartbeat(accepted)
        elif isinstance(accepted, Attitude):
            self._attitude = accepted
            if self._first_ms is None:
                self._first_ms = accepted.time_boot_ms
            if self._started is not None:
                self._check_attitude(accepted)
        elif msg.get_msgId() == mavlink2.MAVLINK_MSG_ID_RC_CHANNELS:
            switch = rc_switch_abort(msg, self.tune.abort_rc_channel, self.tune.abort_rc_pwm_us)
            if switch is not None:
                self._abort(TuneExit.PILOT, switch)
        elif msg.get_msgId() == mavlink2.MAVLINK_MSG_ID_ATTITUDE_TARGET:
            self._target_rp = _quaternion_roll_pitch(tuple(float(q) for q in msg.q))
        elif msg.get_msgId() == mavlink2.MAVLINK_MSG_ID_PID_TUNING:
            rate = rate_sample(msg)
            if rate is None:
                self.summary.rejected_pid_tuning += 1
            else:
                self.frame.offer(rate)
                if self._started is not None and self.frame.complete and self._attitude is not None:
                    # Seen, if not yet stepped on: a write awaiting its echo holds the steps up, not the
                    # frames, and a lost echo or two must not read as PID_TUNING gone.
                    self._frame_ms = self._attitude.time_boot_ms
        elif msg.get_msgId() == mavlink2.MAVLINK_MSG_ID_PARAM_VALUE:
            self._check_param_value(msg)

    def _check_param_value(self, msg: MavMessage) -> None:
        """A gain changed by someone else (a ground station) while tuning: the guard, the step limit and
        the tuned-gains file would all go by values that are not flying. Watched from the set-up until
        the stop; the restore's own echoes and reads come after it."""
        gate = self.gate
        if self.writer is None or self._stop is not None or gate is None:
            return
        if gate.target_component not in (0, msg.get_srcComponent()):
            return
        reason = self.writer.foreign_change(decode_param_name(msg.param_id), float(msg.param_value))
        if reason is not None:
            self._abort(TuneExit.ABNORMAL, reason)

    def _on_heartbeat(self, hb: Heartbeat) -> None:
        self._heartbeat = hb
        if self._started is None:
            if hb.armed and self.tuner is not None:
                self._started = hb
                mode = vehicle_setup.mode_name(hb.custom_mode)
                self._event(f"a2cpid tune: vehicle armed in mode {mode}; tuning")
            return
        reason = pilot_abort(self._started, hb)
        if reason is not None:
            self._abort(TuneExit.PILOT, reason)

    def _check_attitude(self, att: Attitude) -> None:
        """The in-flight checks that must not wait for PID_TUNING: the attitude error, and PID_TUNING
        itself (stopped, or NaN on an axis, it would otherwise leave the written gains unwatched)."""
        if self._frame_ms is None:
            self._frame_ms = att.time_boot_ms  # tuning started: frames are due from now
        gap_s = (att.time_boot_ms - self._frame_ms) / 1000.0
        if gap_s > max(_MIN_FRAME_GAP_S, _MAX_GAP_PERIODS / self.tune.rate_hz):
            self._abort(TuneExit.ABNORMAL, f"no complete, finite PID_TUNING frame for {gap_s:.1f} s")
            return
        if self._target_rp is not None:
            reason = attitude_error(
                att.roll_rad, att.pitch_rad, *self._target_rp, self.tune.max_attitude_error_rad
            )
            if reason is not None:
                self._abort(TuneExit.ABNORMAL, reason)

    def _step(self) -> None:
        att = self._attitude
        assert self.tuner is not None and self.writer is not None
        samples = self.frame.take()
        if att is None or att.time_boot_ms == self._stepped_ms:
            return  # a resent frame (same vehicle time): nothing new happened
        period_s = 1.0 / self.tune.rate_hz
        dt_s = period_s if self._stepped_ms is None else (att.time_boot_ms - self._stepped_ms) / 1000.0
        self._stepped_ms = self._frame_ms = att.time_boot_ms
        if dt_s <= 0.0:
            return
        if dt_s > _MAX_GAP_PERIODS * period_s:
            self.tuner.reset_loop()
            self.oscillation.reset()
            dt_s = period_s
        errors = np.array([s.error_rad_s for s in samples])
        reason = self.oscillation.update(errors, dt_s)  # the attitude error: on every ATTITUDE
        if reason is not None:
            self._abort(TuneExit.ABNORMAL, reason)
            return
        step = self.tuner.step(samples, dt_s)
        self.summary.steps += 1
        if not step.finite:
            self._abort(TuneExit.ABNORMAL, "non-finite learner state or gains")
            return
        desired = np.array([s.desired_rad_s for s in samples])
        for verdict in self.guard.update(errors, desired, dt_s, self.writer.at_originals()):
            self._event(f"a2cpid tune: {verdict}")
        now_s = att.time_boot_ms / 1000.0
        if self.writer.due(now_s):
            # Blend within the band: a proposal far below it would otherwise stay clipped at its edge.
            proposal = self.guard.blend(self.writer.clamp(step.gains), self.tuner.originals)
            self._write(self.writer.plan(proposal, now_s))

    def _write(self, sets: list[tuple[str, float]]) -> None:
        """Set one write round, each confirmed; stop at the first failure or stop request (a message
        forwarded during a set, e.g. the pilot's abort, may have asked for it)."""
        assert self.link is not None and self.writer is not None
        for name, value in sets:
            if self._stop is not None:
                return
            self.writer.sending(name, value)
            try:
                pv = self.link.set(name, value, self._type(name))
            except A2cpidError as err:
                self._abort(TuneExit.ABNORMAL, f"set {name} not confirmed: {err}")
                return
            self.writer.confirmed(name, pv.value)
            self.summary.writes += 1
            if self._stop is not None:
                return

    def _check_duration(self) -> None:
        if self.duration_s is None or self._attitude is None or self._first_ms is None:
            return
        if (self._attitude.time_boot_ms - self._first_ms) / 1000.0 >= self.duration_s and self._stop is None:
            self._stop = TuneExit.DURATION
            self.summary.detail = f"{self.duration_s:g} s of vehicle time"

    # -- shut-down -------------------------------------------------------------------------------

    def _abort(self, reason: TuneExit, detail: str) -> None:
        if self._stop is None:
            self._stop = reason
            self.summary.detail = detail
            self._event(
                f"a2cpid tune: stopping ({reason.value}: {detail}); restoring the original gains", "warning"
            )

    def _finish(self) -> None:
        self.summary.reason = self._stop
        if self.link is None or not self._originals:
            return
        if self.writer is not None:
            self.summary.final_gains = dict(self.writer.current)
        assert self.summary.backup_path is not None and self._backup is not None
        try:
            restore_originals(
                self.link,
                self._originals,
                timeout_s=self.tune.restore_timeout_s,
                backup_path=self.summary.backup_path,
                log=lambda line: self._event(f"a2cpid tune: {line}"),
            )
            self.summary.restored = True
            self._event("a2cpid tune: original gains restored and verified")
            # The gains are back: the backup is finished (a failure is a warning: it only makes the
            # next session or push ask for a revert).
            mark_finished(self.summary.backup_path, self._backup, self._warn, what=_BACKUP_DIR)
        finally:  # also when the restore could not be confirmed: the streams go back all the same
            self._reset_streams()
        self._write_tuned()

    def _warn(self, text: str) -> None:
        self._event(f"a2cpid tune: {text}", "warning")

    def _reset_streams(self) -> None:
        if self._streams_hz is not None:
            vehicle_setup.reset_streams(self.conn, self._streams_hz, self._warn)

    def _write_tuned(self) -> None:
        clean = self._stop in (TuneExit.DURATION, TuneExit.STOPPED)
        final = self.summary.final_gains
        if not clean or self.summary.writes == 0 or self.gate is None:
            return
        params = [BackupParam(p.name, final[p.name], p.type) for p in self._originals if p.name in final]
        path = new_stamped_path(Path(self.tune.backup_dir), f"tuned-gains-sys{self.gate.target_system}")
        write_param_file(
            path, params, sysid=self.gate.target_system, compid=self.gate.target_component, url=self.conn.url,
            reason=TUNE_RESULT,
        )  # fmt: skip
        self.summary.tuned_path = path
        self._event(
            f"a2cpid tune: tuned gains written to {path}; to keep them after review: "
            f"a2cpid-mav gains push --connect URL --tuned {path}"
        )

    # -- helpers ---------------------------------------------------------------------------------

    def _type(self, name: str) -> int:
        for p in self._originals:
            if p.name == name:
                return p.type
        raise KeyError(name)

    def _ack(self, msg: MavMessage) -> None:
        ack = mavlink2.MAVLink_command_ack_message(
            int(msg.command), mavlink2.MAV_RESULT_ACCEPTED, 0, 0, msg.get_srcSystem(), msg.get_srcComponent()
        )
        with contextlib.suppress(OSError):
            self.conn.send(ack)

    def _print(self, text: str) -> None:
        """One line on ``out`` (if any), stamped with the wall-clock time."""
        if self.out is not None:
            print_or_silence(f"[{time.strftime('%H:%M:%S')}] {text}", self.out)

    def _event(self, text: str, severity: str = "info") -> None:
        self.summary.events.append(text)
        self._print(text)
        if self.conn.target_system is not None:
            with contextlib.suppress(OSError):  # the link may be the very thing that is down
                self.conn.send_text(_SEVERITY[severity], text)


def _quaternion_roll_pitch(q: tuple[float, ...]) -> tuple[float, float]:
    """Roll and pitch [rad] of a unit quaternion (w, x, y, z), ZYX Euler as MAVLink."""
    w, x, y, z = q
    roll = math.atan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
    pitch = math.asin(max(-1.0, min(1.0, 2.0 * (w * y - z * x))))
    return roll, pitch
