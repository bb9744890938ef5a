"""The hand-derived backward pass against torch.autograd, float64, every weight of every axis."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from a2cpid_mav.config import Config, PidGains
from a2cpid_mav.control.controller import A2CPIDController
from a2cpid_mav.control.learner import Transition

from .autograd_oracle import oracle_loss_and_grad


def _config_with_all_reward_terms() -> Config:
    # Every term of R non-zero, wide init so no gradient is trivially tiny, and a kd on the
    # attitude I terms so no tuner output is multiplied by a zero error.
    base = Config()
    axes = {}
    for name in ("roll", "pitch", "yaw", "z"):
        axis = getattr(base.axes, name)
        axes[name] = dataclasses.replace(
            axis,
            static=PidGains(axis.static.kp, 0.3, axis.static.kd),
            r_estimate_rate=0.5,
            r_effort=0.2,
            output_limit=50.0,
        )
    learner = dataclasses.replace(base.learner, init_range=0.5)
    return dataclasses.replace(base, axes=dataclasses.replace(base.axes, **axes), learner=learner)


def _captured_transitions(
    config: Config, steps: int
) -> tuple[A2CPIDController, list[tuple[Transition, np.ndarray]]]:
    controller = A2CPIDController(config)
    captured: list[tuple[Transition, np.ndarray]] = []
    learn = controller.learner.learn

    def recording_learn(transition: Transition, active: np.ndarray):  # type: ignore[no-untyped-def]
        # The weights stay as they were: the controller runs period k's tuner before learning the
        # transition (k-2, k-1), so with updates in between a trace would come from older weights than
        # the oracle recomputes it with. This test is about the backward pass, not the update schedule.
        params = controller.learner.params.copy()
        captured.append((transition, params))
        stats = learn(transition, active)
        controller.learner.params[...] = params
        return stats

    controller.learner.learn = recording_learn  # type: ignore[method-assign]
    rng = np.random.default_rng(7)
    for _ in range(steps):
        reference = rng.normal(0.0, 0.3, 4)
        measured = rng.normal(0.0, 0.3, 4)
        controller.step(reference, measured, 0.01, measured_rate=rng.normal(0.0, 1.0, 4))
        controller.learn_pending()
    return controller, captured


@pytest.mark.parametrize("step_index", [0, 5, 29])
def test_gradients_match_autograd(step_index: int) -> None:
    config = _config_with_all_reward_terms()
    controller, captured = _captured_transitions(config, 31)
    transition, params = captured[step_index]
    learner = controller.learner
    learner.params[...] = params
    noise = np.random.default_rng(step_index).standard_normal(4)

    stats, grads = learner.gradients(transition, noise)
    limits = np.array([a.output_limit for a in config.axes.in_order()])
    oracle_loss, oracle_grads = oracle_loss_and_grad(
        learner, controller.static_gains, limits, transition, noise
    )

    np.testing.assert_allclose(stats.loss, oracle_loss, rtol=1e-12, atol=1e-14)
    assert np.all(np.abs(oracle_grads).max(axis=1) > 1e-6), "every axis must have a non-trivial gradient"
    np.testing.assert_allclose(grads, oracle_grads, rtol=1e-9, atol=1e-12)
    # Every network (tuner, actor, critic) of every axis receives gradient.
    hidden = learner.settings.identifier_hidden
    first_tuner = learner.tuner_spec.layers[0]
    first_identifier = learner.identifier_spec.layers[0]
    tuner_block = grads[:, first_tuner.weight_offset : first_tuner.bias_offset]
    identifier_block = first_identifier.weight(grads)
    for block in (tuner_block, identifier_block[:, :, :hidden], identifier_block[:, :, hidden:]):
        assert np.all(np.abs(block).reshape(4, -1).max(axis=1) > 0.0)


def test_saturated_command_blocks_the_tuner_gradient() -> None:
    config = _config_with_all_reward_terms()
    tight = {
        n: dataclasses.replace(getattr(config.axes, n), output_limit=1e-6)
        for n in ("roll", "pitch", "yaw", "z")
    }
    config = dataclasses.replace(config, axes=dataclasses.replace(config.axes, **tight))
    controller, captured = _captured_transitions(config, 5)
    transition, params = captured[-1]
    learner = controller.learner
    learner.params[...] = params
    assert np.all(transition.gain_slope == 0.0)
    _, grads = learner.gradients(transition, np.zeros(4))
    assert np.all(grads[:, learner.tuner_spec.span] == 0.0)
    limits = np.full(4, 1e-6)
    _, oracle_grads = oracle_loss_and_grad(learner, controller.static_gains, limits, transition, np.zeros(4))
    np.testing.assert_allclose(grads, oracle_grads, rtol=1e-9, atol=1e-12)
