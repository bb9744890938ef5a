"""The review of a push: every parameter's old and new value, the change, and why a push is refused.

Pure: the current values come in as data. A plan is refused as a whole when any new value is non-finite
or outside the profile bounds, when any change exceeds the maximum step, or when the vehicle is armed
(unless allowed); nothing is then sent. The change of a parameter is ``(new - old) / |old|`` in percent;
from an old value of 0 any non-zero new value is an unbounded change.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass

from a2cpid_mav.gains.conversion import Target, Unmapped
from a2cpid_mav.mavlink.params import to_float32, values_match

__all__ = ["CurrentValue", "ParamChange", "Plan", "build_plan", "change_pct", "review_table"]


@dataclass(frozen=True)
class CurrentValue:
    """A parameter as the vehicle reported it: value (float32) and MAV_PARAM_TYPE."""

    value: float
    type: int


@dataclass(frozen=True)
class ParamChange:
    """One reviewed parameter; ``problems`` lists why it may not be pushed (empty: fine)."""

    param: str
    old: float
    new: float
    param_type: int
    what: str  # where the value comes from, e.g. "roll angle_p = kp/kd"
    problems: tuple[str, ...] = ()

    @property
    def change_pct(self) -> float:
        return change_pct(self.old, self.new)

    @property
    def unchanged(self) -> bool:
        return math.isfinite(self.new) and values_match(self.new, self.old)


@dataclass(frozen=True)
class Plan:
    changes: tuple[ParamChange, ...]
    unmapped: tuple[Unmapped, ...]
    refusals: tuple[str, ...]  # every reason the whole push is refused
    max_change_pct: float

    @property
    def refused(self) -> bool:
        return bool(self.refusals)

    @property
    def to_apply(self) -> tuple[ParamChange, ...]:
        return tuple(c for c in self.changes if not c.unchanged)


def change_pct(old: float, new: float) -> float:
    """Relative change [%]; ``inf`` from 0 to non-zero, ``nan`` if either value is non-finite."""
    if not (math.isfinite(old) and math.isfinite(new)):
        return math.nan
    if values_match(new, old):
        return 0.0
    if old == 0.0:
        return math.copysign(math.inf, new)
    return 100.0 * (new - old) / abs(old)


def build_plan(
    targets: Iterable[Target],
    current: Mapping[str, CurrentValue],
    *,
    max_change_pct: float | None,
    armed: bool,
    allow_armed: bool,
    unmapped: Iterable[Unmapped] = (),
) -> Plan:
    """Review ``targets`` against the ``current`` values; ``max_change_pct`` None = no step limit."""
    changes: list[ParamChange] = []
    refusals: list[str] = []
    for t in targets:
        cur = current[t.param]
        new = to_float32(t.value) if math.isfinite(t.value) else t.value
        problems: list[str] = []
        if not math.isfinite(new):
            problems.append(f"non-finite value {new!r} (from {t.conversion})")
        elif not t.min <= new <= t.max:
            problems.append(f"outside the profile bounds [{t.min:g}, {t.max:g}]")
        elif not math.isfinite(cur.value):
            problems.append(f"the vehicle's value {cur.value!r} is not finite")
        else:
            pct = change_pct(cur.value, new)
            if max_change_pct is not None and abs(pct) > max_change_pct:
                problems.append(f"change {pct:+.1f} % above the maximum step {max_change_pct:g} %")
        what = f"{t.axis} {t.role} = {t.conversion}" if t.axis else t.conversion
        changes.append(ParamChange(t.param, cur.value, new, cur.type, what, tuple(problems)))
        refusals += [f"{t.param}: {p}" for p in problems]
    if armed and not allow_armed:
        refusals.append(
            "the vehicle is armed (its heartbeat says so): land and disarm, or pass --allow-armed"
        )
    step = math.inf if max_change_pct is None else max_change_pct
    return Plan(tuple(changes), tuple(unmapped), tuple(refusals), step)


def _num(v: float) -> str:
    return f"{v:.6g}" if math.isfinite(v) else str(v)


def review_table(plan: Plan) -> str:
    """The review as text: param, old, new, change %, status; then the gains not pushed."""
    rows = [f"{'param':16} {'old':>12} {'new':>12} {'change':>9}  {'from':36} status"]
    for c in plan.changes:
        pct = c.change_pct
        pct_text = f"{pct:+8.1f}%" if math.isfinite(pct) else f"{pct!s:>9}"
        status = "REFUSED: " + "; ".join(c.problems) if c.problems else ("unchanged" if c.unchanged else "ok")
        rows.append(f"{c.param:16} {_num(c.old):>12} {_num(c.new):>12} {pct_text}  {c.what:36} {status}")
    for u in plan.unmapped:
        rows.append(f"  not pushed: {u.axis} {u.gain} = {_num(u.value)} ({u.reason})")
    step = "none" if math.isinf(plan.max_change_pct) else f"{plan.max_change_pct:g} %"
    rows.append(f"maximum step {step}; {len(plan.to_apply)} of {len(plan.changes)} params would change")
    return "\n".join(rows)
