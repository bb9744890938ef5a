"""The A2CPID loss written plainly in torch, so torch.autograd can check the hand-derived gradients.

This is the definition the kernel's backward pass must match: the same forward math, with the paper's
constants (errors, delta inside L_a, R and v(k+1) inside L_c) marked by ``detach``. The actor loss is
the one ``learner.settings.actor_loss`` names: the paper's, or the authors' code's (on the mean, with
the sigma-matching term differentiated through both sigma and mu).
"""

from __future__ import annotations

import math

import numpy as np
import torch

from a2cpid_mav.control.learner import A2CPIDLearner, Transition
from a2cpid_mav.control.networks import MlpSpec

Layer = tuple[torch.Tensor, torch.Tensor]  # weight (axes, in, out), bias (axes, out)


def _layers(spec: MlpSpec, params: torch.Tensor) -> list[Layer]:
    out = []
    for layer in spec.layers:
        w = params[:, layer.weight_offset : layer.weight_offset + layer.n_in * layer.n_out]
        b = params[:, layer.bias_offset : layer.bias_offset + layer.n_out]
        out.append((w.reshape(params.shape[0], layer.n_in, layer.n_out), b))
    return out


def _mlp(layers: list[Layer], x: torch.Tensor) -> torch.Tensor:
    h = x
    for i, (w, b) in enumerate(layers):
        h = torch.einsum("ai,aio->ao", h, w) + b
        if i < len(layers) - 1:
            h = torch.sigmoid(h)
    return h


def _actor_and_critic(spec: MlpSpec, params: torch.Tensor, hidden: int) -> tuple[list[Layer], list[Layer]]:
    """The two separate networks the paper describes, cut out of the side-by-side storage."""
    (w0, b0), (w1, b1), (w2, b2) = _layers(spec, params)
    h = hidden
    actor = [(w0[:, :, :h], b0[:, :h]), (w1[:, :h, :h], b1[:, :h]), (w2[:, :h, :2], b2[:, :2])]
    critic = [(w0[:, :, h:], b0[:, h:]), (w1[:, h:, h:], b1[:, h:]), (w2[:, h:, 2:], b2[:, 2:])]
    return actor, critic


def oracle_loss_and_grad(
    learner: A2CPIDLearner,
    static_gains: np.ndarray,
    output_limit: np.ndarray,
    transition: Transition,
    noise: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """Per-axis loss (axes,) and its gradient w.r.t. all parameters (axes, n_params), float64."""
    st = learner.settings
    t = lambda a: torch.as_tensor(np.asarray(a, dtype=np.float64))  # noqa: E731
    params = t(learner.params).clone().requires_grad_(True)
    scale, cscale = t(st.state_scale), t(st.command_scale)

    tuner_in = t(transition.trace.tuner_input)
    tuner = _layers(learner.tuner_spec, params)
    actor_net, critic_net = _actor_and_critic(learner.identifier_spec, params, st.identifier_hidden)
    gains = t(static_gains) + t(st.dynamic_domain) * torch.tanh(_mlp(tuner, tuner_in))
    # Effective gains are never negative; the slope passes straight through the cut.
    gains = gains + (torch.clamp(gains, min=0.0) - gains).detach()
    errors = t(transition.errors)  # constants: not differentiated
    u_raw = (gains * errors).sum(dim=1)
    limit = t(output_limit)
    u = torch.maximum(torch.minimum(u_raw, limit), -limit)
    z = torch.cat(((u / cscale)[:, None], t(transition.identifier_input)[:, 1:]), dim=1)

    actor = _mlp(actor_net, z)
    mean = actor[:, 0]
    sigma = t(st.sigma_domain) / scale * (1.0 + torch.tanh(actor[:, 1]))
    estimate = mean + sigma * t(noise)
    value = _mlp(critic_net, z)[:, 0]
    next_value = _mlp(critic_net, t(transition.next_identifier_input))[:, 0].detach()

    est_error = estimate - t(transition.measured) / scale
    reward = -(
        t(st.r_estimate) * est_error**2
        + t(st.r_estimate_rate) * (est_error - t(transition.previous_estimate_error)) ** 2
        + t(st.r_effort) * (u / cscale) ** 2
        + t(st.r_tracking) * (estimate - t(transition.reference) / scale) ** 2
    )
    td_error = reward.detach() + t(st.gamma) * next_value - value
    feedback = t(st.eta) + td_error.detach().abs()
    entropy = t(st.w_spread) * torch.sqrt(2.0 * math.pi * math.e * sigma**2)
    if st.actor_loss == "paper":
        loss_actor = t(st.w_estimate) * est_error**2 * feedback + entropy
    elif st.actor_loss == "reference_code":
        mean_error = mean - t(transition.measured) / scale
        sigma_match = (st.sigma_match_weight * (sigma - mean_error.abs())) ** 2
        loss_actor = t(st.w_estimate) * mean_error**2 * feedback + sigma_match + entropy
    else:
        raise ValueError(st.actor_loss)
    loss_critic = t(st.w_critic) * td_error**2
    loss = loss_actor + loss_critic
    loss.sum().backward()
    assert params.grad is not None
    return loss.detach().numpy(), params.grad.numpy()
