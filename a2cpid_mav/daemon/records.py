"""What a daemon run is told and what it reports: options, phases, events, exit reasons, the summary."""

from __future__ import annotations

import enum
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import NamedTuple

from a2cpid_mav.daemon.samples import RecentSamples

__all__ = ["DaemonEvent", "DaemonExit", "Phase", "RunOptions", "RunSummary"]

_LATENCY_WINDOW = 100_000  # latency samples kept in the run summary (about 17 minutes at 100 Hz)


class Phase(enum.Enum):
    WAITING = "waiting"  # link up, vehicle not (yet) armed in the daemon's mode
    ACTIVE = "active"  # commanding
    HANDED_BACK = "handed back"  # latched until the pilot leaves the mode and selects it again
    LINK_LOST = "link lost"


class DaemonEvent(NamedTuple):
    """Something the daemon reported: when (its monotonic clock, s), after how many commands, what."""

    time_s: float
    steps: int
    text: str


class DaemonExit(enum.Enum):
    DURATION = "duration reached"
    STOPPED = "stop requested"
    HANDED_BACK = "control handed back"
    VEHICLE_LOST = "the vehicle was lost before the run's duration: not heard again, or its clock stopped"
    TWO_VEHICLES = (
        "two vehicles answer with the same system and component ids (restarts seconds apart): give each "
        "its own SYSID_THISMAV, or sign the link (docs/hardening.md)"
    )


@dataclass(frozen=True)
class RunOptions:
    """What one ``a2cpid-mav run`` does beyond the config."""

    state_path: Path | None = None
    duration_s: float | None = None  # on the vehicle's clock, from the first telemetry
    learn: bool = True
    log_dir: Path | None = None
    # Streams beyond what control needs, at their rate [Hz] (0: switched off on this link): truth for
    # the .tlog, or quiet for a link that should carry nothing the run does not use.
    stream_rates_hz: Mapping[int, float] = field(default_factory=dict)
    stop_on_handback: bool = False  # end the run when control is handed back (experiments: the run failed)
    stop_on_link_loss: bool = False  # end the run when the link is lost (experiments: the SITL is gone)
    # The vehicle's clock advances only with our commands (a lock-step simulator): a sample that arrives
    # late on our clock is not stale there, so arrival lateness is not checked (a loaded machine would
    # otherwise change the flight).
    lockstep: bool = False


@dataclass
class RunSummary:
    reason: DaemonExit | None = None
    steps: int = 0  # control steps this run
    total_steps: int = 0  # including those of a resumed state file
    events: list[DaemonEvent] = field(default_factory=list)
    # The most recent latencies only: memory stays flat however long the flight.
    latency_us: RecentSamples = field(default_factory=lambda: RecentSamples(_LATENCY_WINDOW))
    stale_position: int = 0  # periods not acted on: no position that fresh beside the attitude
    stale_attitude: int = 0  # attitude samples that arrived too late to act on
    state_saves: int = 0  # state-file writes that finished (a failed one is a warning event)
    log_errors: list[str] = field(default_factory=list)  # logs that stopped (the flight went on), why
    tlog_path: Path | None = None
    step_log_path: Path | None = None
