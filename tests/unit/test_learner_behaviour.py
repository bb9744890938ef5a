"""What the learner does over many steps: it learns, it is deterministic, it survives NaN."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from a2cpid_mav.config import Config
from a2cpid_mav.control.controller import A2CPIDController
from a2cpid_mav.control.learner import LearnStats, Transition

from .plants import fly_roll, roll_config

STEPS = 6000


@pytest.fixture(scope="module")
def static_run():  # type: ignore[no-untyped-def]
    return fly_roll(roll_config(dynamic=False), STEPS)


def test_learning_lowers_tracking_and_identifier_error(static_run) -> None:  # type: ignore[no-untyped-def]
    learned = fly_roll(roll_config(), STEPS)
    # The static PID has no integral action on roll, so the bias leaves a steady error; A2CPID adds some.
    assert learned.rmse(-2000) < 0.85 * static_run.rmse(-2000)
    assert learned.mean_estimate_error(-1000) < 0.2 * learned.mean_estimate_error(0, 200)
    final_gains = learned.steps[-1].dynamic_gains[0]
    assert final_gains[1] > 0.05, "the learned integral increment is what removes the bias"


def test_frozen_networks_do_not_beat_static_pid(static_run) -> None:  # type: ignore[no-untyped-def]
    # The same assertion as above fails when learning is switched off: the test above can fail.
    frozen = fly_roll(roll_config(learn=False), STEPS)
    assert not frozen.rmse(-2000) < 0.85 * static_run.rmse(-2000)
    assert all(stats is None for stats in frozen.learned)


def test_dynamic_gains_bounded_by_domain() -> None:
    run = fly_roll(roll_config(), 1500, bias_rad_s2=50.0)
    domain = np.array([a.dynamic_domain.as_tuple() for a in Config().axes.in_order()])
    for step in run.steps:
        assert np.all(np.abs(step.dynamic_gains) <= domain)


def test_same_seed_gives_bit_identical_gain_trace() -> None:
    a = fly_roll(roll_config(seed=3), 800)
    b = fly_roll(roll_config(seed=3), 800)
    c = fly_roll(roll_config(seed=4), 800)
    trace_a = np.array([s.dynamic_gains for s in a.steps])
    trace_b = np.array([s.dynamic_gains for s in b.steps])
    trace_c = np.array([s.dynamic_gains for s in c.steps])
    assert trace_a.tobytes() == trace_b.tobytes()
    assert trace_a.tobytes() != trace_c.tobytes()


def test_non_finite_input_is_held_counted_and_never_propagates() -> None:
    controller = A2CPIDController(Config())
    ref = np.array([0.1, 0.0, 0.0, 1.0])
    good = controller.step(ref, np.zeros(4), 0.01, np.zeros(4))
    for bad_value in (np.nan, np.inf, -np.inf):
        measured = np.array([bad_value, 0.0, 0.0, 0.0])
        step = controller.step(ref, measured, 0.01, np.zeros(4))
        assert np.all(np.isfinite(step.command))
        assert not step.valid[0] and step.valid[1:].all()
        assert step.command[0] == good.command[0], "the last trusted command is held on the bad axis"
    rate = np.array([0.0, np.nan, 0.0, 0.0])
    step = controller.step(ref, np.zeros(4), 0.01, rate)
    assert not step.valid[1]
    assert controller.health.rejected_inputs.tolist() == [3, 1, 0, 0]
    for _ in range(20):
        step = controller.step(ref, np.zeros(4), 0.01, np.zeros(4))
    assert np.all(np.isfinite(controller.learner.params))
    assert np.all(np.isfinite(step.command))


@pytest.mark.parametrize("bad_dt_s", [np.nan, np.inf, 0.0, -0.01])
def test_a_period_that_is_not_a_positive_number_holds_every_axis(bad_dt_s: float) -> None:
    controller = A2CPIDController(Config())
    ref = np.array([0.1, 0.0, 0.0, 1.0])
    controller.step(ref, np.zeros(4), 0.01)  # no measured rates: the derivative divides by dt
    good = controller.step(ref, np.full(4, 0.001), 0.01)
    held = controller.step(ref, np.full(4, 0.002), bad_dt_s)
    assert not held.valid.any() and np.array_equal(held.command, good.command)
    assert controller.health.rejected_inputs.tolist() == [1, 1, 1, 1]
    after = controller.step(ref, np.full(4, 0.003), 0.01)
    assert np.all(np.isfinite(after.command)) and np.all(np.isfinite(after.errors))
    assert np.all(np.isfinite(controller.learner.params))


def test_non_finite_update_is_skipped_and_gains_fall_back_to_static() -> None:
    config = Config()
    controller = A2CPIDController(config)
    ref = np.array([0.1, 0.0, 0.0, 1.0])
    for _ in range(5):
        controller.step(ref, np.zeros(4), 0.01, np.zeros(4))
    before = controller.learner.params.copy()
    # Corrupt the yaw tuner's weights: its gains must fall back to zero, its update be skipped,
    # and the other axes carry on.
    controller.learner.params[2, :] = np.nan
    step = controller.step(ref, np.zeros(4), 0.01, np.zeros(4))
    assert np.all(step.dynamic_gains[2] == 0.0)
    assert np.all(np.isfinite(step.command))
    health = controller.health
    assert health.zeroed_gains[2] >= 1 and health.skipped_updates[2] >= 1
    assert np.all(np.isfinite(controller.learner.params[[0, 1, 3]]))
    assert not np.array_equal(controller.learner.params[0], before[0])


@pytest.mark.parametrize("amsgrad", [False, True])
def test_adam_matches_torch_adam(amsgrad: bool) -> None:
    torch = pytest.importorskip("torch")
    config = Config()
    config = dataclasses.replace(config, learner=dataclasses.replace(config.learner, adam_amsgrad=amsgrad))
    controller = A2CPIDController(config)
    learner = controller.learner
    rng = np.random.default_rng(0)
    start = learner.params.copy()
    reference = torch.tensor(start, dtype=torch.float64, requires_grad=True)
    lrs = [a.learning_rate for a in config.axes.in_order()]
    optimisers = [
        torch.optim.Adam([torch.nn.Parameter(reference[i].detach().clone())], lr=lr, amsgrad=amsgrad)
        for i, lr in enumerate(lrs)
    ]
    for k in range(8):
        # Gradients that shrink after the third step: where AMSGrad and Adam part ways.
        grads = rng.normal(0.0, 1.0 if k < 3 else 0.01, start.shape)
        learner._adam(grads, np.ones(4, dtype=bool))
        for i, opt in enumerate(optimisers):
            (p,) = opt.param_groups[0]["params"]
            p.grad = torch.tensor(grads[i])
            opt.step()
    expected = np.stack([opt.param_groups[0]["params"][0].detach().numpy() for opt in optimisers])
    np.testing.assert_allclose(learner.params, expected, rtol=1e-10, atol=1e-13)


def _record_transitions(controller: A2CPIDController) -> list[Transition]:
    """The transitions ``controller``'s learner learns from from now on, in order."""
    captured: list[Transition] = []
    learn = controller.learner.learn

    def recording_learn(transition, active):  # type: ignore[no-untyped-def]
        captured.append(transition)
        return learn(transition, active)

    controller.learner.learn = recording_learn  # type: ignore[method-assign]
    return captured


def test_recorded_applied_command_is_what_the_identifier_learns_from() -> None:
    controller = A2CPIDController(Config())
    ref = np.array([0.1, 0.0, 0.0, 1.0])
    controller.step(ref, np.zeros(4), 0.01, np.zeros(4))
    applied = np.array([0.3, -0.2, 0.01, 2.0])
    controller.record_applied_command(applied)
    captured = _record_transitions(controller)
    following = controller.step(ref, np.full(4, 0.01), 0.01, np.zeros(4)).command
    assert not captured, "the learning step waits for learn_pending (or the next step)"
    stats = controller.learn_pending()
    (transition,) = captured
    scale = controller.learner.settings.command_scale
    np.testing.assert_array_equal(transition.identifier_input[:, 0], applied / scale)
    # v(k+1) is the critic's value of z(k+1) = [u(k+1), s(k), s(k-1)]: the next command, not u(k).
    assert not np.array_equal(following, applied)
    np.testing.assert_array_equal(transition.next_identifier_input[:, 0], following / scale)
    assert stats is not None


def test_the_applied_command_is_also_the_next_transitions_u_k_plus_1() -> None:
    controller = A2CPIDController(Config())
    ref = np.array([0.1, 0.0, 0.0, 1.0])
    controller.step(ref, np.zeros(4), 0.01, np.zeros(4))
    controller.step(ref, np.full(4, 0.01), 0.01, np.zeros(4))  # queues the first transition
    applied = np.array([0.3, -0.2, 0.01, 2.0])
    controller.record_applied_command(applied)  # the autopilot flew this instead of the command
    captured = _record_transitions(controller)
    controller.learn_pending()
    (transition,) = captured
    scale = controller.learner.settings.command_scale
    np.testing.assert_array_equal(transition.next_identifier_input[:, 0], applied / scale)


def test_each_transitions_z_k_plus_1_is_the_next_transitions_z_k() -> None:
    controller = A2CPIDController(Config())
    captured = _record_transitions(controller)
    ref = np.array([0.1, -0.05, 0.1, 1.0])
    states = [np.full(4, 0.01 * k) for k in range(4)]
    commands = [controller.step(ref, s, 0.01, np.zeros(4)).command for s in states]
    controller.learn_pending()
    first, second = captured[0], captured[1]
    # z(k+1) = [u(k+1), s(k), s(k-1)] of the period that computed u(k+1), bit for bit, once per period.
    np.testing.assert_array_equal(
        first.next_identifier_input, controller.learner.identifier_input(commands[1], states[1], states[0])
    )
    np.testing.assert_array_equal(first.next_identifier_input, second.identifier_input)
    assert first.next_identifier_input is second.identifier_input


def test_an_axis_whose_update_is_skipped_keeps_its_previous_estimate_error() -> None:
    controller = A2CPIDController(Config())
    ref = np.array([0.1, -0.05, 0.1, 1.0])
    for _ in range(3):
        controller.step(ref, np.full(4, 0.02), 0.01, np.zeros(4))
    controller.step(ref, np.array([0.03, np.nan, 0.03, 0.03]), 0.01, np.zeros(4))
    before = controller._previous_estimate_error.copy()
    stats = controller.learn_pending()  # the transition into the NaN period: skipped on pitch only
    assert stats is not None and stats.updated.tolist() == [True, False, True, True]
    after = controller._previous_estimate_error
    assert after[1] == before[1] and np.all(after[[0, 2, 3]] != before[[0, 2, 3]])


def test_a_non_finite_loss_skips_that_axis_even_with_finite_gradients(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    controller = A2CPIDController(Config())
    learner = controller.learner
    gradients = learner.gradients

    def nan_loss_on_yaw(transition: Transition, noise: np.ndarray) -> tuple[LearnStats, np.ndarray]:
        stats, grads = gradients(transition, noise)
        return stats._replace(loss=np.where([False, False, True, False], np.nan, stats.loss)), grads

    monkeypatch.setattr(learner, "gradients", nan_loss_on_yaw)
    ref = np.array([0.1, -0.05, 0.1, 1.0])
    for _ in range(2):
        controller.step(ref, np.full(4, 0.02), 0.01, np.zeros(4))
    params, steps = learner.params.copy(), learner.adam_steps.copy()
    stats = controller.learn_pending()
    assert stats is not None and stats.updated.tolist() == [True, True, False, True]
    np.testing.assert_array_equal(learner.params[2], params[2])
    assert not np.array_equal(learner.params[0], params[0])
    np.testing.assert_array_equal(learner.adam_steps - steps, [1, 1, 0, 1])
    assert learner.skipped_updates.tolist() == [0, 0, 1, 0]


def test_adam_skips_an_axis_whose_new_weights_would_not_be_finite() -> None:
    learner = A2CPIDController(Config()).learner
    params, m = learner.params.copy(), learner.adam_m.copy()
    grads = np.full_like(params, 0.1)
    grads[1, 0] = np.inf  # finite loss, but the step itself turns the weights into NaN
    with np.errstate(invalid="ignore"):  # inf / inf on that axis is the point
        ok = learner._adam(grads, np.ones(4, dtype=bool))
    assert ok.tolist() == [True, False, True, True]
    np.testing.assert_array_equal(learner.params[1], params[1])
    np.testing.assert_array_equal(learner.adam_m[1], m[1])
    assert not np.array_equal(learner.params[0], params[0])
    assert learner.adam_steps.tolist() == [1, 0, 1, 1] and learner.skipped_updates.tolist() == [0, 1, 0, 0]


def _with_actor_loss(config: Config, actor_loss: str) -> Config:
    return dataclasses.replace(config, learner=dataclasses.replace(config.learner, actor_loss=actor_loss))


def test_reference_code_actor_loss_learns_too(static_run) -> None:  # type: ignore[no-untyped-def]
    learned = fly_roll(_with_actor_loss(roll_config(), "reference_code"), STEPS)
    assert learned.rmse(-2000) < 0.85 * static_run.rmse(-2000)
    assert learned.mean_estimate_error(-1000) < 0.2 * learned.mean_estimate_error(0, 200)
    assert learned.steps[-1].dynamic_gains[0][1] > 0.05
    paper = fly_roll(roll_config(), 200)
    trace = np.array([s.dynamic_gains for s in learned.steps[:200]])
    assert trace.tobytes() != np.array([s.dynamic_gains for s in paper.steps]).tobytes()


def test_paper_actor_loss_is_the_default_and_is_the_papers_formula() -> None:
    # The paper's L_t and R written out from the step's own statistics (s_m, sigma, delta): the
    # default loss is this one (its gradient is checked against autograd in test_learner_gradient.py).
    config = Config()
    assert config.learner.actor_loss == "paper"
    assert _with_actor_loss(config, "paper") == config
    controller = A2CPIDController(config)
    captured = _record_transitions(controller)
    ref = np.array([0.1, -0.05, 0.1, 1.0])
    rng = np.random.default_rng(5)
    for _ in range(6):
        controller.step(ref, rng.normal(0.0, 0.05, 4), 0.01, rng.normal(0.0, 0.5, 4))
        controller.learn_pending()
    learner, tr, st = controller.learner, captured[-1], controller.learner.settings
    noise = rng.standard_normal(4)
    stats, _ = learner.gradients(tr, noise)

    scale = st.state_scale
    sigma = stats.sigma / scale
    np.testing.assert_allclose(stats.estimate / scale, stats.mean / scale + sigma * noise, rtol=1e-13)
    est_error = (stats.estimate - tr.measured) / scale
    reward = -(
        st.r_estimate * est_error**2
        + st.r_estimate_rate * (est_error - tr.previous_estimate_error) ** 2
        + st.r_effort * tr.identifier_input[:, 0] ** 2
        + st.r_tracking * ((stats.estimate - tr.reference) / scale) ** 2
    )
    td_error = stats.td_error
    spread_weight = st.w_spread * math.sqrt(2.0 * math.pi * math.e)
    loss = (
        st.w_estimate * est_error**2 * (st.eta + np.abs(td_error))
        + spread_weight * sigma
        + st.w_critic * td_error**2
    )
    np.testing.assert_allclose(stats.reward, reward, rtol=1e-12)
    np.testing.assert_allclose(stats.loss, loss, rtol=1e-12)
