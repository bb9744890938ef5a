"""Known answers for the incremental PID: P, I with clamp, D from rate or filtered difference, saturation."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from a2cpid_mav.control.pid import IncrementalPID, PidLimits


def _pid(
    gains: list[float], *, i_limit: float = 10.0, u_limit: float = 100.0, tau_s: float = 0.0
) -> IncrementalPID:
    return IncrementalPID(
        np.array([gains]),
        PidLimits(np.array([i_limit]), np.array([u_limit]), np.array([tau_s])),
    )


def _step(
    pid: IncrementalPID, ref: float, meas: float, dt_s: float = 0.1, rate: float | None = None
) -> float:
    errors = pid.errors(np.array([ref]), np.array([meas]), dt_s, None if rate is None else np.array([rate]))
    return float(pid.output(errors, np.zeros((1, 3))).command[0])


def test_proportional() -> None:
    assert _step(_pid([2.0, 0.0, 0.0]), 1.0, 0.25) == pytest.approx(1.5)


def test_integral_accumulates_error_times_dt_and_is_clamped() -> None:
    pid = _pid([0.0, 1.0, 0.0], i_limit=0.25)
    outputs = [_step(pid, 1.0, 0.0, dt_s=0.1) for _ in range(5)]
    np.testing.assert_allclose(outputs, [0.1, 0.2, 0.25, 0.25, 0.25])
    # Coming back from the clamp takes effect at once: no hidden wind-up beyond the limit.
    assert _step(pid, -1.0, 0.0, dt_s=0.1) == pytest.approx(0.15)


def test_derivative_from_measured_rate() -> None:
    pid = _pid([0.0, 0.0, 0.5])
    assert _step(pid, 1.0, 0.0, rate=2.0) == pytest.approx(-1.0)


def test_derivative_from_difference_unfiltered_and_filtered() -> None:
    raw = _pid([0.0, 0.0, 1.0], tau_s=0.0)
    assert _step(raw, 0.0, 0.0) == 0.0  # first step: no previous error
    assert _step(raw, 1.0, 0.0, dt_s=0.1) == pytest.approx(10.0)
    filtered = _pid([0.0, 0.0, 1.0], tau_s=0.1)
    _step(filtered, 0.0, 0.0)
    # keep = tau / (tau + dt) = 0.5: half of the raw difference 10 gets through.
    assert _step(filtered, 1.0, 0.0, dt_s=0.1) == pytest.approx(5.0)


def test_saturation_and_conditional_integration() -> None:
    pid = _pid([10.0, 1.0, 0.0], u_limit=2.0, i_limit=100.0)
    errors = pid.errors(np.array([1.0]), np.array([0.0]), 0.1)
    command, unsaturated, slope = pid.output(errors, np.zeros((1, 3)))
    assert command[0] == 2.0 and not unsaturated[0]
    assert np.all(slope == 0.0), "no gradient through a saturated command"
    # The integral did not grow while the output was saturated in the error's direction.
    errors = pid.errors(np.array([0.0]), np.array([0.0]), 0.1)
    command, unsaturated, _ = pid.output(errors, np.zeros((1, 3)))
    assert command[0] == pytest.approx(0.0) and unsaturated[0]


def test_dynamic_gains_add_to_static() -> None:
    pid = _pid([1.0, 0.0, 0.0])
    errors = pid.errors(np.array([2.0]), np.array([0.0]), 0.1)
    assert pid.output(errors, np.array([[0.5, 0.0, 0.0]])).command[0] == pytest.approx(3.0)


def test_effective_gains_never_negative() -> None:
    pid = _pid([1.0, 0.0, 0.5])
    errors = pid.errors(np.array([2.0]), np.array([0.0]), 0.1, np.array([-1.0]))
    # K_i = 0 - 0.1 and K_d = 0.5 - 0.7 are cut at 0; K_p = 1 + 0.5 stays.
    out = pid.output(errors, np.array([[0.5, -0.1, -0.7]]))
    assert out.command[0] == pytest.approx(3.0)
    # The learner's slope passes straight through the cut: the errors themselves.
    np.testing.assert_allclose(out.gain_slope[0], errors.stacked[0])


@given(
    st.lists(st.floats(-1e3, 1e3), min_size=1, max_size=50),
    st.floats(0.01, 5.0),
    st.floats(0.01, 5.0),
)
def test_invariants_output_and_integral_stay_within_limits(
    errors: list[float], i_limit: float, u_limit: float
) -> None:
    pid = _pid([3.0, 2.0, 1.0], i_limit=i_limit, u_limit=u_limit, tau_s=0.05)
    for e in errors:
        errs = pid.errors(np.array([e]), np.array([0.0]), 0.01)
        command = pid.output(errs, np.zeros((1, 3))).command
        assert abs(command[0]) <= u_limit
        assert abs(errs.integral[0]) <= i_limit


def test_an_inactive_axis_keeps_its_integral_and_resumes_like_its_twin() -> None:
    def pid() -> IncrementalPID:
        ones = np.ones(2)
        return IncrementalPID(
            np.array([[1.0, 2.0, 0.5]] * 2), PidLimits(10.0 * ones, 100.0 * ones, 0.0 * ones)
        )

    ref, zero = np.array([1.0, 1.0]), np.zeros((2, 3))
    held, twin = pid(), pid()
    before = held.errors(ref, np.array([0.2, 0.2]), 0.1).integral[0]
    twin.errors(ref, np.array([0.2, 0.2]), 0.1)
    # The controller gives an untrusted axis a zero error; the PID itself must not need that.
    skipped = held.errors(ref, np.array([np.nan, 0.3]), 0.1, active=np.array([False, True]))
    assert skipped.integral[0] == before
    after = held.output(held.errors(ref, np.array([0.4, 0.4]), 0.1), zero).command[0]
    assert after == twin.output(twin.errors(ref, np.array([0.4, 0.4]), 0.1), zero).command[0]
