"""The companion daemon: A2CPID closes the attitude and altitude loops over MAVLink."""

from a2cpid_mav.daemon.loop import Daemon, DaemonExit, RunOptions

__all__ = ["Daemon", "DaemonExit", "RunOptions"]
