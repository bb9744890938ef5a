"""The hand-derived backward pass against torch.autograd, float64, every weight of every axis."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from a2cpid_mav.config import Config, PidGains
from a2cpid_mav.control.controller import A2CPIDController
from a2cpid_mav.control.learner import A2CPIDLearner, Transition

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


def _assert_matches_autograd(
    controller: A2CPIDController,
    transition: Transition,
    noise: np.ndarray,
    loss: np.ndarray,
    grads: np.ndarray,
) -> None:
    """The learner's loss and gradient equal torch autograd's of the same loss (every axis non-trivial)."""
    limits = np.array([a.output_limit for a in controller.config.axes.in_order()])
    oracle_loss, oracle_grads = oracle_loss_and_grad(
        controller.learner, controller.static_gains, limits, transition, noise
    )
    np.testing.assert_allclose(loss, oracle_loss, rtol=1e-12, atol=1e-14)
    assert np.all(np.abs(oracle_grads).max(axis=1) > 1e-6), "every axis must have a non-trivial gradient"
    np.testing.assert_allclose(grads, oracle_grads, rtol=1e-9, atol=1e-12)


@pytest.mark.parametrize("step_index", [0, 5, 29])
def test_gradients_match_autograd(step_index: int) -> None:
    config = _config_with_all_reward_terms()
    controller, captured = _captured_transitions(config, 31)
    transition, params = captured[step_index]
    learner = controller.learner
    learner.params[...] = params
    noise = np.random.default_rng(step_index).standard_normal(4)

    stats, grads = learner.gradients(transition, noise)
    _assert_matches_autograd(controller, transition, noise, stats.loss, grads)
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


def _with_reference_code_actor_loss(config: Config, sigma_match_weight: float) -> Config:
    learner = dataclasses.replace(
        config.learner, actor_loss="reference_code", sigma_match_weight=sigma_match_weight
    )
    return dataclasses.replace(config, learner=learner)


# mu - s per axis (scaled): roll and pitch negative, yaw and z positive, and on each side one axis with
# |mu - s| beyond sigma (about pi/36 on attitude, 0.5 on z) and one within, so that both the sign of the
# |.| and the sign of sigma - |mu - s| are exercised.
_MEAN_MINUS_MEASURED = np.array([-0.3, -0.01, 0.05, 1.2])


@pytest.mark.parametrize("sigma_match_weight", [0.1, 1.0])
@pytest.mark.parametrize("step_index", [0, 29])
def test_reference_code_actor_loss_gradients_match_autograd(
    step_index: int, sigma_match_weight: float
) -> None:
    config = _with_reference_code_actor_loss(_config_with_all_reward_terms(), sigma_match_weight)
    controller, captured = _captured_transitions(config, 31)
    transition, params = captured[step_index]
    learner = controller.learner
    learner.params[...] = params
    noise = np.random.default_rng(step_index).standard_normal(4)
    # Place s relative to this transition's mu so that mu - s has the signs above.
    stats, _ = learner.gradients(transition, noise)
    scale = learner.settings.state_scale
    transition = transition._replace(measured=stats.mean - _MEAN_MINUS_MEASURED * scale)

    stats, grads = learner.gradients(transition, noise)
    mean_error = (stats.mean - transition.measured) / scale
    np.testing.assert_allclose(mean_error, _MEAN_MINUS_MEASURED, rtol=1e-9)
    spread = stats.sigma / scale
    assert np.any(spread > np.abs(mean_error)) and np.any(spread < np.abs(mean_error))
    _assert_matches_autograd(controller, transition, noise, stats.loss, grads)

    # The variant is a different loss: the paper's gradient of the same transition differs on every axis.
    paper = dataclasses.replace(learner.settings, actor_loss="paper")
    paper_learner = A2CPIDLearner(paper, np.random.default_rng(0))
    paper_learner.params[...] = params
    _, paper_grads = paper_learner.gradients(transition, noise)
    assert np.all(np.abs(paper_grads - grads).max(axis=1) > 1e-6)
