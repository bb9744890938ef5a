"""Typed exceptions of a2cpid_mav, all in one place.

Every error the CLI can report derives from :class:`A2cpidError`; the CLI prints ``str(err)`` as one
line and exits with the error's ``exit_code``. Each subclass also derives from the builtin that fits,
so callers that only know the builtin can still catch it.
"""

from __future__ import annotations

__all__ = [
    "A2cpidError",
    "CommandError",
    "CommandRefusedError",
    "ConfigError",
    "GainsRefusedError",
    "LinkError",
    "ParamError",
    "ParamRefusedError",
    "ProtocolError",
    "PushFailedError",
    "RollbackFailedError",
    "RunsFailedError",
    "StateFileError",
    "TransportError",
]


class A2cpidError(Exception):
    """Base of every error this package raises on purpose."""

    exit_code = 1


class ConfigError(A2cpidError, ValueError):
    """A configuration file is unreadable, has an unknown key, a wrong type or an out-of-range value."""

    exit_code = 2


class StateFileError(A2cpidError, ValueError):
    """A learner state file is missing, corrupt, truncated or was made with an incompatible config."""

    exit_code = 3


class TransportError(A2cpidError, OSError):
    """A socket or serial port cannot be opened or fails (a malformed connection URL is a ConfigError)."""

    exit_code = 4


class LinkError(A2cpidError, TimeoutError):
    """The vehicle did not answer in time (no heartbeat, no telemetry, link lost)."""

    exit_code = 5


class ProtocolError(A2cpidError, ValueError):
    """A MAVLink exchange went wrong: unexpected reply, refused value, malformed message."""

    exit_code = 6


class ParamError(ProtocolError):
    """A parameter could not be read or set, or its echo did not confirm the value."""


class CommandError(ProtocolError):
    """A COMMAND_LONG was refused (COMMAND_ACK result other than ACCEPTED) or never acknowledged."""


class CommandRefusedError(CommandError):
    """The vehicle answered a COMMAND_LONG with a COMMAND_ACK result other than ACCEPTED (``result``)."""

    def __init__(self, message: str, result: int) -> None:
        super().__init__(message)
        self.result = result


class ParamRefusedError(ParamError):
    """The vehicle answered a PARAM_SET with a PARAM_VALUE echo of a different value (it kept ``echoed``)."""

    def __init__(self, name: str, requested: float, echoed: float) -> None:
        super().__init__(f"parameter {name}: vehicle refused {requested!r} and still has {echoed!r}")
        self.name = name
        self.requested = requested
        self.echoed = echoed


class GainsRefusedError(A2cpidError, ValueError):
    """``gains push`` / ``revert`` refused before any change (bounds, non-finite, step, armed, no consent)."""

    exit_code = 7


class PushFailedError(A2cpidError, RuntimeError):
    """A parameter set failed during ``gains push`` / ``revert``; all changed ones restored, verified."""

    exit_code = 8


class RollbackFailedError(A2cpidError, RuntimeError):
    """A parameter set failed and restoring the changed parameters was not confirmed: check the vehicle."""

    exit_code = 9


class RunsFailedError(A2cpidError, RuntimeError):
    """Some runs of an experiment failed; the others' results were written. The exit code is that of
    the first failure."""

    def __init__(self, message: str, exit_code: int) -> None:
        super().__init__(message)
        self.exit_code = exit_code
