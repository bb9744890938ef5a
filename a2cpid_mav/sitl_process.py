"""Start the bundled SITL as a separate process, for benchmarks, experiments, the demo and tests.

This is composition-root glue: it knows how to launch ``a2cpid-sitl`` and where it will send, and
nothing of what the SITL does inside; the daemon meets it only through MAVLink over UDP.
"""

from __future__ import annotations

import contextlib
import dataclasses
import os
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path

from a2cpid_mav.config import Config

__all__ = ["SitlProcess", "free_udp_port", "running_sitl", "start_sitl", "unattended"]


def unattended(config: Config, url: str) -> Config:
    """``config`` for flying the bundled SITL at ``url`` with nobody at the sticks: take control and
    arm at start-up, no status line."""
    return dataclasses.replace(
        config,
        link=dataclasses.replace(config.link, connect=url),
        flight=dataclasses.replace(config.flight, take_control=True, arm=True),
        logging=dataclasses.replace(config.logging, status_interval_s=0.0),
    )


def free_udp_port() -> int:
    """A UDP port on loopback that nothing is bound to right now."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as probe:
        probe.bind(("127.0.0.1", 0))
        port: int = probe.getsockname()[1]
        return port


@dataclass
class SitlProcess:
    """A running SITL and the URL a companion listens on to meet it."""

    process: subprocess.Popen[bytes]
    companion_url: str
    params_path: Path
    port: int
    temp_dir: Path | None = None  # made for the params when none was given; removed by stop()

    def unattended_config(self, config: Config) -> Config:
        """``config`` for flying this SITL with nobody at the sticks (see :func:`unattended`)."""
        return unattended(config, self.companion_url)

    def stop(self, timeout_s: float = 5.0) -> int:
        """SIGTERM (the SITL saves its params and exits), SIGKILL if it does not; the exit code.

        The temporary directory of the params, if :func:`start_sitl` made one, is removed once the
        process has exited (nobody asked for those params to be kept).
        """
        if self.process.poll() is None:
            self.process.send_signal(signal.SIGTERM)
            try:
                self.process.wait(timeout_s)
            except subprocess.TimeoutExpired:
                self.process.kill()
                self.process.wait()
        if self.temp_dir is not None:
            shutil.rmtree(self.temp_dir, ignore_errors=True)
            self.temp_dir = None
        return int(self.process.returncode)


def start_sitl(
    *,
    port: int | None = None,
    extra_args: Sequence[str] = (),
    params_path: Path | None = None,
    cpu: int | None = None,
    stderr_path: Path | None = None,
) -> SitlProcess:
    """Launch ``a2cpid-sitl`` sending to 127.0.0.1:``port`` (a free one if None).

    ``cpu`` pins the SITL to one core (the flight controller is separate hardware on a real vehicle,
    so a benchmark should not let it compete for the companion's core). ``extra_args`` go to the SITL
    command line as they are (``--lockstep``, ``--scenario FILE``, ...). Without ``params_path`` the
    params go to a temporary directory that :meth:`SitlProcess.stop` removes.
    """
    port = free_udp_port() if port is None else port
    temp_dir = None
    if params_path is None:
        temp_dir = Path(tempfile.mkdtemp(prefix="a2cpid-sitl-"))
        params_path = temp_dir / "eeprom.params"
    command = [
        sys.executable,
        "-m",
        "sitl.cli",
        "--out",
        f"udpout:127.0.0.1:{port}",
        "--params",
        str(params_path),
    ]
    command += ["--quiet", "--exit-with-parent", str(os.getpid()), *extra_args]
    stderr = stderr_path.open("wb") if stderr_path is not None else subprocess.DEVNULL
    try:
        # A session of its own: a Ctrl-C or hang-up of the terminal reaches the command that started the
        # SITL, not the SITL, which stays until that command has handed back and stops it. (Otherwise
        # both stop at once, and the hand-back waits out its timeout on a vehicle already gone.)
        process = subprocess.Popen(command, stdout=subprocess.DEVNULL, stderr=stderr, start_new_session=True)
    except BaseException:
        if temp_dir is not None:
            shutil.rmtree(temp_dir, ignore_errors=True)
        raise
    if cpu is not None and hasattr(os, "sched_setaffinity"):
        with contextlib.suppress(OSError):
            os.sched_setaffinity(process.pid, {cpu})
    return SitlProcess(process, f"udpin:127.0.0.1:{port}", params_path, port, temp_dir)


@contextlib.contextmanager
def running_sitl(
    *,
    port: int | None = None,
    extra_args: Sequence[str] = (),
    params_path: Path | None = None,
    cpu: int | None = None,
    stderr_path: Path | None = None,
) -> Iterator[SitlProcess]:
    """:func:`start_sitl` as a context manager that always stops the process."""
    sitl = start_sitl(
        port=port, extra_args=extra_args, params_path=params_path, cpu=cpu, stderr_path=stderr_path
    )
    try:
        yield sitl
    finally:
        sitl.stop()
