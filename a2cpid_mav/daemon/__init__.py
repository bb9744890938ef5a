"""The companion daemon: A2CPID closes the attitude and altitude loops over MAVLink."""

from a2cpid_mav.daemon.loop import Daemon
from a2cpid_mav.daemon.records import DaemonEvent, DaemonExit, Phase, RunOptions, RunSummary

__all__ = ["Daemon", "DaemonEvent", "DaemonExit", "Phase", "RunOptions", "RunSummary"]
