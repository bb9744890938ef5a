"""Parameter protocol exchanges (read by name, set with echo confirmation, fetch the whole list), no I/O.

On the wire a parameter name is at most 16 ASCII characters, NUL padded (no NUL when exactly 16).
Values travel as float32; gains are MAV_PARAM_TYPE_REAL32 (9). Integer types are passed through as the
C-cast float (ArduPilot's PARAM_ENCODE_C_CAST); PX4's byte-wise integer encoding is not implemented.

A PARAM_SET is confirmed only by a PARAM_VALUE from the target with the same name and the same value
within float32 tolerance (:func:`values_match`). An echo of the same name with a different value is the
vehicle's refusal (it reports the value it kept) and fails with :class:`ParamRefusedError`. Caveat: a
PARAM_VALUE of that name sent for another reason (a concurrent list download) before the vehicle
processed our PARAM_SET also reads as a refusal; do not run a list fetch and a set at the same time.
"""

from __future__ import annotations

import math
import struct
from collections.abc import Mapping
from dataclasses import dataclass

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from a2cpid_mav.errors import A2cpidError, ParamError, ParamRefusedError
from a2cpid_mav.mavlink.codec import MavMessage
from a2cpid_mav.mavlink.exchange import RetryingExchange, RetryPolicy

__all__ = [
    "MAV_PARAM_TYPE_REAL32",
    "PARAM_NAME_LEN",
    "ParamListFetcher",
    "ParamReader",
    "ParamSetTransaction",
    "ParamValue",
    "decode_param_name",
    "encode_param_name",
    "to_float32",
    "values_match",
]

PARAM_NAME_LEN = 16
MAV_PARAM_TYPE_REAL32 = 9

# Two float32 ulps: a value that survived one float32 round trip compares equal, a real change does not.
_F32_REL_TOL = 2.0 * 2.0**-23
_F32_ABS_TOL = 1e-30


@dataclass(frozen=True)
class ParamValue:
    """One PARAM_VALUE: ``value`` as the vehicle reported it (float32), ``index`` of ``count`` params."""

    name: str
    value: float
    type: int
    index: int
    count: int


def encode_param_name(name: str) -> bytes:
    """The wire form of ``name``: ASCII, 1..16 characters (pymavlink pads it with NULs to 16 bytes)."""
    try:
        raw = name.encode("ascii")
    except UnicodeEncodeError:
        raise ParamError(f"parameter name {name!r} is not ASCII") from None
    if not 1 <= len(raw) <= PARAM_NAME_LEN or b"\x00" in raw:
        raise ParamError(f"parameter name {name!r} must be 1..{PARAM_NAME_LEN} characters without NUL")
    return raw


def decode_param_name(raw: bytes | str) -> str:
    """A name as pymavlink hands it over (``bytes`` or ``str``, maybe NUL padded) as ``str``."""
    text = raw.decode("ascii", errors="replace") if isinstance(raw, bytes | bytearray) else str(raw)
    return text.split("\x00", 1)[0]


def to_float32(value: float) -> float:
    """``value`` rounded to the nearest float32, as it travels on the wire; beyond float32's range, an
    infinity of its sign (which callers refuse as non-finite)."""
    try:
        return float(struct.unpack("<f", struct.pack("<f", value))[0])
    except OverflowError:
        return math.copysign(math.inf, value)


def values_match(requested: float, echoed: float) -> bool:
    """True when ``echoed`` is ``requested`` after a float32 round trip (within two float32 ulps)."""
    a = to_float32(requested)
    b = to_float32(echoed)
    return math.isclose(a, b, rel_tol=_F32_REL_TOL, abs_tol=_F32_ABS_TOL)


def _param_value(msg: MavMessage) -> ParamValue:
    return ParamValue(
        name=decode_param_name(msg.param_id),
        value=float(msg.param_value),
        type=int(msg.param_type),
        index=int(msg.param_index),
        count=int(msg.param_count),
    )


def _from_target(msg: MavMessage, target_system: int, target_component: int) -> bool:
    return bool(
        msg.get_type() == "PARAM_VALUE"
        and msg.get_srcSystem() == target_system
        and target_component in (0, msg.get_srcComponent())
    )


class ParamReader(RetryingExchange[ParamValue]):
    """PARAM_REQUEST_READ by name (index -1) until the matching PARAM_VALUE arrives.

    Result: :class:`ParamValue`. Failure: :class:`ParamError` once ``1 + policy.retries`` requests went
    unanswered.
    """

    def __init__(
        self, target_system: int, target_component: int, name: str, policy: RetryPolicy | None = None
    ) -> None:
        super().__init__(policy)
        self.target_system = target_system
        self.target_component = target_component
        self._raw = encode_param_name(name)
        self.name = name

    def _request(self, attempt: int) -> list[MavMessage]:
        return [
            mavlink2.MAVLink_param_request_read_message(
                self.target_system, self.target_component, self._raw, -1
            )
        ]

    def _handle(self, msg: MavMessage, now_s: float) -> list[MavMessage]:
        if _from_target(msg, self.target_system, self.target_component):
            pv = _param_value(msg)
            if pv.name == self.name:
                self._finish(pv)
        return []

    def _timeout_error(self, waited_s: float) -> A2cpidError:
        return ParamError(
            f"parameter {self.name}: no PARAM_VALUE from {self.target_system}/{self.target_component} "
            f"after {self.attempts} requests over {waited_s:.1f} s"
        )


class ParamSetTransaction(RetryingExchange[ParamValue]):
    """PARAM_SET ``name`` = ``value``, confirmed by its PARAM_VALUE echo; resent on timeout.

    Result: the echoed :class:`ParamValue`. Failures: :class:`ParamRefusedError` (echo with another
    value; ``.echoed`` is what the vehicle kept), :class:`ParamError` (non-finite value, bad name, or no
    echo after ``1 + policy.retries`` sends).
    """

    def __init__(
        self,
        target_system: int,
        target_component: int,
        name: str,
        value: float,
        *,
        param_type: int = MAV_PARAM_TYPE_REAL32,
        policy: RetryPolicy | None = None,
    ) -> None:
        super().__init__(policy)
        if not math.isfinite(value):
            raise ParamError(f"parameter {name}: refusing to send non-finite value {value!r}")
        self.target_system = target_system
        self.target_component = target_component
        self._raw = encode_param_name(name)
        self.name = name
        self.value = float(value)
        self.param_type = param_type

    def _request(self, attempt: int) -> list[MavMessage]:
        return [
            mavlink2.MAVLink_param_set_message(
                self.target_system, self.target_component, self._raw, self.value, self.param_type
            )
        ]

    def _handle(self, msg: MavMessage, now_s: float) -> list[MavMessage]:
        if not _from_target(msg, self.target_system, self.target_component):
            return []
        pv = _param_value(msg)
        if pv.name != self.name:
            return []
        if values_match(self.value, pv.value):
            self._finish(pv)
        else:
            self._fail(ParamRefusedError(self.name, self.value, pv.value))
        return []

    def _timeout_error(self, waited_s: float) -> A2cpidError:
        return ParamError(
            f"parameter {self.name}: set to {self.value!r} not confirmed, no PARAM_VALUE echo from "
            f"{self.target_system}/{self.target_component} after {self.attempts} sends over {waited_s:.1f} s"
        )


class ParamListFetcher(RetryingExchange[Mapping[str, ParamValue]]):
    """PARAM_REQUEST_LIST, collect PARAM_VALUE by index, then re-request missing indices one by one.

    ``policy.timeout_s`` is the silence [s] after which the fetcher acts: it resends the list request
    while no parameter has arrived yet, later it requests up to ``batch`` missing indices by
    PARAM_REQUEST_READ (the next batch goes out as soon as one is complete). ``policy.retries`` bounds
    consecutive rounds that brought nothing new.

    Result: ``{name: ParamValue}`` in index order. Failure: :class:`ParamError` naming how many of the
    ``count`` parameters are still missing.
    """

    def __init__(
        self,
        target_system: int,
        target_component: int,
        policy: RetryPolicy | None = None,
        *,
        batch: int = 16,
    ) -> None:
        super().__init__(policy)
        if batch < 1:
            raise ValueError(f"batch must be >= 1, got {batch}")
        self.target_system = target_system
        self.target_component = target_component
        self.batch = batch
        self._count: int | None = None
        self._by_index: dict[int, ParamValue] = {}
        self._outstanding: set[int] = set()
        self._progress = False

    @property
    def count(self) -> int | None:
        """Number of parameters the vehicle reported, once known."""
        return self._count

    @property
    def missing(self) -> list[int]:
        """Indices not received yet (empty while the count is unknown)."""
        if self._count is None:
            return []
        return [i for i in range(self._count) if i not in self._by_index]

    def on_tick(self, now_s: float) -> list[MavMessage]:
        """Silence for ``timeout_s``: re-request; a round that brought something new does not use a retry."""
        if self._progress and not self._done and self._deadline is not None and now_s >= self._deadline:
            self._progress = False
            self._attempt = 0
        return super().on_tick(now_s)

    def _request(self, attempt: int) -> list[MavMessage]:
        if self._count is None:
            return [mavlink2.MAVLink_param_request_list_message(self.target_system, self.target_component)]
        batch = self.missing[: self.batch]
        self._outstanding = set(batch)
        return [
            mavlink2.MAVLink_param_request_read_message(self.target_system, self.target_component, b"", i)
            for i in batch
        ]

    def _handle(self, msg: MavMessage, now_s: float) -> list[MavMessage]:
        if not _from_target(msg, self.target_system, self.target_component):
            return []
        pv = _param_value(msg)
        if pv.count <= 0 or not 0 <= pv.index < pv.count:
            return []  # e.g. index 65535: an echo outside the list
        if self._count != pv.count:
            # First answer, or the vehicle's list changed size: index positions are only valid per
            # count (a parameter inserted shifts the others), so what came under the old one is dropped.
            self._count = pv.count
            self._by_index = {}
            self._outstanding = set()
        if pv.index not in self._by_index:
            self._by_index[pv.index] = pv
            self._progress = True
            self._extend(now_s)
        if len(self._by_index) == self._count:
            ordered = sorted(self._by_index.items())
            self._finish({p.name: p for _, p in ordered})
            return []
        if self._outstanding:
            self._outstanding.discard(pv.index)
            if not self._outstanding:
                # The whole re-request batch arrived: ask for the next one now instead of after a timeout.
                self._progress = False
                self._attempt = 0
                return self._send(now_s)
        return []

    def _timeout_error(self, waited_s: float) -> A2cpidError:
        src = f"{self.target_system}/{self.target_component}"
        if self._count is None:
            return ParamError(f"parameter list: no PARAM_VALUE from {src} after {waited_s:.1f} s")
        missing = self.missing
        head = ", ".join(str(i) for i in missing[:10])
        return ParamError(
            f"parameter list from {src}: {len(missing)} of {self._count} missing after {waited_s:.1f} s "
            f"(indices {head}{', ...' if len(missing) > 10 else ''})"
        )
