"""Incremental PID, batched over axes: static gains K_s plus dynamic increments K_d.

"Incremental" in the paper's sense: the gains applied at step k are K_s + K_d(k), where K_d is supplied
by the caller (the A2CPID self-tuning net, or zero for a plain PID). Pure: no clocks, the period comes in
as ``dt_s``. Arrays have shape (axes,) and gains (axes, 3) in the order (P, I, D).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

__all__ = ["IncrementalPID", "PidErrors", "PidLimits", "PidOutput"]

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class PidLimits:
    """Per-axis limits, each of shape (axes,).

    integral_limit: clamp on |e_i| (axis unit s). output_limit: the command is clipped to ±limit
    (command unit). derivative_filter_s: time constant of the first-order low-pass on the error
    difference, used only when the caller has no measured rate (0 = unfiltered difference).
    """

    integral_limit: FloatArray
    output_limit: FloatArray
    derivative_filter_s: FloatArray


class PidErrors(NamedTuple):
    """The three error signals of one step: ``stacked`` (axes, 3) in the order P, I, D of the gains."""

    stacked: FloatArray

    @property
    def proportional(self) -> FloatArray:
        return self.stacked[:, 0]

    @property
    def integral(self) -> FloatArray:
        return self.stacked[:, 1]

    @property
    def derivative(self) -> FloatArray:
        return self.stacked[:, 2]


class PidOutput(NamedTuple):
    """One period's command and what its gradient with respect to the dynamic gains needs.

    command (axes,); unsaturated (axes,) bool; gain_slope (axes, 3): the slope du/dK_d the learner
    uses, the error of each term while the command is not saturated, else 0. Where an effective gain
    is cut at zero the slope is passed straight through (as if it were not cut): the true slope there
    is 0, which would leave an increment that starts below zero stuck there for good.
    """

    command: FloatArray
    unsaturated: NDArray[np.bool_]
    gain_slope: FloatArray


class IncrementalPID:
    """PID state (integral, filtered derivative, previous error) for a batch of axes."""

    def __init__(self, static_gains: FloatArray, limits: PidLimits) -> None:
        self.static_gains = np.asarray(static_gains, dtype=np.float64)  # (axes, 3)
        self.limits = limits
        n_axes = self.static_gains.shape[0]
        self._integral = np.zeros(n_axes)
        self._integral_before = np.zeros(n_axes)
        self._derivative = np.zeros(n_axes)
        self._previous_error: FloatArray | None = None

    def reset(self) -> None:
        """Forget integral, derivative filter and previous error (e.g. when control is handed back)."""
        self._integral[:] = 0.0
        self._integral_before[:] = 0.0
        self._derivative[:] = 0.0
        self._previous_error = None

    def errors(
        self,
        reference: FloatArray,
        measured: FloatArray,
        dt_s: float,
        measured_rate: FloatArray | None = None,
        reference_rate: FloatArray | None = None,
        active: NDArray[np.bool_] | None = None,
    ) -> PidErrors:
        """Advance the error state by one period and return e_p, e_i, e_d.

        With ``measured_rate`` the derivative is ``reference_rate - measured_rate`` (reference rate 0 if
        not given), free of difference noise; otherwise a low-pass filtered difference of the error.
        The integral is clamped to ±integral_limit. Axes where ``active`` is False keep their state
        unchanged (their inputs are not trusted this period).
        """
        error = np.asarray(reference, dtype=np.float64) - np.asarray(measured, dtype=np.float64)
        self._integral_before = self._integral
        limit = self.limits.integral_limit
        self._integral = np.minimum(np.maximum(self._integral + error * dt_s, -limit), limit)
        if measured_rate is not None:
            rate = np.asarray(measured_rate, dtype=np.float64)
            derivative = -rate if reference_rate is None else np.asarray(reference_rate) - rate
        elif self._previous_error is None:
            derivative = np.zeros_like(error)
        else:
            raw = (error - self._previous_error) / dt_s
            tau = self.limits.derivative_filter_s
            keep = tau / (tau + dt_s)
            derivative = keep * self._derivative + (1.0 - keep) * raw
        if active is not None:
            self._integral = np.where(active, self._integral, self._integral_before)
            if self._previous_error is not None:
                error = np.where(active, error, self._previous_error)
            derivative = np.where(active, derivative, self._derivative)
        self._derivative = derivative
        self._previous_error = error
        stacked = np.empty((error.shape[0], 3))
        stacked[:, 0] = error
        stacked[:, 1] = self._integral
        stacked[:, 2] = derivative
        return PidErrors(stacked)

    def output(self, errors: PidErrors, dynamic_gains: FloatArray) -> PidOutput:
        """Command u = max(K_s + K_d, 0) . [e_p, e_i, e_d], saturated to ±output_limit.

        Effective gains never go negative (a negative P, I or D term is never a PID): a dynamic
        increment larger than its static gain is cut at zero. Anti-windup: when the command saturates
        and the error would drive it further into the limit, this period's integration is undone.
        """
        total = self.static_gains + dynamic_gains
        gains = np.maximum(total, 0.0)
        raw = (gains * errors.stacked).sum(axis=1)
        limit = self.limits.output_limit
        command = np.minimum(np.maximum(raw, -limit), limit)
        unsaturated: NDArray[np.bool_] = np.equal(raw, command)
        if not unsaturated.all():
            winding = ~unsaturated & (np.sign(errors.proportional) == np.sign(raw))
            self._integral = np.where(winding, self._integral_before, self._integral)
        return PidOutput(command, unsaturated, errors.stacked * unsaturated[:, None])
