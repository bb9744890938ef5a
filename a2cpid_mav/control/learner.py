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

The per-step arithmetic (the tuner's forward pass, the identifier's, the loss, the backward pass and
Adam) runs in ``_kernel.c``, one loop over the axes; this module owns every array and the kernel
writes only the ones it is given. In numpy the same step was about 130 calls on arrays of four rows,
about 120 us of a 267 us control period (docs/experiments.md, "Speed").
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from a2cpid_mav.config import Config
from a2cpid_mav.control.networks import MlpSpec, ParamLayout

_REBUILD = "install the package again (pip install -e . in a checkout; a C compiler and the Python headers)"
try:
    from a2cpid_mav.control import _kernel
except ImportError as exc:  # a checkout that was never installed, or whose build failed
    raise ImportError(f"the learner's C kernel (control/_kernel.c) is not built: {_REBUILD}") from exc


def _refuse_a_stale_kernel(source: Path, built: Path) -> None:
    """A _kernel.c edited or pulled after the build would otherwise run its old code (checked in a
    checkout only: an installed copy carries no source, and its files' times are the copy's)."""
    if source.is_file() and built.is_file() and source.stat().st_mtime > built.stat().st_mtime:
        raise ImportError(f"{source} is newer than its build {built.name}: {_REBUILD}")


_PACKAGE_ROOT = Path(__file__).resolve().parents[2]
if (_PACKAGE_ROOT / "pyproject.toml").is_file():
    _refuse_a_stale_kernel(Path(__file__).with_name("_kernel.c"), Path(_kernel.__file__ or ""))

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
    """What the backward pass needs from the forward pass that produced K_d: one row per axis,
    [x (7), h1, h2, tanh output (3)] (``values``, (axes, 7 + 2 tuner_hidden + 3))."""

    values: FloatArray

    @property
    def tuner_input(self) -> FloatArray:
        """x, the scaled tuner input (axes, 7)."""
        return self.values[:, :TUNER_INPUTS]

    @property
    def squashed(self) -> FloatArray:
        """tanh of the tuner's output (axes, 3): K_d / K_dom."""
        return self.values[:, -3:]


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
    """Weights, Adam moments and the A2CPID forward / backward pass for a batch of axes.

    The per-step arithmetic runs in C (``_kernel.c``, which follows this module's maths line by
    line); this class owns every array it reads and writes, and the kernel keeps nothing between calls.
    """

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
        # The kernel writes into these arrays in place: they are never replaced, only overwritten.
        self.adam_m: FloatArray = np.zeros((n, layout.size))
        self.adam_v: FloatArray = np.zeros((n, layout.size))
        self.adam_v_max: FloatArray = np.zeros((n, layout.size))  # AMSGrad's running maximum of adam_v
        self.adam_steps = np.zeros(n, dtype=np.int64)
        self.skipped_updates = np.zeros(n, dtype=np.int64)
        self.zeroed_gains = np.zeros(n, dtype=np.int64)
        self._grads = np.zeros_like(self.params)
        self._adam_scratch = np.zeros(3 * layout.size)  # an axis' new weights, m and v before they commit
        if settings.actor_loss not in ("paper", "reference_code"):
            raise ValueError(f"unknown actor_loss {settings.actor_loss!r}")
        self._reference_actor_loss = settings.actor_loss == "reference_code"
        self._layout = _kernel_layout(n, layout.size, settings, self.tuner_spec, self.identifier_spec)
        self._constants = _kernel_constants(settings)
        self._optimiser = (
            self.params,
            self.adam_m,
            self.adam_v,
            self.adam_v_max,
            self.adam_steps,
            self.skipped_updates,
            settings.adam_beta1,
            settings.adam_beta2,
            settings.adam_epsilon,
            settings.adam_amsgrad,
        )
        self.trace_width = TUNER_INPUTS + 2 * h_st + 3  # columns of a TunerTrace
        # Per-column divisors of the scaled inputs: commands by command_scale, the rest by state_scale.
        command_scale, state_scale = settings.command_scale[:, None], settings.state_scale[:, None]
        self._tuner_input_scale = np.hstack(
            [np.repeat(command_scale, 2, axis=1), np.repeat(state_scale, TUNER_INPUTS - 2, axis=1)]
        )
        self._identifier_input_scale = np.hstack([command_scale, state_scale, state_scale])

    def load_arrays(
        self,
        params: FloatArray,
        adam_m: FloatArray,
        adam_v: FloatArray,
        adam_steps: NDArray[np.int64],
        adam_v_max: FloatArray,
    ) -> None:
        """Replace weights and optimiser state in place (the arrays themselves are kept)."""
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
        n = self.settings.n_axes
        trace = np.empty((n, self.trace_width))
        gains = np.empty((n, 3))
        _kernel.tuner_forward(
            self._layout,
            self._constants,
            self.params,
            _float_buffer(tuner_input, (n, TUNER_INPUTS)),
            trace,
            gains,
        )
        if not math.isfinite(gains.sum()):
            bad = ~np.isfinite(gains.sum(axis=1))
            self.zeroed_gains += bad
            gains[bad] = 0.0
        return gains, TunerTrace(trace)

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
        """One Adam step of L_t = L_a + L_c on every ``active`` axis whose loss and gradient are
        finite (see :meth:`gradients`); ``updated`` says which axes stepped."""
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
        n = self.settings.n_axes
        stats = np.empty((7, n))  # the rows of LearnStats but updated
        _kernel.gradients(
            self._layout,
            self._constants,
            self.params,
            self._param_mask,
            self._reference_actor_loss,
            _float_buffer(tr.trace.values, (n, self.trace_width)),
            _float_buffer(tr.gain_slope, (n, 3)),
            _float_buffer(tr.identifier_input, (n, IDENTIFIER_INPUTS)),
            _float_buffer(tr.next_identifier_input, (n, IDENTIFIER_INPUTS)),
            _float_buffer(tr.measured, (n,)),
            _float_buffer(tr.reference, (n,)),
            _float_buffer(tr.previous_estimate_error, (n,)),
            _float_buffer(noise, (n,)),
            self._grads,
            stats,
        )
        estimate, mean, sigma, value, reward, td_error, loss = stats
        updated = np.ones(n, dtype=np.bool_)
        return LearnStats(estimate, mean, sigma, value, reward, td_error, loss, updated), self._grads

    def _adam(self, grads: FloatArray, ok: BoolArray) -> BoolArray:
        """One Adam step with ``grads`` on the ``ok`` axes; the axes that stepped (an axis whose new
        weights would not be finite keeps its weights and moments, and is counted as skipped)."""
        stepped = np.array(ok, dtype=np.bool_)
        _kernel.adam(
            self._layout,
            self._constants,
            *self._optimiser,
            _float_buffer(grads, self.params.shape),
            stepped,
            self._adam_scratch,
        )
        return stepped


def _float_buffer(values: FloatArray, shape: tuple[int, ...]) -> FloatArray:
    """``values`` as the C-contiguous float64 array of ``shape`` the kernel reads (itself when it
    already is one); a ValueError for another shape (the kernel checks only the number of items)."""
    if values.shape != shape:
        raise ValueError(f"array of shape {values.shape}, expected {shape}")
    if values.dtype == np.float64 and values.flags.c_contiguous:
        return values
    return np.ascontiguousarray(values, dtype=np.float64)


def _kernel_layout(
    n_axes: int, n_params: int, settings: LearnerSettings, tuner: MlpSpec, identifier: MlpSpec
) -> NDArray[np.int64]:
    """The network sizes and layer offsets, in the order ``_kernel.c``'s LAYOUT_* gives them."""
    offsets = [(layer.weight_offset, layer.bias_offset) for layer in (*tuner.layers, *identifier.layers)]
    values = [n_axes, n_params, settings.tuner_hidden, settings.identifier_hidden]
    return np.array(values + [o for pair in offsets for o in pair], dtype=np.int64)


def _kernel_constants(st: LearnerSettings) -> FloatArray:
    """Per-axis hyper-parameters (axes, 17), in the order ``_kernel.c``'s CONST_* gives them."""
    columns = [
        st.state_scale,
        st.command_scale,
        st.sigma_domain / st.state_scale,
        st.gamma,
        st.eta,
        st.w_estimate,
        st.w_critic,
        st.w_spread * _SQRT_2_PI_E,
        st.r_estimate,
        st.r_estimate_rate,
        st.r_effort,
        st.r_tracking,
        np.full(st.n_axes, st.sigma_match_weight),
        st.learning_rate,
    ]
    return np.ascontiguousarray(np.column_stack([*columns, st.dynamic_domain]), dtype=np.float64)


def _identifier_masks(hidden: int) -> list[FloatArray | None]:
    """Block structure of the side-by-side actor (first half) and critic (second half)."""
    square = np.zeros((2 * hidden, 2 * hidden))
    square[:hidden, :hidden] = 1.0
    square[hidden:, hidden:] = 1.0
    out = np.zeros((2 * hidden, 3))
    out[:hidden, :2] = 1.0  # actor -> mu, sigma
    out[hidden:, 2] = 1.0  # critic -> v
    return [None, square, out]
