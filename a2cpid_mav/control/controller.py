"""A2CPID for the four axes: the incremental PID driven by the learner, one call per control period.

Pure: the caller passes references, measurements and ``dt_s``; nothing here reads a clock or a file.
Each :meth:`A2CPIDController.step` computes the dynamic gains and the command for this period from
the weights as they are, and queues the learning step for the transition the new measurement
completes. :meth:`A2CPIDController.learn_pending` runs it; a caller on a latency budget calls it once
the command is on its way, otherwise the next :meth:`step` runs it first. Either way the results are
identical: the command of period k comes from the weights updated up to the transition (k-2, k-1),
and the learning step for (k-1, k) uses the tuner's activations of period k-1, computed before the
update that learned (k-2, k-1) — the tuner's gradient is one update late, the critic's and the
identifier's are exact.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from a2cpid_mav.config import Config
from a2cpid_mav.control.learner import A2CPIDLearner, LearnerSettings, LearnStats, Transition, TunerTrace
from a2cpid_mav.control.pid import IncrementalPID, PidLimits

__all__ = ["A2CPIDController", "ControlStep", "Health"]

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]


@dataclass(frozen=True)
class Health:
    """Counters per axis (axes,): inputs refused, learner updates skipped, tuner outputs zeroed."""

    rejected_inputs: NDArray[np.int64]
    skipped_updates: NDArray[np.int64]
    zeroed_gains: NDArray[np.int64]


class ControlStep(NamedTuple):
    """Result of one period; arrays (axes,) or (axes, 3) for gains and errors (P, I, D)."""

    command: FloatArray
    static_gains: FloatArray
    dynamic_gains: FloatArray
    errors: FloatArray
    valid: BoolArray  # False where the inputs were not finite and the previous command was held


class _Pending(NamedTuple):
    """The half-finished transition of the previous period, completed by the next measurement."""

    trace: TunerTrace
    errors: FloatArray
    gain_slope: FloatArray
    identifier_input: FloatArray
    command: FloatArray
    reference: FloatArray
    valid: BoolArray


class _QueuedLearning(NamedTuple):
    """A transition whose measurement has arrived and whose learning step has not run yet."""

    pending: _Pending
    measured: FloatArray
    valid: BoolArray
    # z(k+1) = [u(k+1), s(k), s(k-1)] scaled, u(k+1) the command computed from ``measured``: the critic's
    # v(k+1) input, and the identifier input of the transition that step starts (the same array).
    next_identifier_input: FloatArray


class A2CPIDController:
    """Batched A2CPID over the axes of ``config.axes`` (roll, pitch, yaw, z)."""

    def __init__(self, config: Config, learner: A2CPIDLearner | None = None) -> None:
        self.config = config
        axes = config.axes.in_order()
        self.static_gains = np.array([a.static.as_tuple() for a in axes])
        limits = PidLimits(
            integral_limit=np.array([a.integral_limit for a in axes]),
            output_limit=np.array([a.output_limit for a in axes]),
            derivative_filter_s=np.array([a.derivative_filter_s for a in axes]),
        )
        self.pid = IncrementalPID(self.static_gains, limits)
        if learner is None:
            rng = np.random.Generator(np.random.PCG64(config.learner.seed))
            learner = A2CPIDLearner(LearnerSettings.from_config(config), rng)
        self.learner = learner
        self.use_dynamic_gains = config.learner.dynamic_gains
        self.learning = config.learner.updates
        n = len(axes)
        self.rejected_inputs = np.zeros(n, dtype=np.int64)
        self.steps = 0  # control periods run, over all sessions when restored from a state file
        self.last_dynamic_gains = np.zeros((n, 3))
        self.last_sigma = np.full(n, np.nan)  # identifier spread of the last learning step, axis units
        self._n_axes = n
        self._idle_trace = TunerTrace(np.zeros((n, self.learner.trace_width)))  # no dynamic gains: unused
        self._queued: _QueuedLearning | None = None
        self.reset_loop()

    def reset_loop(self) -> None:
        """Forget the loop's history (PID state, previous commands and states), keep what was learned
        (a queued learning step, whose transition is complete, runs first)."""
        self.learn_pending()
        self.pid.reset()
        n = self._n_axes
        self._commands = (np.zeros(n), np.zeros(n))  # u(k-1), u(k-2)
        self._previous_state: FloatArray | None = None
        self._previous_estimate_error = np.zeros(n)
        self._pending: _Pending | None = None

    @property
    def health(self) -> Health:
        return Health(
            self.rejected_inputs.copy(), self.learner.skipped_updates.copy(), self.learner.zeroed_gains.copy()
        )

    def step(
        self,
        reference: FloatArray,
        measured: FloatArray,
        dt_s: float,
        measured_rate: FloatArray | None = None,
        reference_rate: FloatArray | None = None,
    ) -> ControlStep:
        """One control period: the command from ``measured``; the learning step it completes is queued.

        A learning step still queued from the previous period runs first (see :meth:`learn_pending`).
        An axis with a non-finite input, and every axis when ``dt_s`` is not a positive number, holds
        its last command, keeps its PID state and is counted in ``rejected_inputs``.
        """
        self.learn_pending()
        reference = np.asarray(reference, dtype=np.float64)
        measured = np.asarray(measured, dtype=np.float64)
        # One finiteness test over the sum: any NaN or inf among the inputs of an axis makes it non-finite.
        total = reference + measured
        if measured_rate is not None:
            measured_rate = np.asarray(measured_rate, dtype=np.float64)
            total = total + measured_rate
        if reference_rate is not None:
            reference_rate = np.asarray(reference_rate, dtype=np.float64)
            total = total + reference_rate
        valid = np.isfinite(total)
        if not (math.isfinite(dt_s) and dt_s > 0.0):
            # No usable period: no axis advances (its PID state stays as it was, its last command is
            # held); any positive dt keeps the arithmetic of the discarded values finite.
            valid[:] = False
            dt_s = 1.0
        all_valid = bool(valid.all())
        previous_state = measured if self._previous_state is None else self._previous_state
        safe_reference = reference
        if not all_valid:
            # Invalid axes see their last trusted values, so nothing non-finite enters any array.
            self.rejected_inputs += ~valid
            previous_state = np.where(np.isfinite(previous_state), previous_state, 0.0)
            measured = np.where(valid, measured, previous_state)
            safe_reference = np.where(valid, reference, measured)
            if measured_rate is not None:
                measured_rate = np.where(valid, measured_rate, 0.0)
            if reference_rate is not None:
                reference_rate = np.where(valid, reference_rate, 0.0)

        completed = self._pending if self.learning else None  # the transition ``measured`` completes

        errors = self.pid.errors(
            safe_reference, measured, dt_s, measured_rate, reference_rate, active=None if all_valid else valid
        )
        stacked = errors.stacked
        last_command, older_command = self._commands
        if self.use_dynamic_gains:
            tuner_input = self.learner.tuner_input(
                (last_command, older_command), (measured, previous_state), stacked
            )
            dynamic, trace = self.learner.dynamic_gains(tuner_input)
        else:
            dynamic = np.zeros_like(self.static_gains)
            trace = self._idle_trace
        command, _, gain_slope = self.pid.output(errors, dynamic)
        if not all_valid:
            command = np.where(valid, command, last_command)
        identifier_input = self.learner.identifier_input(command, measured, previous_state)
        if completed is not None:
            self._queued = _QueuedLearning(completed, measured, valid, identifier_input)

        self._pending = _Pending(
            trace=trace,
            errors=stacked,
            gain_slope=gain_slope,
            identifier_input=identifier_input,
            command=command,
            reference=safe_reference,
            valid=valid,
        )
        self._commands = (command, last_command)
        self._previous_state = measured
        self.steps += 1
        self.last_dynamic_gains = dynamic
        return ControlStep(command, self.static_gains, dynamic, stacked, valid)

    def learn_pending(self) -> LearnStats | None:
        """Run the learning step the last :meth:`step` queued; its statistics, None if there was none
        (the first period, learning off, or already run)."""
        queued = self._queued
        if queued is None:
            return None
        self._queued = None
        stats = self._learn(queued)
        self.last_sigma = stats.sigma
        return stats

    def record_applied_command(self, applied: FloatArray) -> None:
        """Say that the plant was driven by ``applied`` (axes,) this period, not by the command
        :meth:`step` returned (e.g. an autopilot's own rate loop flies and reports its output): the
        identifier then learns from what really acted, and the tuner sees it as u(k-1)."""
        pending = self._pending
        if pending is None:
            return
        applied = np.asarray(applied, dtype=np.float64)
        identifier_input = pending.identifier_input.copy()
        identifier_input[:, 0] = applied / self.learner.settings.command_scale
        if self._queued is not None:  # it is also the u(k+1) of the transition still to be learned
            self._queued = self._queued._replace(next_identifier_input=identifier_input)
        self._pending = pending._replace(command=applied, identifier_input=identifier_input)
        self._commands = (applied, self._commands[1])

    def _learn(self, queued: _QueuedLearning) -> LearnStats:
        pending, measured, valid = queued.pending, queued.measured, queued.valid
        transition = Transition(
            trace=pending.trace,
            errors=pending.errors,
            gain_slope=pending.gain_slope,
            identifier_input=pending.identifier_input,
            next_identifier_input=queued.next_identifier_input,
            measured=measured,
            reference=pending.reference,
            previous_estimate_error=self._previous_estimate_error,
        )
        stats = self.learner.learn(transition, active=pending.valid & valid)
        scale = self.learner.settings.state_scale
        self._previous_estimate_error = np.where(
            stats.updated, (stats.estimate - measured) / scale, self._previous_estimate_error
        )
        return stats
