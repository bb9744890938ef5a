"""The review of a push: every parameter's old and new value, the change, and why a push is refused.

Pure: the current values come in as data. A plan is refused as a whole when any new value is non-finite
or outside the profile bounds, when any change exceeds the maximum step, or when the vehicle is armed
(unless allowed) and some parameter would change; nothing is then sent. The change of a parameter is
``(new - old) / |old|`` in percent; from an old value of 0 it is infinite, so a change from 0 is not
step-limited (the maximum step does not apply; the bounds do).
When the source has static gains, the review also tells the part of each change the learned increments
make (``(new - static) / |old|``, static the value of the static gains alone); the rest comes from the
static gains differing from the vehicle's value.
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
    static: float | None = None  # the value of the static gains alone (nothing learned); None: unknown

    @property
    def change_pct(self) -> float:
        return change_pct(self.old, self.new)

    @property
    def learned_pct(self) -> float | None:
        """The learned increments' part of :attr:`change_pct` [% of |old|]; None without static gains."""
        return None if self.static is None else change_pct(self.old, self.new, start=self.static)

    @property
    def unchanged(self) -> bool:
        return math.isfinite(self.new) and values_match(self.new, self.old)

    @property
    def mostly_static(self) -> bool:
        """A change more from the static gains differing from the vehicle's value than from learning."""
        if self.static is None or self.unchanged:
            return False
        return abs(self.static - self.old) > abs(self.new - self.static)


@dataclass(frozen=True)
class Plan:
    changes: tuple[ParamChange, ...]
    unmapped: tuple[Unmapped, ...]
    refusals: tuple[str, ...]  # every reason the whole push is refused
    max_change_pct: float
    armed_refused: bool = False  # one of the refusals: the vehicle is armed
    notes: tuple[str, ...] = ()  # told under the review, no refusal (e.g. a type the vehicle differs on)

    @property
    def refused(self) -> bool:
        return bool(self.refusals)

    @property
    def to_apply(self) -> tuple[ParamChange, ...]:
        return tuple(c for c in self.changes if not c.unchanged)


def change_pct(old: float, new: float, *, start: float | None = None) -> float:
    """Change [% of |old|] from ``start`` (default ``old``) to ``new``; ``inf`` from old 0 to a different
    value, ``nan`` if any value is non-finite."""
    start = old if start is None else start
    if not (math.isfinite(old) and math.isfinite(start) and math.isfinite(new)):
        return math.nan
    if values_match(new, start):
        return 0.0
    if old == 0.0:
        return math.copysign(math.inf, new - start)
    return 100.0 * (new - start) / abs(old)


def build_plan(
    targets: Iterable[Target],
    current: Mapping[str, CurrentValue],
    *,
    max_change_pct: float | None,
    armed: bool,
    allow_armed: bool,
    unmapped: Iterable[Unmapped] = (),
    static: Mapping[str, float] | None = None,
    notes: Iterable[str] = (),
) -> Plan:
    """Review ``targets`` against the ``current`` values; ``max_change_pct`` None = no step limit (nor
    is a change from 0: its percentage is infinite); ``static``: per param the value of the static gains
    alone (the learned part of each change); ``notes``: lines told under the review.

    Armed is a refusal only when some parameter would change: with nothing to set, nothing is refused."""
    changes: list[ParamChange] = []
    refusals: list[str] = []
    static = static or {}
    for t in targets:
        cur = current[t.param]
        new = _as_sent(t.value)  # beyond float32's range: an infinity, outside every bound
        problems: list[str] = []
        if not math.isfinite(t.value):
            problems.append(f"non-finite value {new!r} (from {t.conversion})")
        elif not t.min <= new <= t.max:
            problems.append(f"outside the profile bounds [{t.min:g}, {t.max:g}]")
        elif not math.isfinite(cur.value):
            problems.append(f"the vehicle's value {cur.value!r} is not finite")
        else:
            pct = change_pct(cur.value, new)
            if max_change_pct is not None and cur.value != 0.0 and abs(pct) > max_change_pct:
                problems.append(f"change {pct:+.1f} % above the maximum step {max_change_pct:g} %")
        what = f"{t.axis} {t.role} = {t.conversion}" if t.axis else t.conversion
        base = static.get(t.param)
        base = None if base is None else _as_sent(base)
        changes.append(ParamChange(t.param, cur.value, new, cur.type, what, tuple(problems), base))
        refusals += [f"{t.param}: {p}" for p in problems]
    armed_refused = armed and not allow_armed and any(not c.unchanged for c in changes)
    if armed_refused:
        refusals.append(
            "the vehicle is armed (its heartbeat says so): land and disarm, or pass --allow-armed"
        )
    step = math.inf if max_change_pct is None else max_change_pct
    return Plan(tuple(changes), tuple(unmapped), tuple(refusals), step, armed_refused, tuple(notes))


def _as_sent(value: float) -> float:
    """``value`` as the vehicle would store it (float32); a non-finite one as it is (it is refused)."""
    return to_float32(value)


def _num(v: float) -> str:
    return f"{v:.6g}" if math.isfinite(v) else str(v)


def _pct(pct: float | None) -> str:
    if pct is None:
        return f"{'-':>9}"
    return f"{pct:+8.1f}%" if math.isfinite(pct) else f"{pct!s:>9}"


def _status(c: ParamChange, step_limited: bool) -> str:
    if c.problems:
        return "REFUSED: " + "; ".join(c.problems)
    if c.unchanged:
        return "unchanged"
    return "ok (from 0: not step-limited)" if step_limited and c.old == 0.0 else "ok"


def _summary(plan: Plan) -> str:
    """The footer: the step limit and how many params differ, how many of them are refused and why."""
    step = "none" if math.isinf(plan.max_change_pct) else f"{plan.max_change_pct:g} %"
    counts = f"{len(plan.to_apply)} of {len(plan.changes)} params"
    if not plan.refused:
        return f"maximum step {step}; {counts} would change"
    refused_params = sum(1 for c in plan.changes if c.problems)
    why = [f"{refused_params} refused"] if refused_params else []
    why += ["the vehicle is armed"] if plan.armed_refused else []
    return f"maximum step {step}; {counts} differ, {', '.join(why)}: nothing will be sent"


def _static_note(plan: Plan) -> list[str]:
    """A note when changes come mostly from the static gains rather than from learning."""
    mostly_static = sum(1 for c in plan.to_apply if c.mostly_static)
    if not mostly_static:
        return []
    return [
        f"note: {mostly_static} of {len(plan.to_apply)} changes come mostly from the static gains "
        "(axes.*.static), not from learning",
        "      ('learned': the learned increments' part of the change; the rest: static vs vehicle value)",
    ]


def review_table(plan: Plan) -> str:
    """The review as text: param, old, new, change %, the learned part of it (when the source has static
    gains), status; then the gains not pushed and a footer with the counts."""
    learned = any(c.static is not None for c in plan.changes)
    step_limited = not math.isinf(plan.max_change_pct)
    learned_head = f" {'learned':>9}" if learned else ""
    rows = [f"{'param':16} {'old':>12} {'new':>12} {'change':>9}{learned_head}  {'from':36} status"]
    for c in plan.changes:
        learned_text = f" {_pct(c.learned_pct)}" if learned else ""
        rows.append(
            f"{c.param:16} {_num(c.old):>12} {_num(c.new):>12} {_pct(c.change_pct)}{learned_text}  "
            f"{c.what:36} {_status(c, step_limited)}"
        )
    for u in plan.unmapped:
        rows.append(f"  not pushed: {u.axis} {u.gain} = {_num(u.value)} ({u.reason})")
    rows.append(_summary(plan))
    rows += [f"note: {note}" for note in plan.notes]
    return "\n".join([*rows, *_static_note(plan)])
