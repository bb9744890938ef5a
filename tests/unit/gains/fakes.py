"""An in-memory vehicle parameter store speaking the ParamLink interface, with injectable faults."""

from __future__ import annotations

from dataclasses import dataclass, field

from a2cpid_mav.errors import ParamError, ParamRefusedError
from a2cpid_mav.mavlink.params import ParamValue, to_float32


@dataclass
class FakeLink:
    values: dict[str, float]
    fail_sets: set[str] = field(default_factory=set)  # the next set of these is applied, its echo lost
    refuse: set[str] = field(default_factory=set)  # sets of these names are refused (old value echoed)
    dead_after: int | None = None  # after this many sets, nothing is confirmed any more (link gone)
    sets: list[tuple[str, float]] = field(default_factory=list)
    on_set: object = None

    def read(self, name: str) -> ParamValue:
        if name not in self.values:
            raise ParamError(f"parameter {name}: no PARAM_VALUE")
        return ParamValue(name, self.values[name], 9, 0, len(self.values))

    def probe(self, name: str) -> ParamValue | None:
        return self.read(name) if name in self.values else None

    def set(self, name: str, value: float, param_type: int) -> ParamValue:
        if callable(self.on_set):
            self.on_set(name, value)
        self.sets.append((name, value))
        if name in self.refuse:
            raise ParamRefusedError(name, value, self.values[name])
        self.values[name] = to_float32(value)
        if name in self.fail_sets or (self.dead_after is not None and len(self.sets) > self.dead_after):
            self.fail_sets.discard(name)
            raise ParamError(f"parameter {name}: set not confirmed, no PARAM_VALUE echo")
        return ParamValue(name, self.values[name], param_type, 0, len(self.values))
