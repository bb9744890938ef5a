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
        (5e299, 4.5, {}, "outside the profile bounds"),  # beyond float32: no OverflowError from packing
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


def _angle_p_targets(*values: float) -> tuple[list[Target], dict[str, CurrentValue]]:
    names = {"roll": "ATC_ANG_RLL_P", "pitch": "ATC_ANG_PIT_P", "yaw": "ATC_ANG_YAW_P"}
    targets = [
        Target(axis, "angle_p", name, "kp", value, 0.5, 40.0)
        for (axis, name), value in zip(names.items(), values, strict=True)
    ]
    return targets, {name: CurrentValue(4.5, 9) for name in names.values()}


def test_the_footer_does_not_count_a_refused_change_as_one_that_would_change() -> None:
    targets, current = _angle_p_targets(4.7, 4.6, 2.5)  # yaw -44 % over a maximum step of 20 %
    footer = review_table(build_plan(targets, current, max_change_pct=20.0, armed=False, allow_armed=False))
    assert (
        footer.splitlines()[-1] == "maximum step 20 %; 3 of 3 params differ, 1 refused: nothing will be sent"
    )
    armed = review_table(build_plan(targets, current, max_change_pct=50.0, armed=True, allow_armed=False))
    assert armed.splitlines()[-1] == (
        "maximum step 50 %; 3 of 3 params differ, the vehicle is armed: nothing will be sent"
    )
    fine = review_table(build_plan(targets, current, max_change_pct=50.0, armed=False, allow_armed=False))
    assert fine.splitlines()[-1] == "maximum step 50 %; 3 of 3 params would change"


def test_armed_refuses_only_when_something_would_change() -> None:
    unchanged = _plan(4.5, armed=True)
    assert not unchanged.refused and unchanged.to_apply == ()
    assert "0 of 1 params would change" in review_table(unchanged)
    assert _plan(5.0, armed=True).refused  # a real change while armed still is


def test_the_review_tells_the_learned_part_from_the_static_gains_mismatch() -> None:
    # Yaw: the vehicle has 4.5, the static gain alone gives 2.5, learning moved it to 2.49879; roll: the
    # static gain matches the vehicle, all of the change is learned.
    targets, current = _angle_p_targets(4.7, 4.5, 2.49879)
    static = {"ATC_ANG_RLL_P": 4.5, "ATC_ANG_PIT_P": 4.5, "ATC_ANG_YAW_P": 2.5}
    plan = build_plan(targets, current, max_change_pct=50.0, armed=False, allow_armed=False, static=static)
    roll, _pitch, yaw = plan.changes
    assert roll.learned_pct == pytest.approx(roll.change_pct) and not roll.mostly_static
    assert yaw.learned_pct == pytest.approx(100 * (2.49879 - 2.5) / 4.5, abs=1e-4) and yaw.mostly_static
    table = review_table(plan).splitlines()
    assert table[0].split()[:5] == ["param", "old", "new", "change", "learned"]
    assert table[3].split()[3:5] == ["-44.5%", "-0.0%"]
    assert table[-2].startswith("note: 1 of 2 changes come mostly from the static gains (axes.*.static)")


def test_without_static_gains_there_is_no_learned_column() -> None:
    table = review_table(_plan(5.0))
    assert "learned" not in table and "note:" not in table


def test_a_change_from_zero_is_not_step_limited_but_bounded() -> None:
    # ATC_RAT_RLL_I at 0 (ArduPilot's I may be 0): any step from it is infinite in %, yet it must be
    # pushable; the profile bounds still hold.
    plan = _plan(0.6, old=0.0)
    assert not plan.refused and [c.new for c in plan.to_apply] == [pytest.approx(0.6)]
    assert "ok (from 0: not step-limited)" in review_table(plan)
    assert "outside the profile bounds" in _plan(41.0, old=0.0).refusals[0]
    assert "from 0" not in review_table(_plan(0.6, old=0.0, max_change_pct=None))  # no limit to tell
