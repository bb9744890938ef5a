"""MAVLink protocol layer: codec, typed telemetry, message builders and exchange state machines.

Pure protocol: nothing here opens a socket or reads a clock, except :mod:`.connection` (the glue to a
:class:`~a2cpid_mav.transport.Transport`, given a clock) and :mod:`.tlog` (log files).
"""

from a2cpid_mav.mavlink.codec import Codec, DecodeStats, MavMessage, SigningConfig
from a2cpid_mav.mavlink.commands import CommandAck, CommandTransaction
from a2cpid_mav.mavlink.connection import Connection
from a2cpid_mav.mavlink.exchange import Exchange, RetryPolicy
from a2cpid_mav.mavlink.link import LinkEvent, LinkEventKind, LinkMonitor, LinkState, SequenceTracker
from a2cpid_mav.mavlink.params import ParamListFetcher, ParamReader, ParamSetTransaction, ParamValue
from a2cpid_mav.mavlink.telemetry import (
    Attitude,
    Heartbeat,
    LocalPositionNed,
    RejectReason,
    TelemetryGate,
    TelemetryLimits,
)
from a2cpid_mav.mavlink.tlog import TlogReader, TlogWriter

__all__ = [
    "Attitude",
    "Codec",
    "CommandAck",
    "CommandTransaction",
    "Connection",
    "DecodeStats",
    "Exchange",
    "Heartbeat",
    "LinkEvent",
    "LinkEventKind",
    "LinkMonitor",
    "LinkState",
    "LocalPositionNed",
    "MavMessage",
    "ParamListFetcher",
    "ParamReader",
    "ParamSetTransaction",
    "ParamValue",
    "RejectReason",
    "RetryPolicy",
    "SequenceTracker",
    "SigningConfig",
    "TelemetryGate",
    "TelemetryLimits",
    "TlogReader",
    "TlogWriter",
]
