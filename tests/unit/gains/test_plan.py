"""Review and refusals: bounds, non-finite, maximum step, armed; unchanged params are not sent."""

from __future__ import annotations

import math

import pytest

from a2cpid_mav.gains.conversion import Target
from a2cpid_mav.gains.plan import CurrentValue, build_plan, change_pct, review_table


def _target(value: float, lo: float = 0.5, hi: float = 40.0) -> Target:
    return Target("roll", "angle_p", "ATC_ANG_RLL_P", "kp", value, lo, hi)


def _plan(value: float, old: float = 4.5, **kw):  # type: ignore[no-untyped-def]
    kw.setdefault("max_change_pct", 50.0)
    kw.setdefault("armed", False)
    kw.setdefault("allow_armed", False)
    return build_plan([_target(value)], {"ATC_ANG_RLL_P": CurrentValue(old, 9)}, **kw)


def test_a_change_within_limits_is_accepted() -> None:
    plan = _plan(5.0)
    assert not plan.refused
    assert [c.param for c in plan.to_apply] == ["ATC_ANG_RLL_P"]
    assert plan.changes[0].change_pct == pytest.approx(100 * 0.5 / 4.5)
    assert "ok" in review_table(plan)


@pytest.mark.parametrize(
    ("value", "old", "kwargs", "reason"),
    [
        (math.nan, 4.5, {}, "non-finite"),
        (math.inf, 4.5, {}, "non-finite"),
        (0.3, 0.4, {}, "outside the profile bounds"),
        (41.0, 40.0, {}, "outside the profile bounds"),
        (7.0, 4.5, {}, "above the maximum step 50"),
        (2.0, 4.5, {}, "above the maximum step 50"),
        (5.0, 4.5, {"armed": True}, "armed"),
        (5.0, math.nan, {}, "not finite"),
    ],
)
def test_refusals(value: float, old: float, kwargs: dict[str, object], reason: str) -> None:
    plan = _plan(value, old, **kwargs)
    assert plan.refused
    assert any(reason in r for r in plan.refusals), plan.refusals


def test_max_change_override_and_allow_armed() -> None:
    assert not _plan(7.0, max_change_pct=60.0).refused
    assert not _plan(5.0, armed=True, allow_armed=True).refused
    assert not _plan(30.0, max_change_pct=None).refused


def test_unchanged_params_are_not_applied() -> None:
    plan = _plan(4.5)
    assert not plan.refused and plan.to_apply == ()
    assert "unchanged" in review_table(plan)


def test_change_from_zero_is_unbounded() -> None:
    assert change_pct(0.0, 0.1) == math.inf
    assert change_pct(0.0, 0.0) == 0.0
    assert change_pct(0.135, 0.135000005) == 0.0  # same float32
