"""Gust statistics: stationary std and autocorrelation at lag tau, independent of the step size."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.signal import lfilter

from sitl.wind import AUTHORS_CODE_STD, GUST_PRESETS, GustConfig, GustModel


def _run(cfg: GustConfig, h: float, n: int, seed: int) -> np.ndarray:
    g = GustModel(cfg, np.random.default_rng(seed))
    return np.array([g.step(h) for _ in range(n)])


@pytest.mark.slow
@pytest.mark.parametrize("h", [1e-3, 1e-2])
def test_gauss_markov_std_and_autocorrelation(h: float) -> None:
    cfg = GustConfig(tau_s=0.3, rho=0.5, k_rp=1.0, k_yaw=1.0, k_z=1.0)
    # 2400 s = 8000 time constants on each of 4 independent axes: the sampling error of the
    # estimates below is about a third of the 5 % tolerance.
    n = round(2400.0 / h)
    x = _run(cfg, h, n, seed=1)[n // 100 :]
    lag = round(cfg.tau_s / h)
    d = x - x.mean(axis=0)
    std = float(np.sqrt((d * d).mean()))
    rho_tau = float((d[:-lag] * d[lag:]).sum() / (d * d).sum())
    assert std == pytest.approx(0.5 * math.sqrt(0.15), rel=0.05)
    assert rho_tau == pytest.approx(math.exp(-1.0), rel=0.05)


def test_axis_scales_and_off() -> None:
    cfg = GustConfig(tau_s=0.3, rho=0.5, k_rp=2.0, k_yaw=5.0, k_z=0.0)
    x = _run(cfg, 1e-2, 20, seed=3)
    y = _run(GustConfig(tau_s=0.3, rho=0.5, k_rp=1.0, k_yaw=1.0, k_z=1.0), 1e-2, 20, seed=3)
    assert np.allclose(x[:, 0], 2 * y[:, 0]) and np.allclose(x[:, 2], 5 * y[:, 2])
    assert np.all(x[:, 3] == 0.0)
    assert np.all(_run(GUST_PRESETS["none"], 1e-3, 10, seed=0) == 0.0)


def test_seeded_and_reproducible() -> None:
    cfg = GUST_PRESETS["paper_text"]
    assert np.array_equal(_run(cfg, 1e-3, 100, 5), _run(cfg, 1e-3, 100, 5))
    assert not np.array_equal(_run(cfg, 1e-3, 100, 5), _run(cfg, 1e-3, 100, 6))


def test_authors_code_preset_matches_their_process() -> None:
    # Their code: Euler d += dt (-d / tau + rho q), q ~ U(-0.5, 0.5), tau 3.2, rho 200, dt 0.01.
    rng = np.random.default_rng(0)
    dt, tau, rho = 0.01, 3.2, 200.0
    q = rng.uniform(-0.5, 0.5, 2_000_000)
    d = lfilter([dt * rho], [1.0, -(1.0 - dt / tau)], q)[20_000:]
    assert d.std() == pytest.approx(AUTHORS_CODE_STD, rel=0.05)
    assert pytest.approx(7.31, abs=0.01) == AUTHORS_CODE_STD
    preset = GUST_PRESETS["authors_code"]
    assert preset.std == pytest.approx(AUTHORS_CODE_STD)
    assert preset.tau_s == 3.2 and preset.k_yaw == 5.0
    assert GUST_PRESETS["paper_text"].std == pytest.approx(0.5 * math.sqrt(0.15))
