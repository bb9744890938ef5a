"""The daemon's main loop: telemetry in, A2CPID, command out, with hand-back, link loss and persistence.

One control step runs for each new ATTITUDE sample (the vehicle streams it at the control rate), with
the newest LOCAL_POSITION_NED if it is no older than ``safety.max_telemetry_age_s`` on the vehicle's
clock; so the loop follows the vehicle's time, in real time and in lock-step alike. The daemon commands
only while the link is up, the vehicle is armed and in ``flight.vehicle_mode``, and it has not handed
control back. It hands back (stops commanding, freezes learning) when the pilot or a ground station
changes the mode or disarms, and also switches to ``flight.handback_mode`` when the attitude error
passes its limit or the daemon stops. After a hand-back it takes control again only when the pilot
leaves the mode and selects it again. Every event is printed and sent as STATUSTEXT.
"""

from __future__ import annotations

import contextlib
import gc
import math
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import TextIO

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from a2cpid_mav.config import Config
from a2cpid_mav.control.controller import A2CPIDController
from a2cpid_mav.daemon import vehicle_setup
from a2cpid_mav.daemon.actuation import Actuation, FullScales
from a2cpid_mav.daemon.connect import new_log_path
from a2cpid_mav.daemon.frames import YawUnwrapper, vehicle_state
from a2cpid_mav.daemon.period import SLOW_TELEMETRY_GAPS, ControlPeriod
from a2cpid_mav.daemon.persistence import StateSaver, read_state_file
from a2cpid_mav.daemon.records import DaemonEvent, DaemonExit, Phase, RunOptions, RunSummary
from a2cpid_mav.daemon.status import StatusClock, StatusFigures, status_line
from a2cpid_mav.daemon.steplog import StepLog
from a2cpid_mav.daemon.telemetry_age import TelemetryAge
from a2cpid_mav.daemon.vehicle_mode import VehicleMode
from a2cpid_mav.errors import A2cpidError, CommandRefusedError, ConfigError
from a2cpid_mav.fileio import make_output_dir, newly_stopped_logs
from a2cpid_mav.mavlink.codec import MavMessage
from a2cpid_mav.mavlink.connection import Connection, StopRequestedError
from a2cpid_mav.mavlink.intake import TelemetryIntake
from a2cpid_mav.mavlink.link import LinkEventKind, LinkMonitor, LinkQuality, LinkState
from a2cpid_mav.mavlink.messages import companion_heartbeat, do_set_mode
from a2cpid_mav.mavlink.telemetry import Attitude, Heartbeat, LocalPositionNed, TelemetryGate
from a2cpid_mav.signals import print_or_silence
from a2cpid_mav.state_file import restore

__all__ = ["Daemon"]

_SEVERITY = {"info": mavlink2.MAV_SEVERITY_INFO, "warning": mavlink2.MAV_SEVERITY_WARNING}
_GC_EVERY_STEPS = 100  # garbage collection runs right after every 100th command went out
_MODE_RETRY_S = 1.0  # a failed hand-back mode switch is tried again this often while it still matters
# A hand-back mode that needs a position estimate, and the one a vehicle that refuses it gets instead
# (for RTL, LAND, as ArduCopter's own failsafes fall back to).
_HANDBACK_FALLBACK = {"LOITER": "ALT_HOLD", "RTL": "LAND"}
_MIN_REBOOT_S = 2.0  # two restarts closer than this are two vehicles, not a reboot


class Daemon:
    """Runs A2CPID against one vehicle over one :class:`Connection` (already open)."""

    def __init__(
        self,
        config: Config,
        connection: Connection,
        options: RunOptions,
        *,
        clock: Callable[[], float] = time.monotonic,
        out: TextIO | None = sys.stderr,
    ) -> None:
        self.config = config.for_mode()
        self.conn = connection
        self.options = options
        self.clock = clock
        self.out = out
        self.controller = A2CPIDController(self.config)
        self.controller.learning = self.controller.learning and options.learn
        self._resumed_from: str | None = None  # said once the vehicle is heard
        self._stopped_logs: set[Path] = set()  # logs whose write failed, told once each
        if options.state_path is not None:
            state = read_state_file(options.state_path, writable=self.controller.learning)
            if state is not None:
                restore(self.controller, state, source=str(options.state_path))
                self._resumed_from = f"{options.state_path} ({state.steps} control steps flown)"
        cfg = self.config
        self.actuation = Actuation(cfg.control.mode, cfg.vehicle, FullScales.from_config(cfg.vehicle))
        self.period = ControlPeriod(cfg, self.controller, self.actuation)
        self.monitor = LinkMonitor(cfg.link.heartbeat_timeout_s, cfg.link.telemetry_timeout_s)
        self.quality = LinkQuality(cfg.safety.max_packet_loss)
        self.intake = TelemetryIntake(self.monitor, self.quality)
        self.phase = Phase.WAITING
        self.summary = RunSummary()
        self._unwrap = YawUnwrapper()
        self._attitude_age = TelemetryAge()
        self._last_command: MavMessage | None = None
        self._last_command_s = 0.0  # when it was sent, on our clock
        self._late_since_s: float | None = None  # arrival of the first of the late samples in a row
        self._last_restart_s: float | None = None  # when the vehicle last restarted, on our clock
        self._attitude: Attitude | None = None
        self._attitude_arrival_s = 0.0
        self._stepped_ms: int | None = None
        self._position: LocalPositionNed | None = None
        self.mode_state = VehicleMode(vehicle_setup.ARDUCOPTER_MODES[cfg.flight.vehicle_mode])
        self._mode_retry_at_s: float | None = None  # a hand-back mode switch still to be made
        self._guid_options_before: float | None = None  # set back on the way out if this run changed it
        self._first_telemetry_ms: int | None = None  # of the vehicle's current boot
        self._earlier_boots_s = 0.0  # vehicle time flown before its last restart, for --duration
        self._lost_while_flying = False  # the link was lost while we flew: resume on the same origin
        self._stop: DaemonExit | None = None
        self._saver = StateSaver(options.state_path)
        self._interval_latency_us: list[float] = []
        # The status line's interval (a stall of ours lengthens it): restarted when the loop starts.
        self._status_clock = StatusClock(self.config.logging.status_interval_s, 0.0, 0)

    # -- public ----------------------------------------------------------------------------------

    def request_stop(self) -> None:
        """Ask the loop to finish (signal handlers call this); it hands back, saves and returns."""
        self._stop = DaemonExit.STOPPED

    def run(self) -> RunSummary:
        cfg = self.config
        start_s = self.clock()
        try:
            hb = self.conn.wait_heartbeat(
                cfg.link.heartbeat_wait_s,
                observer=self._on_message,
                stop=lambda: self._stop is not None,
                hello=companion_heartbeat(),
            )
        except StopRequestedError:
            self._event("a2cpid: stopped before any vehicle was heard")
            self.summary.reason = self._stop
            return self.summary
        self.intake.start(hb, self.clock())
        self._on_heartbeat(hb)
        self._open_logs()
        self._event(
            f"a2cpid: vehicle {hb.sysid}/{hb.compid}; {cfg.control.mode} mode, {cfg.control.rate_hz:g} Hz"
        )
        if self._resumed_from is not None:
            self._event(f"a2cpid: learner resumed from {self._resumed_from}")
        try:  # a set-up that fails part way is undone too (e.g. arming refused after GUID_OPTIONS was set)
            self._set_up_vehicle()
            self._loop(start_s)
        finally:
            self._finish()
        self.summary.reason = self._stop
        return self.summary

    def _loop(self, start_s: float) -> None:
        cfg = self.config
        next_heartbeat = self.clock()
        # The first status line comes one interval in: its rate is then measured over a whole interval.
        self._status_clock = StatusClock(cfg.logging.status_interval_s, next_heartbeat, self.summary.steps)
        next_save = self.clock() + cfg.persistence.save_interval_s
        # Collections run between control steps, never inside one: everything made before the loop is
        # frozen out of the collector (not collected first: a full collection of a process that has
        # imported numpy and pymavlink takes tens of milliseconds) and automatic collection is off
        # while the loop runs. Unfrozen again at the end, so what was garbage then is freed later.
        gc_was_enabled = gc.isenabled()
        gc.freeze()
        gc.disable()
        try:
            while self._stop is None:
                now = self.clock()
                if now >= next_heartbeat:
                    self.conn.send(companion_heartbeat())
                    next_heartbeat = now + 1.0
                # Before the status line, which shows the link state as of this update.
                for event in self.monitor.update(now, self.conn.transport.send_error):
                    self._on_link_event(event.kind, event.detail)
                rate_hz = self._status_clock.due(now, self.summary.steps)
                if rate_hz is not None:
                    self._print_status(rate_hz)
                if now >= next_save:
                    self._save_state()
                    next_save = now + cfg.persistence.save_interval_s
                self._check_quality()
                self._check_logs()
                self._retry_mode_switch(now)
                wait = max(0.0, min(next_heartbeat, self._status_clock.next_s) - now)
                for msg in self.conn.poll(min(wait, 0.05)):
                    self._on_message(msg)
                attitude = self._attitude
                if (
                    self.phase is Phase.ACTIVE
                    and attitude is not None
                    and attitude.time_boot_ms != self._stepped_ms
                ):
                    self._control_step()
                self._check_duration(start_s)
        finally:
            gc.unfreeze()
            if gc_was_enabled:
                gc.enable()

    # -- start-up and shut-down ------------------------------------------------------------------

    def _open_logs(self) -> None:
        log_dir = self.options.log_dir
        if log_dir is None or not self.config.logging.step_log:
            return
        make_output_dir(log_dir, "log directory")
        path = new_log_path(log_dir, "steps", ".csv")
        try:
            self.period.step_log = StepLog(path, self.controller.static_gains)
        except OSError as err:  # before the flight: refused like any other unusable output
            raise ConfigError(
                f"log directory {log_dir}: cannot write {path.name}: {err.strerror or err}"
            ) from None
        self.summary.step_log_path = path

    def _set_up_vehicle(self) -> None:
        """Streams, full scales, then (if asked) our mode and arming; a stop asked meanwhile (Ctrl-C
        during start-up) ends the set-up before the next change to the vehicle, and never arms it."""
        cfg = self.config
        observer = self._on_message
        vehicle_setup.request_streams(self.conn, cfg.control.rate_hz, observer, self.options.stream_rates_hz)
        if self._stop is not None:
            return
        if cfg.vehicle.read_full_scales and cfg.control.mode == "torque":
            scales, from_vehicle = vehicle_setup.read_full_scales(self.conn, self.actuation.scales, observer)
            self.actuation.scales = scales
            self._event(
                f"a2cpid: actuator full scales {'from the vehicle' if from_vehicle else 'from config'}"
            )
        if cfg.control.mode == "rates" and cfg.flight.raw_thrust:
            before = vehicle_setup.guid_options_to_change(self.conn, observer)
            if before is not None and self._stop is None:  # a stop asked during the read changes nothing
                self._guid_options_before = before  # first: a set whose echo is lost may still be made
                vehicle_setup.set_raw_thrust(self.conn, before, observer)
        # An accepted COMMAND_ACK means the change is made: waiting for the next 1 Hz heartbeat to show
        # it would cost up to a second (a lock-step vehicle stands still all that time).
        modes = self.mode_state
        if cfg.flight.take_control and not modes.in_our_mode and self._stop is None:
            vehicle_setup.set_mode(self.conn, cfg.flight.vehicle_mode, observer)
            modes.mode = modes.our_mode
        if cfg.flight.arm and not modes.armed and self._stop is None:
            vehicle_setup.arm(self.conn, observer)
            modes.armed = True
        self._update_phase()

    def _finish(self) -> None:
        """Hand back, undo the set-up (at once when the link is known to be lost: a dead link must not
        delay the exit) and save the learner state; also after a set-up that failed part way."""
        try:
            if self._holds_vehicle():
                self._hand_back("daemon stopping", switch_mode=True)
            vehicle_setup.undo_set_up(
                self.conn,
                self.options.stream_rates_hz,
                self._guid_options_before,
                lambda text: self._event(f"a2cpid: {text}", "warning"),
                link_lost=self.monitor.state is LinkState.LOST,
            )
            self._report_save_failure(self._saver.save_last(self.controller).failed)
            self._report_save_failure(self._saver.close())
            self.summary.state_saves = self._saver.saved
        finally:
            if self.period.step_log is not None:
                self.period.step_log.close()
        self._check_logs()  # its last rows, flushed on closing, may be what failed
        if failed := self.conn.transport.send_failures:
            self._event(
                f"a2cpid: {failed} sends to the vehicle failed, the last with {self.conn.last_send_error}",
                "warning",
            )
        self.summary.total_steps = self.controller.steps
        if not self.controller.learning:  # --no-learn, learner.learn or learner.dynamic_gains off
            learner = " (learning off)"
        elif self._resumed_from is not None:
            learner = f" ({self.controller.steps} in all, with those of the state file)"
        else:
            learner = ""
        self._event(f"a2cpid: stopped after {self.summary.steps} control steps{learner}")

    def _check_duration(self, start_s: float) -> None:
        duration = self.options.duration_s
        if duration is None:
            return
        vehicle_elapsed = self._earlier_boots_s + self._this_boot_s()
        wall_elapsed = self.clock() - start_s
        if vehicle_elapsed >= duration:
            self._stop = DaemonExit.DURATION
        elif wall_elapsed >= duration + self.config.link.heartbeat_wait_s:
            # The wall bound only ends a run whose vehicle clock stopped short of the duration: lost
            # while we fly it (or its link is), else a lock-step vehicle nobody commands.
            flying = self.phase in (Phase.ACTIVE, Phase.LINK_LOST)
            self._stop = DaemonExit.VEHICLE_LOST if flying else DaemonExit.DURATION

    def _this_boot_s(self) -> float:
        """Vehicle time since the first telemetry of its current boot [s]."""
        if self._attitude is None or self._first_telemetry_ms is None:
            return 0.0
        return max(0.0, (self._attitude.time_boot_ms - self._first_telemetry_ms) / 1000.0)

    # -- messages --------------------------------------------------------------------------------

    @property
    def gate(self) -> TelemetryGate | None:
        """The vehicle's telemetry gate (None until its heartbeat was heard)."""
        return self.intake.gate

    def _on_message(self, msg: MavMessage) -> None:
        now = self.clock()
        accepted = self.intake.offer(msg, now)
        if isinstance(accepted, Heartbeat):
            self._on_heartbeat(accepted)
        elif isinstance(accepted, Attitude):
            age_s = 0.0 if self.options.lockstep else self._attitude_age.age_s(accepted.time_boot_ms, now)
            if age_s > self.config.safety.max_telemetry_age_s:
                self._on_late_attitude(now, age_s)
                return
            self._late_since_s = None
            self._attitude = accepted
            self._attitude_arrival_s = now
            if self._first_telemetry_ms is None:
                self._first_telemetry_ms = accepted.time_boot_ms
        elif isinstance(accepted, LocalPositionNed):
            self._position = accepted

    def _on_late_attitude(self, now_s: float, age_s: float) -> None:
        """A sample that arrived late is never acted on, nor is any of a backlog that arrives with it:
        the last command is held for this period (a lock-step vehicle waits for a command to advance
        at all). Late samples that keep arriving for longer than ``link.telemetry_timeout_s`` with no
        sample on time among them (a link that now delays everything; a backlog arrives at once and
        ends with fresh ones) leave no usable telemetry: control is handed back, as the vehicle can
        still be told."""
        self.summary.stale_attitude += 1
        if self._late_since_s is None:
            self._late_since_s = now_s
        late_for_s = now_s - self._late_since_s
        if self.phase is Phase.ACTIVE and late_for_s > self.config.link.telemetry_timeout_s:
            self._hand_back(
                f"telemetry late for {late_for_s:.1f} s (the last {age_s * 1000:.0f} ms behind, limit "
                f"safety.max_telemetry_age_s {self.config.safety.max_telemetry_age_s * 1000:.0f} ms)",
                switch_mode=True,
            )
            return
        self._hold_last_command()

    def _hold_last_command(self) -> None:
        """This period is not acted on: the last command goes out again, if there is one that is not
        stale itself (after a stall of ours, nothing is better than a command from before it)."""
        if self.phase is not Phase.ACTIVE or self._last_command is None:
            return
        period_s = 1.0 / self.config.control.rate_hz
        if self.clock() - self._last_command_s <= self.config.safety.max_telemetry_age_s + period_s:
            self.conn.send(self._last_command)

    def _on_heartbeat(self, hb: Heartbeat) -> None:
        modes = self.mode_state
        modes.observe(hb.custom_mode, hb.armed)
        if not modes.armed_in_our_mode:
            self._mode_retry_at_s = None  # the vehicle is out of the mode nobody commands
            self._lost_while_flying = False  # and the pilot's: a later take-over starts from where it is
        if self.phase is Phase.ACTIVE and not modes.armed_in_our_mode:
            why = "disarmed" if not hb.armed else f"mode changed to {vehicle_setup.mode_name(hb.custom_mode)}"
            self._hand_back(f"pilot took control ({why})", switch_mode=False)
            modes.pilot_took_over()
        self._update_phase()

    def _update_phase(self) -> None:
        if self.phase in (Phase.ACTIVE, Phase.LINK_LOST):
            return
        if self.mode_state.may_take_control and not self.quality.degraded:
            self._activate()

    def _on_link_event(self, kind: LinkEventKind, detail: str) -> None:
        if kind is LinkEventKind.LOST:
            was_active = self.phase is Phase.ACTIVE
            self.phase = Phase.LINK_LOST
            self._event(f"a2cpid: link lost ({detail}); not commanding", "warning")
            if self.options.stop_on_link_loss and self._stop is None:
                self._stop = DaemonExit.VEHICLE_LOST
            if was_active:
                self.controller.reset_loop()
                self._lost_while_flying = True  # still ours: when the link is back, the same origin
        elif kind in (LinkEventKind.RESTART, LinkEventKind.HEARTBEAT_RESUMED, LinkEventKind.UP):
            if kind is LinkEventKind.RESTART:
                if self._two_vehicles(detail):
                    return
                # A new boot: nothing of the old one's arming counts (its next heartbeat says), and its
                # clock starts again (--duration keeps the time flown before).
                self._earlier_boots_s += self._this_boot_s()
                self._first_telemetry_ms = None
                self._lost_while_flying = False  # a new boot: the old origin went with the old one
                self.mode_state.forget()
                self.intake.restart()
                self._unwrap.reset()
                self._attitude_age.reset()
                self._attitude = self._position = None
                self._stepped_ms = None
            if self.phase is Phase.LINK_LOST or kind is LinkEventKind.RESTART:
                self._event(f"a2cpid: link back ({detail}); re-requesting streams")
                self.phase = Phase.HANDED_BACK if self.mode_state.latched else Phase.WAITING
                try:
                    vehicle_setup.request_streams(
                        self.conn,
                        self.config.control.rate_hz,
                        self._on_message,
                        self.options.stream_rates_hz,
                    )
                except A2cpidError as err:
                    self._event(f"a2cpid: stream request failed: {err}", "warning")
                self._update_phase()

    def _two_vehicles(self, detail: str) -> bool:
        """A restart soon after the last one is no reboot (a vehicle takes seconds to boot) but a second
        vehicle with the same ids whose clock is heard between the first's: nothing it says can be
        told from the other's. Control is handed back and the run ends."""
        now = self.clock()
        previous, self._last_restart_s = self._last_restart_s, now
        if previous is None or now - previous > _MIN_REBOOT_S:
            return False
        self._event(f"a2cpid: {detail}, {now - previous:.2f} s after the last restart", "warning")
        # The one flown may still sit in our mode, whatever the other's heartbeats said (a disarmed one
        # reads as the pilot's hand-back, and each "restart" forgets the mode): it is switched out. The
        # switch is sent to each address whose heartbeat shows our mode first, since the exchange below
        # goes to whichever of the two was heard last.
        if self.summary.steps > 0 or self._holds_vehicle():
            self._switch_each_vehicle_in_our_mode()
            self._hand_back("two vehicles with the same ids", switch_mode=True)
        self._stop = DaemonExit.TWO_VEHICLES
        return True

    def _switch_each_vehicle_in_our_mode(self) -> None:
        """DO_SET_MODE to ``flight.handback_mode``, three times, to every vehicle address in our mode."""
        mode = self.config.flight.handback_mode
        system, component = self.conn.target_system, self.conn.target_component
        if mode == "none" or system is None or component is None:
            return
        switch = do_set_mode(system, component, vehicle_setup.ARDUCOPTER_MODES[mode])
        reached = 0
        for _ in range(3):  # no acknowledgement is awaited: each is sent thrice
            reached = self.conn.send_to_vehicles_in_mode(switch, self.mode_state.our_mode)
        if reached:
            self._event(
                f"a2cpid: {mode} sent to the {reached} vehicle address(es) whose heartbeat shows our mode"
            )

    def _check_quality(self) -> None:
        change = self.quality.update()
        if change is None:
            return
        if self.quality.degraded:
            self._event(f"a2cpid: link {change}", "warning")
            if self._holds_vehicle():
                self._hand_back(f"link {change.split(':')[0]}", switch_mode=True)
        else:
            self._event(f"a2cpid: link {change}")
            self._update_phase()

    # -- control ---------------------------------------------------------------------------------

    def _holds_vehicle(self) -> bool:
        """Commanding, or the vehicle is armed in our mode and not handed back: also when the link
        dropped out first, the vehicle then sits in our mode with nobody commanding it, so it must be
        given to the hand-back mode rather than left to its watchdog."""
        return self.phase is Phase.ACTIVE or (
            not self.mode_state.latched and self.mode_state.armed_in_our_mode
        )

    def _activate(self) -> None:
        self.phase = Phase.ACTIVE
        self.mode_state.took_control()
        # Ages count from here: before, a lock-step vehicle's clock stands still while ours runs.
        self._attitude_age.reset()
        self._last_command = None
        self.period.restart(keep_origin=self._lost_while_flying)
        self._lost_while_flying = False
        self._stepped_ms = None
        self._event("a2cpid: taking control")

    def _hand_back(self, reason: str, *, switch_mode: bool) -> None:
        self.phase = Phase.HANDED_BACK
        self._lost_while_flying = False  # the pilot's now: a later take-over starts from where it is
        if self.options.stop_on_handback and self._stop is None:
            self._stop = DaemonExit.HANDED_BACK
        self.mode_state.handed_back()
        self._event(f"a2cpid: handing back: {reason}", "warning")
        if switch_mode and self.config.flight.handback_mode != "none":
            self._switch_to_handback_mode()

    def _retry_mode_switch(self, now_s: float) -> None:
        if self._mode_retry_at_s is not None and now_s >= self._mode_retry_at_s:
            self._switch_to_handback_mode()

    def _switch_to_handback_mode(self) -> None:
        """Set ``flight.handback_mode``; LOITER or RTL, if the vehicle refuses it (no position estimate),
        gives way to ALT_HOLD or LAND at once. Unanswered (a bad link can lose a command and all its
        resends), try again every second until a heartbeat shows the vehicle out of our mode or
        disarmed; refused, not again: the same answer would come, each time with a warning that also
        goes to the ground stations."""
        mode: str = self.config.flight.handback_mode
        try:
            lost = self.monitor.state is LinkState.LOST
            try:
                vehicle_setup.set_mode(self.conn, mode, self._on_message, quick=lost)
            except CommandRefusedError as err:
                if mode not in _HANDBACK_FALLBACK:
                    raise
                fallback = _HANDBACK_FALLBACK[mode]
                self._event(f"a2cpid: {mode} refused ({err}); switching to {fallback} instead", "warning")
                mode = fallback
                vehicle_setup.set_mode(self.conn, mode, self._on_message, quick=lost)
        except CommandRefusedError as err:
            stays = self.config.flight.vehicle_mode
            self._event(f"a2cpid: could not switch to {mode}: {err}; not tried again (in {stays})", "warning")
            self._mode_retry_at_s = None
        except A2cpidError as err:
            self._event(f"a2cpid: could not switch to {mode}: {err}", "warning")
            # A heartbeat during the exchange may show the switch did happen (only its ACK was lost).
            self._mode_retry_at_s = (
                self.clock() + _MODE_RETRY_S if self.mode_state.armed_in_our_mode else None
            )
        else:
            self._mode_retry_at_s = None

    def _control_step(self) -> None:
        att, pos = self._attitude, self._position
        assert att is not None and self.gate is not None
        max_age_s = self.config.safety.max_telemetry_age_s
        if not self.options.lockstep and self.clock() - self._attitude_arrival_s > max_age_s:
            # Held that long before control could use it (a slow set-up, a gap in telemetry): too old
            # to act on; the next sample is (the same one resent, too). A lock-step vehicle stands still
            # until it is commanded, so there its last sample is its state.
            self._attitude = None
            return
        self._stepped_ms = att.time_boot_ms
        max_age_ms = max_age_s * 1000.0
        if pos is None or abs(att.time_boot_ms - pos.time_boot_ms) > max_age_ms:
            self.summary.stale_position += 1
            self._hold_last_command()
            return
        state = vehicle_state(att, pos, self._unwrap)
        msg = self.period.command(state, self.gate.target_system, self.gate.target_component)
        if msg is None:
            error_deg = math.degrees(self.period.attitude_error_rad)
            self._hand_back(f"attitude error {error_deg:.0f} deg over the limit", switch_mode=True)
            return
        self.conn.send(msg)
        self._last_command, self._last_command_s = msg, self.clock()
        latency_us = (self.clock() - self._attitude_arrival_s) * 1e6
        self.period.finish()  # learning and the step log, off the latency path: the command is on its way
        if self.period.gaps_in_a_row == SLOW_TELEMETRY_GAPS:
            rate_hz = self.config.control.rate_hz
            self._event(
                f"a2cpid: attitude comes every {self.period.last_gap_s * 1000:.0f} ms, too slow for "
                f"control.rate_hz {rate_hz:g} Hz: each step restarts the loop (no integral, nothing "
                "learned); set control.rate_hz to the vehicle's stream rate",
                "warning",
            )
        self.summary.latency_us.append(latency_us)
        if self.config.logging.status_interval_s > 0:  # cleared by each status line
            self._interval_latency_us.append(latency_us)
        self.summary.steps += 1
        if self.summary.steps % _GC_EVERY_STEPS == 0:
            gc.collect()

    # -- persistence, events, status ------------------------------------------------------------

    def _save_state(self) -> None:
        self._report_save_failure(self._saver.save(self.controller).failed)
        self.summary.state_saves = self._saver.saved

    def _check_logs(self) -> None:
        """A log that could no longer be written (a full disk) is told once; the flight goes on."""
        for why in newly_stopped_logs((self.conn.tlog, self.period.step_log), self._stopped_logs):
            self.summary.log_errors.append(why)
            self._event(f"a2cpid: {why}; flying on without it", "warning")

    def _report_save_failure(self, error: A2cpidError | None) -> None:
        if error is not None:
            self._event(f"a2cpid: state not saved: {error}", "warning")

    def _event(self, text: str, severity: str = "info") -> None:
        self.summary.events.append(DaemonEvent(self.clock(), self.summary.steps, text))
        if self.out is not None:
            print_or_silence(f"[{time.strftime('%H:%M:%S')}] {text}", self.out)
        if self.conn.target_system is not None:
            with contextlib.suppress(OSError):  # the link may be the very thing that is down
                self.conn.send_text(_SEVERITY[severity], text)

    def _print_status(self, rate_hz: float) -> None:
        if self.out is not None:
            print_or_silence(self._status_line(rate_hz), self.out)
        self._interval_latency_us.clear()

    def _status_line(self, rate_hz: float) -> str:
        """The status line, with ``rate_hz`` control steps per second over the interval."""
        return status_line(
            StatusFigures(
                phase=self.phase.value,
                link_state=self.monitor.state.value,
                rate_hz=rate_hz,
                latency_us=self._interval_latency_us,
                dynamic_gains=self.controller.last_dynamic_gains,
                steps=self.controller.steps,
                bad_frames=self.conn.stats.bad_frames,
                rejected=sum(self.gate.rejects.values()) if self.gate is not None else 0,
                late=self.summary.stale_attitude + self.summary.stale_position,
                loss_fraction=self.quality.tracker.loss_fraction,
            )
        )
