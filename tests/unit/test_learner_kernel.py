"""The learner's C kernel at its edges: what it refuses, what it accepts, and networks of every width."""

from __future__ import annotations

import dataclasses
import os
from pathlib import Path

import numpy as np
import pytest

from a2cpid_mav.config import Config
from a2cpid_mav.control import _kernel
from a2cpid_mav.control.controller import A2CPIDController
from a2cpid_mav.control.learner import A2CPIDLearner, LearnerSettings, Transition, _refuse_a_stale_kernel


def _learner_and_transition(config: Config | None = None) -> tuple[A2CPIDLearner, Transition]:
    controller = A2CPIDController(config or Config())
    captured: list[Transition] = []
    learn = controller.learner.learn

    def recording_learn(transition: Transition, active: np.ndarray):  # type: ignore[no-untyped-def]
        captured.append(transition)
        return learn(transition, active)

    controller.learner.learn = recording_learn  # type: ignore[method-assign]
    rng = np.random.default_rng(3)
    for _ in range(4):
        controller.step(rng.normal(0.0, 0.1, 4), rng.normal(0.0, 0.1, 4), 0.01, rng.normal(0.0, 0.5, 4))
        controller.learn_pending()
    return controller.learner, captured[-1]


def test_a_buffer_of_the_wrong_size_or_type_is_refused_by_name() -> None:
    learner, _ = _learner_and_transition()
    with pytest.raises(ValueError, match=r"trace: 4 items, expected 80"):
        x, short_trace, gains = np.zeros((4, 7)), np.empty((4, 1)), np.empty((4, 3))
        _kernel.tuner_forward(learner._layout, learner._constants, learner.params, x, short_trace, gains)
    gains = np.empty((4, 3), dtype=np.float32)
    with pytest.raises(TypeError, match=r"gains: buffer of format 'f', expected 'd'"):
        _kernel.tuner_forward(
            learner._layout, learner._constants, learner.params, np.zeros((4, 7)), np.empty((4, 20)), gains
        )
    with pytest.raises(TypeError, match=r"takes 15 arguments \(2 given\)"):
        _kernel.gradients(learner._layout, learner._constants)  # type: ignore[call-arg]
    read_only = learner.params.copy()
    read_only.flags.writeable = False
    with pytest.raises((BufferError, ValueError)):
        _kernel.adam(
            learner._layout, learner._constants, read_only, *learner._optimiser[1:],
            learner._grads, np.ones(4, dtype=bool), learner._adam_scratch,
        )  # fmt: skip


@pytest.mark.parametrize(
    ("entry", "value", "message"),
    [
        (1, 10, "layout: inconsistent"),  # fewer parameters than the layers need
        (0, 2**61, r"layout: entry 0 is 2305843009213693952, outside"),  # axes: sizes would wrap to 0
        (1, 2**61, r"layout: entry 1 is"),  # parameters per axis, likewise
        (4, 2**63 - 10, r"layout: entry 4 is"),  # a weight offset whose bias offset wraps negative
        (0, 2000, "layout: inconsistent"),  # more axes than any learner has
    ],
)
def test_a_layout_that_does_not_fit_is_refused_before_any_array_is_touched(
    entry: int, value: int, message: str
) -> None:
    # Before the bounds, 2**61 axes made every size check pass on empty arrays and the kernel wrote
    # past them (a segmentation fault; AddressSanitizer: heap-buffer-overflow).
    learner, _ = _learner_and_transition()
    layout = learner._layout.copy()
    layout[entry] = value
    empty = np.empty(0)
    with pytest.raises(ValueError, match=message):
        _kernel.tuner_forward(layout, empty, empty, empty, empty, empty)


def test_an_output_that_shares_memory_with_another_argument_is_refused() -> None:
    learner, transition = _learner_and_transition()
    args = learner._optimiser
    with pytest.raises(ValueError, match="adam_m shares memory with adam_v"):
        _kernel.adam(
            learner._layout, learner._constants, args[0], args[1], args[1], *args[3:],
            learner._grads, np.ones(4, dtype=bool), learner._adam_scratch,
        )  # fmt: skip
    with pytest.raises(ValueError, match="params shares memory with grads"):
        _kernel.adam(
            learner._layout, learner._constants, *args, args[0], np.ones(4, dtype=bool), learner._adam_scratch
        )
    trace = transition.trace.values
    inside_trace = trace.reshape(-1)[:28]  # 4 x 7 items of the trace's own memory
    with pytest.raises(ValueError, match="trace shares memory with tuner_input"):
        _kernel.tuner_forward(
            learner._layout, learner._constants, learner.params, inside_trace, trace, np.empty((4, 3))
        )


def test_an_array_of_the_wrong_shape_is_refused_though_its_size_fits() -> None:
    # The kernel counts items only: a transposed (7, 4) tuner input gave other gains, silently.
    learner, transition = _learner_and_transition()
    x = np.ascontiguousarray(transition.trace.tuner_input)
    with pytest.raises(ValueError, match=r"array of shape \(7, 4\), expected \(4, 7\)"):
        learner.dynamic_gains(np.ascontiguousarray(x.T))
    with pytest.raises(ValueError, match=r"array of shape \(12,\), expected \(4, 3\)"):
        learner.gradients(transition._replace(gain_slope=transition.gain_slope.ravel()), np.zeros(4))


def test_inputs_that_are_not_contiguous_float64_give_the_same_result() -> None:
    learner, transition = _learner_and_transition()
    noise = np.random.default_rng(0).standard_normal(4)
    stats, grads = learner.gradients(transition, noise)
    expected_stats, expected_grads = np.array(stats[:7]), grads.copy()

    strided = np.zeros((4, 2))
    strided[:, 0] = transition.measured
    fortran = np.asfortranarray(transition.gain_slope)
    assert not strided[:, 0].flags.c_contiguous and not fortran.flags.c_contiguous
    odd = transition._replace(measured=strided[:, 0], gain_slope=fortran)
    stats, grads = learner.gradients(odd, np.repeat(noise, 2)[::2])
    np.testing.assert_array_equal(np.array(stats[:7]), expected_stats)
    np.testing.assert_array_equal(grads, expected_grads)
    gains, _ = learner.dynamic_gains(np.asfortranarray(transition.trace.tuner_input))
    reference_gains, _ = learner.dynamic_gains(np.ascontiguousarray(transition.trace.tuner_input))
    np.testing.assert_array_equal(gains, reference_gains)


@pytest.mark.parametrize("hidden", [1, 256])
def test_the_narrowest_and_widest_networks_learn(hidden: int) -> None:
    config = Config()
    config = dataclasses.replace(
        config, learner=dataclasses.replace(config.learner, tuner_hidden=hidden, identifier_hidden=hidden)
    )
    learner = A2CPIDLearner(LearnerSettings.from_config(config), np.random.default_rng(0))
    assert learner.trace_width == 7 + 2 * hidden + 3
    learner_after, transition = _learner_and_transition(config)
    before = learner_after.params.copy()
    stats = learner_after.learn(transition, np.ones(4, dtype=bool))
    assert stats.updated.all() and np.all(np.isfinite(stats.loss))
    assert np.all(np.abs(learner_after.params - before).max(axis=1) > 0.0)
    assert np.all(learner_after.adam_steps == learner_after.adam_steps[0])


def test_the_kernel_reports_the_sizes_the_learner_fills() -> None:
    learner, _ = _learner_and_transition()
    sizes = _kernel.sizes()
    assert learner._layout.shape == (sizes["layout"],)
    assert learner._constants.shape == (4, sizes["constants"])
    assert sizes["max_hidden"] >= 2 * 256  # LearnerConfig allows 256 units per identifier half


def test_a_kernel_source_newer_than_its_build_is_refused_at_import(tmp_path: Path) -> None:
    source, built = tmp_path / "_kernel.c", tmp_path / "_kernel.so"
    source.write_text("/* edited */\n")
    built.write_bytes(b"")
    os.utime(source, (1_000_000, 2_000_000))
    os.utime(built, (1_000_000, 1_000_000))
    with pytest.raises(ImportError, match=r"_kernel.c is newer than its build _kernel.so: install the"):
        _refuse_a_stale_kernel(source, built)
    os.utime(built, (1_000_000, 3_000_000))
    _refuse_a_stale_kernel(source, built)  # rebuilt: accepted
    _refuse_a_stale_kernel(tmp_path / "absent.c", built)  # an installed wheel need not carry its source
