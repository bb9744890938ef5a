"""Gauss-Markov gusts on the angular accelerations (and optionally z''), exactly discretised.

Continuous model per axis: d' = -d / tau + rho q, q unit-intensity white noise.
Exact discretisation at step h::

    d[k+1] = a d[k] + rho sqrt(tau/2 (1 - a^2)) w[k],   a = exp(-h / tau),  w ~ N(0, 1)

so the stationary std rho sqrt(tau/2) and the autocorrelation exp(-lag / tau) do not depend on h.
The four axes (phi'', theta'', psi'', z'') are independent processes of the same tau and rho, scaled by
k_rp (roll and pitch), k_yaw and k_z at the output.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = ["AUTHORS_CODE_STD", "GUST_PRESETS", "GustConfig", "GustModel", "authors_code_std"]


def authors_code_std(tau_s: float = 3.2, rho: float = 200.0, dt_s: float = 0.01) -> float:
    """Stationary std of the authors' gust: Euler d += dt (-d/tau + rho q), q ~ U(-0.5, 0.5) drawn per step.

    Per step the input has variance (rho dt)^2 / 12 and the pole is 1 - dt/tau, hence
    var = (rho dt)^2 / 12 / (1 - (1 - dt/tau)^2).
    """
    a = 1.0 - dt_s / tau_s
    return math.sqrt((rho * dt_s) ** 2 / 12.0 / (1.0 - a * a))


AUTHORS_CODE_STD = authors_code_std()  # about 7.31 rad/s^2


@dataclass(frozen=True)
class GustConfig:
    """tau_s [s]; rho [rad/s^2 / sqrt(s)]: stationary std = rho sqrt(tau/2); per-axis output scales."""

    tau_s: float = 0.3
    rho: float = 0.0
    k_rp: float = 1.0
    k_yaw: float = 1.0
    k_z: float = 0.0

    @property
    def std(self) -> float:
        return self.rho * math.sqrt(self.tau_s / 2.0)


GUST_PRESETS: dict[str, GustConfig] = {
    "none": GustConfig(rho=0.0),
    # The paper's text: tau 0.3 s, rho 0.5 -> std 0.194 rad/s^2.
    "paper_text": GustConfig(tau_s=0.3, rho=0.5),
    # Same stationary std as the authors' code (tau 3.2 s), yaw x5 as in their code.
    "authors_code": GustConfig(tau_s=3.2, rho=AUTHORS_CODE_STD / math.sqrt(1.6), k_yaw=5.0),
}

_BLOCK = 2048


class GustModel:
    """Stateful gust generator; `step(h)` returns (g_phi, g_theta, g_psi, g_z) for the next step."""

    def __init__(self, cfg: GustConfig, rng: np.random.Generator) -> None:
        self.cfg = cfg
        self.rng = rng
        self.d = [0.0, 0.0, 0.0, 0.0]
        self._h = -1.0
        self._a = 0.0
        self._c = 0.0
        self._buf: list[list[float]] = []
        self._i = _BLOCK

    def reconfigure(self, cfg: GustConfig) -> None:
        if cfg != self.cfg:
            self.cfg = cfg
            self._h = -1.0

    def _draw(self) -> list[float]:
        if self._i >= _BLOCK:
            self._buf = self.rng.standard_normal((_BLOCK, 4)).tolist()
            self._i = 0
        w = self._buf[self._i]
        self._i += 1
        return w

    def step(self, h: float) -> tuple[float, float, float, float]:
        cfg = self.cfg
        if cfg.rho == 0.0:
            return (0.0, 0.0, 0.0, 0.0)
        if h != self._h:
            self._h = h
            self._a = math.exp(-h / cfg.tau_s)
            self._c = cfg.rho * math.sqrt(cfg.tau_s / 2.0 * (1.0 - self._a * self._a))
        a, c, d = self._a, self._c, self.d
        w = self._draw()
        d[0] = a * d[0] + c * w[0]
        d[1] = a * d[1] + c * w[1]
        d[2] = a * d[2] + c * w[2]
        d[3] = a * d[3] + c * w[3]
        return (cfg.k_rp * d[0], cfg.k_rp * d[1], cfg.k_yaw * d[2], cfg.k_z * d[3])
