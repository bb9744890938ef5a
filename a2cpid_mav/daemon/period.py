"""One control period, from the vehicle's state to the command message, and what follows the send.

:meth:`ControlPeriod.command` turns one state into the message to send: the reference at this period's
time, A2CPID's step and the actuation message. :meth:`ControlPeriod.finish` runs the learning step
that the command queued and writes the step-log row; the daemon calls it once the command is on its
way, so neither costs latency. Time comes from the vehicle's time stamps, never from a clock here.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from a2cpid_mav.config import Config
from a2cpid_mav.control.controller import A2CPIDController, ControlStep
from a2cpid_mav.daemon.actuation import Actuation
from a2cpid_mav.daemon.frames import VehicleState
from a2cpid_mav.daemon.guidance import Guidance
from a2cpid_mav.daemon.steplog import StepLog
from a2cpid_mav.mavlink.codec import MavMessage

__all__ = ["ControlPeriod"]

FloatArray = NDArray[np.float64]

_MAX_GAP_PERIODS = 5.0  # a longer gap between samples restarts the loop's history
SLOW_TELEMETRY_GAPS = 10  # so many in a row: the stream is slower than control.rate_hz, not interrupted


class _Sent(NamedTuple):
    """What the step-log row of the period whose command went out needs."""

    state: VehicleState
    setpoint_xy: tuple[float, float]
    reference: FloatArray
    measured: FloatArray
    step: ControlStep


class ControlPeriod:
    """Guidance, A2CPID and actuation for one vehicle; the step log if one is open."""

    def __init__(self, config: Config, controller: A2CPIDController, actuation: Actuation) -> None:
        self.controller = controller
        self.actuation = actuation
        self.guidance = Guidance(config.reference, config.outer_loop)
        self.step_log: StepLog | None = None
        self.attitude_error_rad = 0.0  # larger of |roll error| and |pitch error| of the last state
        self._max_attitude_error_rad = config.safety.max_attitude_error_rad
        self._period_s = 1.0 / config.control.rate_hz
        self._t0_ms: int | None = None  # vehicle time of the first period since control (re)started
        self._last_ms = 0.0
        self._sent: _Sent | None = None
        self._anchor_next = True  # the reference's origin is taken from the first state of a take-over
        self.gaps_in_a_row = 0  # periods in a row that came after a gap (telemetry slower than the rate?)
        self.last_gap_s = 0.0

    def restart(self, *, keep_origin: bool = False) -> None:
        """Control starts again: the loop's history and the reference's clock start afresh, and the
        reference's origin at the next state, unless ``keep_origin`` (control resumed after the link
        was lost: the vehicle never left us, and a new origin would move the shape, e.g. climb again)."""
        self.controller.reset_loop()
        self.guidance.reset()
        self._t0_ms = None
        self._sent = None
        self._anchor_next = not keep_origin

    def command(self, state: VehicleState, target_system: int, target_component: int) -> MavMessage | None:
        """This period's command message; None when the attitude error is over the limit (the daemon
        hands back; :attr:`attitude_error_rad` says by how much)."""
        now_ms = state.time_boot_ms
        if self._t0_ms is None:
            self._t0_ms = now_ms
            self._last_ms = now_ms - self._period_s * 1000.0
            if self._anchor_next:
                self.guidance.anchor(state)
                self._anchor_next = False
        dt_s = (now_ms - self._last_ms) / 1000.0
        self._last_ms = now_ms
        if dt_s > _MAX_GAP_PERIODS * self._period_s:
            self.controller.reset_loop()
            self.guidance.reset()
            self.gaps_in_a_row += 1
            self.last_gap_s = dt_s
            dt_s = self._period_s
        else:
            self.gaps_in_a_row = 0
        t_s = (now_ms - self._t0_ms) / 1000.0
        reference, reference_rate, setpoint_xy = self.guidance.attitude_reference(state, t_s, dt_s)
        self.attitude_error_rad = max(abs(reference[0] - state.phi_rad), abs(reference[1] - state.theta_rad))
        if self.attitude_error_rad > self._max_attitude_error_rad:
            return None
        measured = np.array([state.phi_rad, state.theta_rad, state.psi_rad, state.z_m])
        rates = np.array([state.phi_rate_rad_s, state.theta_rate_rad_s, state.psi_rate_rad_s, state.vz_m_s])
        step = self.controller.step(reference, measured, dt_s, rates, reference_rate)
        self._sent = _Sent(state, setpoint_xy, reference, measured, step)
        return self.actuation.message(
            step.command, state.phi_rad, state.theta_rad, target_system, target_component, now_ms
        )

    def finish(self) -> None:
        """After the send: the learning step the command queued, then the period's step-log row."""
        learned = self.controller.learn_pending()
        sent, self._sent = self._sent, None
        if self.step_log is None or sent is None:
            return
        state, step = sent.state, sent.step
        thrust = self.actuation.thrust(float(step.command[3]), state.phi_rad, state.theta_rad)
        self.step_log.write(
            state.time_boot_ms / 1000.0,
            (state.x_m, state.y_m),
            sent.setpoint_xy,
            thrust,
            sent.reference,
            sent.measured,
            step,
            learned,
        )
