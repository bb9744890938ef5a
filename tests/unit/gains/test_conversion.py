"""Known answers of the gain -> parameter conversions, and the cascade identity they rest on."""

from __future__ import annotations

import math

import numpy as np
import pytest

from a2cpid_mav.gains.conversion import Gains, apply_formula, convert
from a2cpid_mav.gains.profile import load_profile

FS = {"roll": 3.188, "pitch": 3.188, "yaw": 0.1528}


def _by_param(result):  # type: ignore[no-untyped-def]
    return {t.param: t.value for t in result.targets}


def test_torque_mode_known_answers() -> None:
    gains = {"roll": Gains(0.5, 0.1, 0.2), "pitch": Gains(0.6, 0.0, 0.3), "yaw": Gains(3.0, 0.05, 0.3)}
    got = _by_param(convert("torque", gains, load_profile("ardupilot").torque, FS))
    # Hand-computed: rate P = Kd / FS, angle P = Kp / Kd, rate I = Ki / (angle P FS).
    assert got["ATC_RAT_RLL_P"] == pytest.approx(0.2 / 3.188)
    assert got["ATC_ANG_RLL_P"] == pytest.approx(2.5)
    assert got["ATC_RAT_RLL_I"] == pytest.approx(0.1 / (2.5 * 3.188))
    assert got["ATC_RAT_PIT_P"] == pytest.approx(0.0941028858)
    assert got["ATC_ANG_PIT_P"] == pytest.approx(2.0)
    assert got["ATC_RAT_PIT_I"] == 0.0
    assert got["ATC_RAT_YAW_P"] == pytest.approx(1.963350785)
    assert got["ATC_ANG_YAW_P"] == pytest.approx(10.0)
    assert got["ATC_RAT_YAW_I"] == pytest.approx(0.05 / (10.0 * 0.1528))


def test_rates_mode_is_one_to_one_and_ki_kd_are_shown_not_pushed() -> None:
    gains = {"roll": Gains(4.2, 0.3, 0.05), "z": Gains(15.0, 2.0, 15.0)}
    result = convert("rates", gains, load_profile("ardupilot").rates)
    assert _by_param(result) == {"ATC_ANG_RLL_P": 4.2}
    shown = {(u.axis, u.gain) for u in result.unmapped}
    assert shown == {("roll", "ki"), ("roll", "kd"), ("z", "kp"), ("z", "ki"), ("z", "kd")}


def test_px4_uses_px4_names() -> None:
    got = _by_param(convert("torque", {"roll": Gains(0.5, 0.0, 0.2)}, load_profile("px4").torque, FS))
    assert set(got) == {"MC_ROLL_P", "MC_ROLLRATE_P", "MC_ROLLRATE_I"}


def test_the_cascade_with_converted_params_reproduces_the_torque_pid() -> None:
    """RATE_P (ANG_P e - r) + RATE_I ANG_P int(e) == (Kp e - Kd r + Ki int(e)) / FS for any e, r, int(e)."""
    rng = np.random.default_rng(3)
    for _ in range(50):
        kp, ki, kd = rng.uniform(0.1, 5.0, 3)
        fs = rng.uniform(0.1, 5.0)
        g = Gains(kp, ki, kd)
        ang_p = apply_formula("kp/kd", g, fs)
        rate_p = apply_formula("kd/full_scale", g, fs)
        rate_i = apply_formula("ki*kd/(kp*full_scale)", g, fs)
        e, r, ie = rng.normal(size=3)
        cascade = rate_p * (ang_p * e - r) + rate_i * ang_p * ie
        assert cascade == pytest.approx((kp * e - kd * r + ki * ie) / fs)


def test_zero_kd_gives_a_non_finite_angle_p() -> None:
    assert math.isinf(apply_formula("kp/kd", Gains(1.0, 0.0, 0.0), 1.0))
    assert math.isnan(apply_formula("kp/kd", Gains(0.0, 0.0, 0.0), 1.0))


def test_torque_formula_without_full_scale_is_an_error() -> None:
    with pytest.raises(ValueError, match="full scale"):
        apply_formula("kd/full_scale", Gains(1.0, 0.0, 1.0), None)
