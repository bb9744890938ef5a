"""The shape every MAVLink exchange takes: a small state object that takes messages and returns messages.

An exchange (param read / set, command, param list) does no I/O and reads no clock. Its driver calls

* :meth:`Exchange.start` once and sends what it returns,
* :meth:`Exchange.on_message` for every received message and sends what it returns,
* :meth:`Exchange.on_tick` whenever ``now_s`` reaches :attr:`Exchange.deadline_s` and sends what it returns,

until :attr:`Exchange.done`; then :meth:`Exchange.result` returns the value or raises the typed error.
``now_s`` is any monotonic time [s], the same clock for every call.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Generic, Protocol, TypeVar

from a2cpid_mav.errors import A2cpidError
from a2cpid_mav.mavlink.codec import MavMessage

__all__ = ["Exchange", "RetryPolicy", "RetryingExchange"]

T = TypeVar("T")
T_co = TypeVar("T_co", covariant=True)


@dataclass(frozen=True)
class RetryPolicy:
    """Wait ``timeout_s`` [s] for an answer, then resend, at most ``retries`` times (so 1 + retries tries)."""

    timeout_s: float = 1.0
    retries: int = 3

    def __post_init__(self) -> None:
        if not self.timeout_s > 0:
            raise ValueError(f"timeout_s must be > 0, got {self.timeout_s}")
        if self.retries < 0:
            raise ValueError(f"retries must be >= 0, got {self.retries}")


class Exchange(Protocol[T_co]):
    """What :meth:`a2cpid_mav.mavlink.connection.Connection.run` can drive."""

    @property
    def done(self) -> bool: ...

    @property
    def deadline_s(self) -> float | None: ...

    def start(self, now_s: float) -> list[MavMessage]: ...

    def on_message(self, msg: MavMessage, now_s: float) -> list[MavMessage]: ...

    def on_tick(self, now_s: float) -> list[MavMessage]: ...

    @property
    def unanswered(self) -> bool: ...

    def result(self) -> T_co: ...


class RetryingExchange(Generic[T]):
    """Base of request / answer exchanges: send, wait ``timeout_s``, resend up to ``retries`` times.

    Subclasses implement :meth:`_request` (the messages of try number ``attempt``, 1-based),
    :meth:`_handle` (look at one received message; call :meth:`_finish` or :meth:`_fail`, :meth:`_extend`
    on progress, :meth:`_in_progress` when the peer says it is still working) and :meth:`_timeout_error`
    (the error once every try went unanswered, or once a peer that said it was working fell silent).
    """

    # A peer that answered "in progress" may stay silent this long [s] before the exchange fails; it
    # repeats its progress answer while it works (MAVLink's long-running commands).
    in_progress_timeout_s = 5.0

    def __init__(self, policy: RetryPolicy | None = None) -> None:
        self.policy = policy if policy is not None else RetryPolicy()
        self._attempt = 0
        self._deadline: float | None = None
        self._started_s: float | None = None
        self._working = False  # the peer said it is working: no more resends
        self._done = False
        self._value: T | None = None
        self._error: A2cpidError | None = None
        self._unanswered = False

    @property
    def done(self) -> bool:
        """True once the exchange succeeded or failed."""
        return self._done

    @property
    def deadline_s(self) -> float | None:
        """When :meth:`on_tick` next has work [s, caller's clock]; ``None`` before start and once done."""
        return None if self._done else self._deadline

    @property
    def attempts(self) -> int:
        """Requests sent so far (1 after start)."""
        return self._attempt

    @property
    def error(self) -> A2cpidError | None:
        """The failure, once failed."""
        return self._error

    @property
    def unanswered(self) -> bool:
        """Failed because every request went unanswered (not refused)."""
        return self._unanswered

    def start(self, now_s: float) -> list[MavMessage]:
        """Begin the exchange at ``now_s`` [s]; returns the first request."""
        if self._started_s is not None:
            raise RuntimeError(f"{type(self).__name__} already started")
        self._started_s = now_s
        return self._send(now_s)

    def on_message(self, msg: MavMessage, now_s: float) -> list[MavMessage]:
        """Offer one received message; returns messages to send (usually none)."""
        if self._done or self._started_s is None:
            return []
        return self._handle(msg, now_s)

    def on_tick(self, now_s: float) -> list[MavMessage]:
        """Advance time to ``now_s`` [s]: resend on timeout, or fail once the retries are used up."""
        if self._done or self._deadline is None or now_s < self._deadline:
            return []
        if self._attempt <= self.policy.retries and not self._working:
            return self._send(now_s)
        started_s = now_s if self._started_s is None else self._started_s
        self._fail(self._timeout_error(now_s - started_s))
        self._unanswered = True
        return []

    def result(self) -> T:
        """The value on success; raises the exchange's typed error on failure."""
        if not self._done:
            raise RuntimeError(f"{type(self).__name__} is not finished")
        if self._error is not None:
            raise self._error
        return self._value  # type: ignore[return-value]  # set together with _done

    def _send(self, now_s: float) -> list[MavMessage]:
        self._attempt += 1
        self._deadline = now_s + self.policy.timeout_s
        return self._request(self._attempt)

    def _extend(self, now_s: float) -> None:
        """Keep waiting another ``timeout_s`` before the next resend (the peer made progress)."""
        self._deadline = now_s + self.policy.timeout_s

    def _in_progress(self, now_s: float) -> None:
        """The peer said it is working on it: never resend (that would start the work again), wait up
        to :attr:`in_progress_timeout_s` for its next answer."""
        self._working = True
        self._deadline = now_s + self.in_progress_timeout_s

    def _finish(self, value: T) -> None:
        self._value = value
        self._done = True

    def _fail(self, error: A2cpidError) -> None:
        self._error = error
        self._done = True

    def _request(self, attempt: int) -> list[MavMessage]:
        raise NotImplementedError

    def _handle(self, msg: MavMessage, now_s: float) -> list[MavMessage]:
        raise NotImplementedError

    def _timeout_error(self, waited_s: float) -> A2cpidError:
        raise NotImplementedError
