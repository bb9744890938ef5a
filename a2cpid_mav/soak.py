"""The soak benchmark: a long flight against the SITL at a speed-up, memory and latency per window.

Flat memory and no growth of the loop latency are read off the windows; nothing here asserts timings.
The SITL runs in lock-step by default (as fast as the loop goes, about 10x real time here) or at a
fixed ``--speedup``; the daemon flies the square path with learning and logging on, as in a flight.
"""

from __future__ import annotations

import dataclasses
import math
import tempfile
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from a2cpid_mav.bench import rss_mb, summarise_us
from a2cpid_mav.config import Config, ReferenceConfig
from a2cpid_mav.daemon import Daemon, RunOptions
from a2cpid_mav.daemon.connect import open_connection
from a2cpid_mav.sitl_process import running_sitl

__all__ = ["WindowEdges", "bench_soak", "soak_summary_lines"]

_POLL_S = 0.02  # how often the window edges are checked [s of wall time]


class WindowEdges:
    """When a window's record is due: at each edge of ``window_s`` of vehicle time, and once more when
    the flight has ended if anything was flown since the last record. Pure: the caller reads the
    vehicle time and the step count and says when it has written a record (:meth:`close`)."""

    def __init__(self, window_s: float) -> None:
        self.window_s = window_s
        self.next_edge_s = window_s
        self.steps_at = 0  # the step count at the last record
        self.records = 0

    def due(self, vehicle_s: float, steps: int, *, finished: bool) -> bool:
        if finished:
            return self.records == 0 or steps > self.steps_at
        return vehicle_s >= self.next_edge_s

    def close(self, vehicle_s: float, steps: int) -> None:
        """A record was written at ``vehicle_s`` with ``steps`` flown so far; edges already passed
        (several between two polls) count as closed by it."""
        self.steps_at = steps
        self.records += 1
        if self.next_edge_s <= vehicle_s:  # the first edge after vehicle_s, in one step however many
            self.next_edge_s = (math.floor(vehicle_s / self.window_s) + 1) * self.window_s


def bench_soak(
    config: Config,
    minutes: float,
    *,
    window_minutes: float = 5.0,
    speedup: float | None = None,
    progress: Callable[[dict[str, Any]], None] | None = None,
) -> dict[str, Any]:
    """Fly ``minutes`` of simulated time; one record per ``window_minutes`` of it, plus the totals."""
    sitl_args = ["--lockstep"] if speedup is None else ["--speedup", f"{speedup:g}"]
    key = config.link.signing_key_file
    if key:
        sitl_args += ["--signing-key", key]
    reference = ReferenceConfig(
        kind="square", center_x_m=1.0, center_y_m=1.0, period_s=40.0, start_delay_s=3.0
    )
    windows: list[dict[str, Any]] = []
    # The daemon's logs (on, as in a flight) go to a temporary directory removed at the end.
    with (
        tempfile.TemporaryDirectory(prefix="a2cpid-soak-", ignore_cleanup_errors=True) as log_name,
        running_sitl(extra_args=sitl_args) as sitl,
    ):
        log_dir = Path(log_name)
        run_config = dataclasses.replace(sitl.unattended_config(config), reference=reference)
        connection = open_connection(run_config, log_dir)
        daemon = Daemon(
            run_config,
            connection,
            RunOptions(duration_s=minutes * 60.0, log_dir=log_dir, lockstep=speedup is None),
            out=None,
        )
        errors: list[BaseException] = []

        def fly() -> None:
            try:
                daemon.run()
            except BaseException as err:  # reported below, after the thread ends
                errors.append(err)

        thread = threading.Thread(target=fly, name="a2cpid-soak", daemon=True)
        wall_start = time.perf_counter()
        thread.start()
        edges = WindowEdges(window_minutes * 60.0)
        wall_at, vehicle_at = wall_start, 0.0
        while thread.is_alive():
            # Polled often: in lock-step a window of simulated time can pass in a fraction of a second
            # of wall time, and a coarse poll would merge windows.
            thread.join(_POLL_S)
            attitude, first = daemon._attitude, daemon._first_telemetry_ms
            vehicle_s = 0.0 if attitude is None or first is None else (attitude.time_boot_ms - first) / 1000.0
            steps = daemon.summary.steps
            if not edges.due(vehicle_s, steps, finished=not thread.is_alive()):
                continue
            new_steps = steps - edges.steps_at
            recent = daemon.summary.latency_us.latest(new_steps).tolist() if new_steps > 0 else [0.0]
            now = time.perf_counter()
            record = {
                "sim_min": round(vehicle_s / 60.0, 2),
                "rss_mb": round(rss_mb(), 1),
                "steps": new_steps,
                "latency_us": summarise_us([int(us * 1000) for us in recent]),
                "realtime_factor": round((vehicle_s - vehicle_at) / max(now - wall_at, 1e-9), 1),
            }
            windows.append(record)
            if progress is not None:
                progress(record)
            edges.close(vehicle_s, steps)
            wall_at, vehicle_at = now, vehicle_s
        connection.close()
    if errors:
        raise errors[0]
    rss = [w["rss_mb"] for w in windows]
    p99 = [w["latency_us"]["p99"] for w in windows]
    return {
        "minutes_simulated": windows[-1]["sim_min"] if windows else 0.0,
        "wall_s": time.perf_counter() - wall_start,
        "clock": "lockstep" if speedup is None else f"speedup {speedup:g}",
        "windows": windows,
        "rss_mb": {"first_window": rss[0], "last_window": rss[-1], "max": max(rss)} if rss else {},
        "latency_p99_us": {"first_window": p99[0], "last_window": p99[-1], "max": max(p99)} if p99 else {},
        "learner_finite": bool(np.all(np.isfinite(daemon.controller.learner.params))),
        "steps": daemon.summary.steps,
    }


def soak_summary_lines(result: dict[str, Any]) -> list[str]:
    """The human-readable summary of a :func:`bench_soak` result, one line per list item."""
    wall = f"{result['wall_s']:.0f} s ({result['clock']})"
    return [
        f"soak: {result['minutes_simulated']} simulated minutes in {wall}",
        f"  RSS first / last / max window: {_first_last_max(result['rss_mb'], '.1f', 'MB')}",
        f"  latency p99 first / last / max window: {_first_last_max(result['latency_p99_us'], '.0f', 'us')}",
        f"  learner weights finite: {result['learner_finite']}",
    ]


def _first_last_max(values: dict[str, float], spec: str, unit: str) -> str:
    """``first / last / max unit`` of a per-window figure (``no window`` when none was recorded)."""
    if not values:
        return "no window"
    numbers = " / ".join(format(values[key], spec) for key in ("first_window", "last_window", "max"))
    return f"{numbers} {unit}"
