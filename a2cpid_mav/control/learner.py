"""The A2CPID learner of the paper, batched over axes, with a hand-derived backward pass.

Per axis, with every signal divided by its axis' scale (states and errors by ``state_scale``,
commands by ``command_scale``; the spread bound ``sigma_domain`` likewise):

    tuner (self-tuning net)  x = [u(k-1), u(k-2), s(k-1), s(k-2), e_p, e_i, e_d]  (7)
                             K_d = K_dom * tanh(f_st(x))                           (3)
    actor (identifier)       z = [u(k), s(k-1), s(k-2)] -> mu, sigma = sigma_dom (1 + tanh(.))
                             s_m = mu + sigma * eps,  eps ~ N(0, 1)   (the estimate of s(k))
    critic                   z -> v(k)

Here s(k-1) is the newest measurement when u(k) is computed and s(k) the one that follows it. Once
s(k) has arrived and u(k+1) has been computed from it:

    R       = -r1 (s_m - s)^2 - r2 (ds_m - ds)^2 - r3 u^2 - r_track (s_m - s_ref)^2
    delta   = R + gamma v(k+1) - v(k),   v(k+1) = critic([u(k+1), s(k), s(k-1)])
    L_a     = w1 (s_m - s)^2 (eta + |delta|) + w2 sqrt(2 pi e sigma^2)
    L_c     = w3 delta^2,   L_t = L_a + L_c

Following the paper's gradient (its eqs. for g_st and g_si), delta is the critic's feedback in L_a and
R and v(k+1) are targets in L_c (held constant), and the tuner's weights receive the gradient only
through u: dL/dtheta_st = dL/du (e_p dKp/dtheta + e_i dKi/dtheta + e_d dKd/dtheta), with dL/du
collected from s_m, sigma and v, the errors being constants (zero where the command saturates).
Effective gains K_s + K_d are cut at zero, with the slope passed straight through the cut (see
:class:`~a2cpid_mav.control.pid.PidOutput`). The r_track term is the authors' code's tracking term
(their roll reward); with r_track = 0 the reward is the paper's text. ds_m - ds is the
change of (s_m - s) over one control period. One standard Adam (with bias correction) per axis, or
AMSGrad with ``learner.adam_amsgrad``.

``learner.actor_loss: reference_code`` swaps L_a for the one in the authors' code (REFERENCE §1):

    L_a     = w1 (mu - s)^2 (eta + |delta|) + (c (sigma - |mu - s|))^2 + w2 sqrt(2 pi e sigma^2)

with c = ``learner.sigma_match_weight`` (0.1 in their code, as is eta). The estimate term is on the
mean mu, not on the sample s_m, and the extra term pulls sigma towards the actor's own error |mu - s|.
R (still on s_m), delta and L_c are unchanged, and so are the constants: delta is held in L_a, s is
measured, and the matching term is differentiated through both sigma and mu (the |.| by its sign, 0
at mu = s). The sample then enters the actor's gradient only through delta's value:

    dL_a/dmu    = 2 w1 (eta + |delta|) (mu - s) - 2 c^2 (sigma - |mu - s|) sign(mu - s)
    dL_a/dsigma = 2 c^2 (sigma - |mu - s|) + w2 sqrt(2 pi e)

The default, ``paper``, is the first L_a above, computed exactly as before the option existed.

The actor and the critic are two separate networks of the same shape; they are stored side by side
in one block-diagonal "identifier" network (columns mu, sigma, v) so that both run in one pass.

Non-finite inputs, losses, gradients or weights never propagate: that axis' update is skipped and
counted, and a non-finite tuner output gives K_d = 0 on that axis (static gains only).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from a2cpid_mav.config import Config
from a2cpid_mav.control.networks import MlpSpec, ParamLayout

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
    adam_amsgrad: bool
    actor_loss: str = "paper"  # "paper" or "reference_code" (LearnerConfig.actor_loss)
    sigma_match_weight: float = 0.1  # c of the reference_code actor loss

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
            adam_amsgrad=lc.adam_amsgrad,
            actor_loss=lc.actor_loss,
            sigma_match_weight=lc.sigma_match_weight,
        )

    @property
    def n_axes(self) -> int:
        return int(self.sigma_domain.shape[0])


class TunerTrace(NamedTuple):
    """What the backward pass needs from the forward pass that produced K_d (shapes (axes, .))."""

    activations: list[FloatArray]  # each (axes, 1, units)
    squashed: FloatArray  # tanh output (axes, 3)


class Transition(NamedTuple):
    """One completed transition k -> k+1 of every axis.

    trace, errors (axes, 3) and gain_slope (axes, 3) = du/dK_d are those of the step that produced u(k);
    identifier_input is z(k) = [u(k), s(k-1), s(k-2)] scaled, next_identifier_input z(k+1) =
    [u(k+1), s(k), s(k-1)] scaled (u(k+1) is computed from s(k) before the step learns); measured is
    s(k) and reference s_ref of step k (physical units); previous_estimate_error is (s_m - s) of the
    previous transition, scaled (for the r2 term).
    """

    trace: TunerTrace
    errors: FloatArray
    gain_slope: FloatArray
    identifier_input: FloatArray
    next_identifier_input: FloatArray
    measured: FloatArray
    reference: FloatArray
    previous_estimate_error: FloatArray


class LearnStats(NamedTuple):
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
        self.tuner_spec: MlpSpec = layout.mlp((TUNER_INPUTS, h_st, h_st, 3))
        self.identifier_spec: MlpSpec = layout.mlp(
            (IDENTIFIER_INPUTS, 2 * h_id, 2 * h_id, 3), masks=_identifier_masks(h_id)
        )
        n = settings.n_axes
        r = settings.init_range
        # Weights that do not exist (between the actor and the critic halves) start at zero and get
        # zero gradient, so Adam never moves them.
        self._param_mask = self.identifier_spec.parameter_mask(layout.size)
        self.params: FloatArray = rng.uniform(-r, r, size=(n, layout.size)) * self._param_mask
        self.adam_m: FloatArray = np.zeros((n, layout.size))
        self.adam_v: FloatArray = np.zeros((n, layout.size))
        self.adam_v_max: FloatArray = np.zeros((n, layout.size))  # AMSGrad's running maximum of adam_v
        self.adam_steps = np.zeros(n, dtype=np.int64)
        self.skipped_updates = np.zeros(n, dtype=np.int64)
        self.zeroed_gains = np.zeros(n, dtype=np.int64)
        self._grads = np.zeros_like(self.params)
        # Adam's next m, v, v_max, the new weights and a temporary, written in place every step.
        self._adam_scratch = tuple(np.zeros_like(self.params) for _ in range(5))
        self._tuner = self.tuner_spec.bind(self.params, self._grads)
        self._identifier = self.identifier_spec.bind(self.params, self._grads)
        self._sigma_domain_scaled = settings.sigma_domain / settings.state_scale
        # Per-column divisors of the scaled inputs: commands by command_scale, the rest by state_scale.
        command_scale, state_scale = settings.command_scale[:, None], settings.state_scale[:, None]
        self._tuner_input_scale = np.hstack(
            [np.repeat(command_scale, 2, axis=1), np.repeat(state_scale, TUNER_INPUTS - 2, axis=1)]
        )
        self._identifier_input_scale = np.hstack([command_scale, state_scale, state_scale])
        if settings.actor_loss not in ("paper", "reference_code"):
            raise ValueError(f"unknown actor_loss {settings.actor_loss!r}")
        self._reference_actor_loss = settings.actor_loss == "reference_code"
        self._constants = _LossConstants(
            two_w_estimate=2.0 * settings.w_estimate,
            minus_two_w_critic=-2.0 * settings.w_critic,
            spread_weight=settings.w_spread * _SQRT_2_PI_E,
            two_match_sq=2.0 * settings.sigma_match_weight**2,
        )
        self._all_axes = np.ones(n, dtype=bool)
        # Buffers of :meth:`gradients`, overwritten every call: z(k) and z(k+1), dL/d(identifier out).
        self._identifier_batch = np.empty((2, n, 1, IDENTIFIER_INPUTS))
        self._identifier_output_grad = np.empty((n, 1, 3))

    def load_arrays(
        self,
        params: FloatArray,
        adam_m: FloatArray,
        adam_v: FloatArray,
        adam_steps: NDArray[np.int64],
        adam_v_max: FloatArray,
    ) -> None:
        """Replace weights and optimiser state in place (the bound network views stay valid)."""
        for name, current, new in (
            ("params", self.params, params),
            ("adam_m", self.adam_m, adam_m),
            ("adam_v", self.adam_v, adam_v),
            ("adam_v_max", self.adam_v_max, adam_v_max),
        ):
            if new.shape != current.shape:
                raise ValueError(f"{name} has shape {new.shape}, expected {current.shape}")
            np.copyto(current, new)
        self.adam_steps[...] = adam_steps

    # -- forward -------------------------------------------------------------------------------

    def tuner_input(
        self,
        commands: tuple[FloatArray, FloatArray],
        states: tuple[FloatArray, FloatArray],
        errors: FloatArray,
    ) -> FloatArray:
        """Scaled tuner input (axes, 7) from (u(k-1), u(k-2)), (s(k-1), s(k-2)) and errors (axes, 3)."""
        x = np.empty((self.settings.n_axes, TUNER_INPUTS))
        x[:, 0] = commands[0]
        x[:, 1] = commands[1]
        x[:, 2] = states[0]
        x[:, 3] = states[1]
        x[:, 4:] = errors
        x /= self._tuner_input_scale
        return x

    def dynamic_gains(self, tuner_input: FloatArray) -> tuple[FloatArray, TunerTrace]:
        """K_d (axes, 3), bounded by K_dom by construction; zero on axes where it is not finite."""
        acts = self._tuner.forward(tuner_input[:, None, :])
        squashed = np.tanh(acts[-1][:, 0, :])
        gains = self.settings.dynamic_domain * squashed
        if not math.isfinite(gains.sum()):
            bad = ~np.isfinite(gains.sum(axis=1))
            self.zeroed_gains += bad
            gains = np.where(bad[:, None], 0.0, gains)
        return gains, TunerTrace(acts, squashed)

    def identifier_input(
        self, command: FloatArray, state: FloatArray, previous_state: FloatArray
    ) -> FloatArray:
        """Scaled identifier input (axes, 3) from u(k), s(k-1), s(k-2)."""
        z = np.empty((self.settings.n_axes, IDENTIFIER_INPUTS))
        z[:, 0] = command
        z[:, 1] = state
        z[:, 2] = previous_state
        z /= self._identifier_input_scale
        return z

    # -- learning ------------------------------------------------------------------------------

    def learn(self, transition: Transition, active: BoolArray) -> LearnStats:
        """One Adam step of L_t = L_a + L_c on every ``active`` axis (see :meth:`gradients`)."""
        noise = self.rng.standard_normal(self.settings.n_axes)
        stats, grads = self.gradients(transition, noise)
        finite = np.isfinite(stats.loss + grads.sum(axis=1))
        updated = self._adam(grads, active & finite)
        return stats._replace(updated=updated)

    def gradients(self, transition: Transition, noise: FloatArray) -> tuple[LearnStats, FloatArray]:
        """L_t and dL_t/dparams (axes, n_params) for one transition; changes no weight.

        ``noise`` is eps ~ N(0, 1) (axes,) of the sample s_m = mu + sigma eps. The returned gradient
        array is the learner's own buffer, overwritten by the next call.
        """
        tr = transition
        st = self.settings
        c = self._constants
        scale = st.state_scale

        # z(k) and z(k+1) in one pass, (2, axes, 1, 3): [0] is the transition, [1] only gives v(k+1).
        z = self._identifier_batch
        z[0, :, 0, :] = tr.identifier_input
        z[1, :, 0, :] = tr.next_identifier_input
        acts = self._identifier.forward(z)
        out = acts[-1][0, :, 0, :]  # (axes, 3): mu, sigma pre-activation, v
        mean = out[:, 0]
        spread_tanh = np.tanh(out[:, 1])
        value = out[:, 2]
        sigma = self._sigma_domain_scaled * (1.0 + spread_tanh)
        estimate = mean + sigma * noise

        est_error = estimate - tr.measured / scale
        track_error = estimate - tr.reference / scale
        effort = tr.identifier_input[:, 0]
        est_change = est_error - tr.previous_estimate_error
        est_error_sq = est_error**2
        reward = -(
            st.r_estimate * est_error_sq
            + st.r_estimate_rate * est_change**2
            + st.r_effort * effort**2
            + st.r_tracking * track_error**2
        )
        td_error = reward + st.gamma * acts[-1][1, :, 0, 2] - value
        weight = st.eta + np.abs(td_error)

        # dL/d(identifier outputs) of sample 0 only; v(k+1) is a constant target. Per actor loss:
        # dL/dmu into column 0 and dL/dsigma, then through sigma's tanh into column 1.
        d_out = self._identifier_output_grad
        if self._reference_actor_loss:
            mean_error = mean - tr.measured / scale
            mismatch = sigma - np.abs(mean_error)
            loss = (
                st.w_estimate * mean_error**2 * weight
                + (st.sigma_match_weight * mismatch) ** 2
                + c.spread_weight * sigma
                + st.w_critic * td_error**2
            )
            d_mismatch = c.two_match_sq * mismatch
            d_out[:, 0, 0] = c.two_w_estimate * weight * mean_error - d_mismatch * np.sign(mean_error)
            d_sigma = d_mismatch + c.spread_weight
        else:
            loss = st.w_estimate * est_error_sq * weight + c.spread_weight * sigma + st.w_critic * td_error**2
            d_estimate = c.two_w_estimate * weight * est_error
            d_out[:, 0, 0] = d_estimate
            d_sigma = d_estimate * noise + c.spread_weight
        d_out[:, 0, 1] = d_sigma * self._sigma_domain_scaled * (1.0 - spread_tanh**2)
        d_out[:, 0, 2] = c.minus_two_w_critic * td_error
        d_z = self._identifier.backward([a[0] for a in acts], d_out)
        assert d_z is not None

        # Through u only: du/dK_d is the error of each term (zero where the command saturates).
        d_command = d_z[:, 0, 0] / st.command_scale
        d_tuner_out = (d_command[:, None] * tr.gain_slope) * st.dynamic_domain * (1.0 - tr.trace.squashed**2)
        self._tuner.backward(tr.trace.activations, d_tuner_out[:, None, :], input_grad=False)
        self._grads *= self._param_mask

        stats = LearnStats(
            estimate=estimate * scale,
            mean=mean * scale,
            sigma=sigma * scale,
            value=value,
            reward=reward,
            td_error=td_error,
            loss=loss,
            updated=self._all_axes,
        )
        return stats, self._grads

    def _adam(self, grads: FloatArray, ok: BoolArray) -> BoolArray:
        st = self.settings
        b1, b2 = st.adam_beta1, st.adam_beta2
        m, v, v_max, new_params, scratch = self._adam_scratch
        # m = b1 m + (1 - b1) g and v = b2 v + (1 - b2) g^2, into scratch buffers (no allocation).
        np.multiply(self.adam_m, b1, out=m)
        np.multiply(grads, 1.0 - b1, out=scratch)
        m += scratch
        np.multiply(grads, grads, out=scratch)
        scratch *= 1.0 - b2
        np.multiply(self.adam_v, b2, out=v)
        v += scratch
        t = (self.adam_steps + 1).astype(np.float64)
        root_c2 = np.sqrt(1.0 - b2**t)
        step_size = st.learning_rate * root_c2 / (1.0 - b1**t)
        # Standard Adam, lr * m_hat / (sqrt(v_hat) + eps), with both bias corrections folded in;
        # AMSGrad puts the largest v so far in the denominator (as torch's amsgrad=True does).
        if st.adam_amsgrad:
            np.maximum(self.adam_v_max, v, out=v_max)
            np.sqrt(v_max, out=scratch)
        else:
            np.sqrt(v, out=scratch)
        scratch += (st.adam_epsilon * root_c2)[:, None]
        np.multiply(m, step_size[:, None], out=new_params)
        new_params /= scratch
        np.subtract(self.params, new_params, out=new_params)
        ok = ok & np.isfinite(new_params.sum(axis=1))
        if ok.all():
            self.params[...] = new_params
            # The moments' buffers trade places with the scratch ones (nothing else holds them).
            if st.adam_amsgrad:
                v_max, self.adam_v_max = self.adam_v_max, v_max
            self._adam_scratch = (self.adam_m, self.adam_v, v_max, new_params, scratch)
            self.adam_m, self.adam_v = m, v
            self.adam_steps += 1
        else:
            self.skipped_updates += ~ok
            rows = ok[:, None]
            np.copyto(self.params, new_params, where=rows)
            np.copyto(self.adam_m, m, where=rows)
            np.copyto(self.adam_v, v, where=rows)
            if st.adam_amsgrad:
                np.copyto(self.adam_v_max, v_max, where=rows)
            self.adam_steps[ok] += 1
        return ok


@dataclass(frozen=True)
class _LossConstants:
    """Per-axis products of hyper-parameters that the loss and its gradient use every step."""

    two_w_estimate: FloatArray
    minus_two_w_critic: FloatArray
    spread_weight: FloatArray
    two_match_sq: float  # 2 c^2 of the reference_code actor loss


def _identifier_masks(hidden: int) -> list[FloatArray | None]:
    """Block structure of the side-by-side actor (first half) and critic (second half)."""
    square = np.zeros((2 * hidden, 2 * hidden))
    square[:hidden, :hidden] = 1.0
    square[hidden:, hidden:] = 1.0
    out = np.zeros((2 * hidden, 3))
    out[:hidden, :2] = 1.0  # actor -> mu, sigma
    out[hidden:, 2] = 1.0  # critic -> v
    return [None, square, out]
