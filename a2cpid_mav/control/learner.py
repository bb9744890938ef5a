"""The A2CPID learner of the paper, batched over axes, with a hand-derived backward pass.

Per axis, with every signal divided by its axis' scale (states and errors by ``state_scale``,
commands by ``command_scale``; the spread bound ``sigma_domain`` likewise):

    tuner (self-tuning net)  x = [u(k-1), u(k-2), s(k-1), s(k-2), e_p, e_i, e_d]  (7)
                             K_d = K_dom * tanh(f_st(x))                           (3)
    actor (identifier)       z = [u(k), s(k-1), s(k-2)] -> mu, sigma = sigma_dom (1 + tanh(.))
                             s_m = mu + sigma * eps,  eps ~ N(0, 1)   (the estimate of s(k))
    critic                   z -> v(k)

Here s(k-1) is the newest measurement when u(k) is computed and s(k) the one that follows it. When
s(k) arrives:

    R       = -r1 (s_m - s)^2 - r2 (ds_m - ds)^2 - r3 u^2 - r_track (s_m - s_ref)^2
    delta   = R + gamma v(k+1) - v(k),   v(k+1) = critic([u(k), s(k), s(k-1)])
    L_a     = w1 (s_m - s)^2 (eta + |delta|) + w2 sqrt(2 pi e sigma^2)
    L_c     = w3 delta^2,   L_t = L_a + L_c

Following the paper's gradient (its eqs. for g_st and g_si), delta is the critic's feedback in L_a and
R and v(k+1) are targets in L_c (held constant), and the tuner's weights receive the gradient only
through u: dL/dtheta_st = dL/du (e_p dKp/dtheta + e_i dKi/dtheta + e_d dKd/dtheta), with dL/du
collected from s_m, sigma and v, the errors being constants. The r_track term is the authors' code's
tracking term (their roll reward); with r_track = 0 the reward is the paper's text. ds_m - ds is the
change of (s_m - s) over one control period. One standard Adam (with bias correction) per axis.

Non-finite inputs, losses, gradients or weights never propagate: that axis' update is skipped and
counted, and a non-finite tuner output gives K_d = 0 on that axis (static gains only).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from a2cpid_mav.config import Config
from a2cpid_mav.control.networks import MlpLayout, ParamLayout

__all__ = ["A2CPIDLearner", "LearnStats", "LearnerSettings", "Transition", "TunerTrace"]

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]

TUNER_INPUTS = 7
IDENTIFIER_INPUTS = 3
_SQRT_2_PI_E = math.sqrt(2.0 * math.pi * math.e)


@dataclass(frozen=True)
class LearnerSettings:
    """Per-axis hyper-parameters as arrays of shape (axes,) ((axes, 3) for K_dom), physical units."""

    dynamic_domain: FloatArray
    sigma_domain: FloatArray
    state_scale: FloatArray
    command_scale: FloatArray
    learning_rate: FloatArray
    gamma: FloatArray
    eta: FloatArray
    w_estimate: FloatArray
    w_spread: FloatArray
    w_critic: FloatArray
    r_estimate: FloatArray
    r_estimate_rate: FloatArray
    r_effort: FloatArray
    r_tracking: FloatArray
    tuner_hidden: int
    identifier_hidden: int
    init_range: float
    adam_beta1: float
    adam_beta2: float
    adam_epsilon: float

    @classmethod
    def from_config(cls, config: Config) -> LearnerSettings:
        axes = config.axes.in_order()

        def per_axis(name: str) -> FloatArray:
            return np.array([float(getattr(a, name)) for a in axes])

        lc = config.learner
        return cls(
            dynamic_domain=np.array([a.dynamic_domain.as_tuple() for a in axes]),
            sigma_domain=per_axis("sigma_domain"),
            state_scale=per_axis("state_scale"),
            command_scale=per_axis("command_scale"),
            learning_rate=per_axis("learning_rate"),
            gamma=per_axis("gamma"),
            eta=per_axis("eta"),
            w_estimate=per_axis("w_estimate"),
            w_spread=per_axis("w_spread"),
            w_critic=per_axis("w_critic"),
            r_estimate=per_axis("r_estimate"),
            r_estimate_rate=per_axis("r_estimate_rate"),
            r_effort=per_axis("r_effort"),
            r_tracking=per_axis("r_tracking"),
            tuner_hidden=lc.tuner_hidden,
            identifier_hidden=lc.identifier_hidden,
            init_range=lc.init_range,
            adam_beta1=lc.adam_beta1,
            adam_beta2=lc.adam_beta2,
            adam_epsilon=lc.adam_epsilon,
        )

    @property
    def n_axes(self) -> int:
        return int(self.sigma_domain.shape[0])


@dataclass(frozen=True)
class TunerTrace:
    """What the backward pass needs from the forward pass that produced K_d (shapes (axes, .))."""

    activations: list[FloatArray]
    squashed: FloatArray  # tanh output (axes, 3)


@dataclass(frozen=True)
class Transition:
    """One completed transition k -> k+1 of every axis.

    trace, errors (axes, 3) and unsaturated (axes,) are those of the step that produced u(k);
    identifier_input is z(k) = [u(k), s(k-1), s(k-2)] scaled, next_identifier_input
    [u(k), s(k), s(k-1)] scaled; measured is s(k) and reference s_ref of step k (physical units);
    previous_estimate_error is (s_m - s) of the previous transition, scaled (for the r2 term).
    """

    trace: TunerTrace
    errors: FloatArray
    unsaturated: BoolArray
    identifier_input: FloatArray
    next_identifier_input: FloatArray
    measured: FloatArray
    reference: FloatArray
    previous_estimate_error: FloatArray


@dataclass(frozen=True)
class LearnStats:
    """Diagnostics of one learning step, each (axes,), in physical units where they have one."""

    estimate: FloatArray  # s_m
    mean: FloatArray  # mu
    sigma: FloatArray
    value: FloatArray  # v(k)
    reward: FloatArray
    td_error: FloatArray
    loss: FloatArray
    updated: BoolArray  # False where the update was skipped (non-finite)


class A2CPIDLearner:
    """Weights, Adam moments and the A2CPID forward / backward pass for a batch of axes."""

    def __init__(self, settings: LearnerSettings, rng: np.random.Generator) -> None:
        self.settings = settings
        self.rng = rng
        layout = ParamLayout()
        h_st, h_id = settings.tuner_hidden, settings.identifier_hidden
        self.tuner: MlpLayout = layout.mlp("tuner", (TUNER_INPUTS, h_st, h_st, 3))
        self.actor: MlpLayout = layout.mlp("actor", (IDENTIFIER_INPUTS, h_id, h_id, 2))
        self.critic: MlpLayout = layout.mlp("critic", (IDENTIFIER_INPUTS, h_id, h_id, 1))
        n = settings.n_axes
        r = settings.init_range
        self.params: FloatArray = rng.uniform(-r, r, size=(n, layout.size))
        self.adam_m: FloatArray = np.zeros((n, layout.size))
        self.adam_v: FloatArray = np.zeros((n, layout.size))
        self.adam_steps = np.zeros(n, dtype=np.int64)
        self.skipped_updates = np.zeros(n, dtype=np.int64)
        self.zeroed_gains = np.zeros(n, dtype=np.int64)
        self._sigma_domain_scaled = settings.sigma_domain / settings.state_scale

    # -- forward -------------------------------------------------------------------------------

    def tuner_input(
        self,
        commands: tuple[FloatArray, FloatArray],
        states: tuple[FloatArray, FloatArray],
        errors: FloatArray,
    ) -> FloatArray:
        """Scaled tuner input (axes, 7) from (u(k-1), u(k-2)), (s(k-1), s(k-2)) and errors (axes, 3)."""
        s = self.settings
        return np.concatenate(
            (
                np.stack(commands, axis=1) / s.command_scale[:, None],
                np.stack(states, axis=1) / s.state_scale[:, None],
                errors / s.state_scale[:, None],
            ),
            axis=1,
        )

    def dynamic_gains(self, tuner_input: FloatArray) -> tuple[FloatArray, TunerTrace]:
        """K_d (axes, 3), bounded by K_dom by construction; zero on axes where it is not finite."""
        acts = self.tuner.forward(self.params, tuner_input)
        squashed = np.tanh(acts[-1])
        gains = self.settings.dynamic_domain * squashed
        bad = ~np.all(np.isfinite(gains), axis=1)
        if np.any(bad):
            self.zeroed_gains += bad
            gains = np.where(bad[:, None], 0.0, gains)
        return gains, TunerTrace(acts, squashed)

    def identifier_input(
        self, command: FloatArray, state: FloatArray, previous_state: FloatArray
    ) -> FloatArray:
        """Scaled identifier input (axes, 3) from u(k), s(k-1), s(k-2)."""
        s = self.settings
        return np.stack(
            (command / s.command_scale, state / s.state_scale, previous_state / s.state_scale), axis=1
        )

    # -- learning ------------------------------------------------------------------------------

    def learn(self, transition: Transition, active: BoolArray) -> LearnStats:
        """One Adam step of L_t = L_a + L_c on every ``active`` axis (see :meth:`gradients`)."""
        noise = self.rng.standard_normal(self.settings.n_axes)
        stats, grads = self.gradients(transition, noise)
        finite = np.isfinite(stats.loss) & np.all(np.isfinite(grads), axis=1)
        updated = self._adam(grads, active & finite)
        return LearnStats(**{**stats.__dict__, "updated": updated})

    def gradients(self, transition: Transition, noise: FloatArray) -> tuple[LearnStats, FloatArray]:
        """L_t and dL_t/dparams (axes, n_params) for one transition, without changing anything.

        ``noise`` is eps ~ N(0, 1) (axes,) of the sample s_m = mu + sigma eps.
        """
        tr = transition
        trace, errors, unsaturated = tr.trace, tr.errors, tr.unsaturated
        identifier_input, next_identifier_input = tr.identifier_input, tr.next_identifier_input
        measured, reference, previous_estimate_error = tr.measured, tr.reference, tr.previous_estimate_error
        st = self.settings
        scale = st.state_scale
        grads = np.zeros_like(self.params)
        eps = noise

        actor_acts = self.actor.forward(self.params, identifier_input)
        mean = actor_acts[-1][:, 0]
        spread_tanh = np.tanh(actor_acts[-1][:, 1])
        sigma = self._sigma_domain_scaled * (1.0 + spread_tanh)
        estimate = mean + sigma * eps
        critic_acts = self.critic.forward(self.params, identifier_input)
        value = critic_acts[-1][:, 0]
        next_value = self.critic.forward(self.params, next_identifier_input)[-1][:, 0]

        target = measured / scale
        est_error = estimate - target
        track_error = estimate - reference / scale
        effort = identifier_input[:, 0]
        reward = -(
            st.r_estimate * est_error**2
            + st.r_estimate_rate * (est_error - previous_estimate_error) ** 2
            + st.r_effort * effort**2
            + st.r_tracking * track_error**2
        )
        td_error = reward + st.gamma * next_value - value
        weight = st.eta + np.abs(td_error)
        loss = (
            st.w_estimate * est_error**2 * weight
            + st.w_spread * _SQRT_2_PI_E * sigma
            + st.w_critic * td_error**2
        )

        d_estimate = 2.0 * st.w_estimate * weight * est_error
        d_sigma = d_estimate * eps + st.w_spread * _SQRT_2_PI_E
        d_actor_out = np.stack(
            (d_estimate, d_sigma * self._sigma_domain_scaled * (1.0 - spread_tanh**2)), axis=1
        )
        d_value = (-2.0 * st.w_critic * td_error)[:, None]
        d_z = self.actor.backward(self.params, grads, actor_acts, d_actor_out)
        d_z = d_z + self.critic.backward(self.params, grads, critic_acts, d_value)

        # Through u only: u = (K_s + K_d) . e, scaled by command_scale, zero slope when saturated.
        d_command = d_z[:, 0] / st.command_scale * unsaturated
        d_gains = d_command[:, None] * errors
        d_tuner_out = d_gains * st.dynamic_domain * (1.0 - trace.squashed**2)
        self.tuner.backward(self.params, grads, trace.activations, d_tuner_out)

        stats = LearnStats(
            estimate=estimate * scale,
            mean=mean * scale,
            sigma=sigma * scale,
            value=value,
            reward=reward,
            td_error=td_error,
            loss=loss,
            updated=np.ones(st.n_axes, dtype=bool),
        )
        return stats, grads

    def _adam(self, grads: FloatArray, ok: BoolArray) -> BoolArray:
        st = self.settings
        b1, b2 = st.adam_beta1, st.adam_beta2
        steps = self.adam_steps + 1
        m = b1 * self.adam_m + (1.0 - b1) * grads
        v = b2 * self.adam_v + (1.0 - b2) * grads * grads
        m_hat = m / (1.0 - b1 ** steps.astype(np.float64))[:, None]
        v_hat = v / (1.0 - b2 ** steps.astype(np.float64))[:, None]
        params = self.params - st.learning_rate[:, None] * m_hat / (np.sqrt(v_hat) + st.adam_epsilon)
        ok = ok & np.all(np.isfinite(params), axis=1)
        self.skipped_updates += ~ok
        rows = ok[:, None]
        self.params = np.where(rows, params, self.params)
        self.adam_m = np.where(rows, m, self.adam_m)
        self.adam_v = np.where(rows, v, self.adam_v)
        self.adam_steps = np.where(ok, steps, self.adam_steps)
        return ok
