"""Benchmarks that print figures: the learner step on one thread, timed over a synthetic closed loop.

The plant is a decoupled double integrator per axis (roll, pitch, yaw, z) with a square-wave
reference, so the controller sees realistic, changing inputs; only the controller step is timed.
"""

from __future__ import annotations

import gc
import os
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

from a2cpid_mav.config import Config
from a2cpid_mav.control.controller import A2CPIDController
from a2cpid_mav.errors import LinkError

__all__ = ["bench_learner", "bench_loop", "rss_mb", "summarise_us"]

# Control effectiveness of the synthetic plant per axis: axis unit / s^2 per command unit
# (the paper airframe's l/Jx, l/Jy, 1/Jz, and 1 for z, whose command is an acceleration).
_PLANT_GAIN = np.array([30.67, 30.67, 76.9, 1.0])
_REFERENCE_AMPLITUDE = np.array([0.1, 0.1, 0.17, 0.5])


def summarise_us(samples_ns: list[int]) -> dict[str, float]:
    """Median, p99, mean and max of per-step times, in microseconds."""
    us = np.asarray(samples_ns, dtype=np.float64) / 1000.0
    return {
        "median": float(np.median(us)),
        "p99": float(np.percentile(us, 99)),
        "mean": float(us.mean()),
        "max": float(us.max()),
    }


def bench_learner(
    config: Config, steps: int, warmup: int = 200, progress: Callable[[int], None] | None = None
) -> dict[str, object]:
    """Time ``steps`` full 4-axis control periods: gains and command, then the learning step they queued."""
    controller = A2CPIDController(config)
    dt_s = 1.0 / config.control.rate_hz
    position = np.zeros(4)
    rate = np.zeros(4)
    samples: list[int] = []
    command_samples: list[int] = []
    gc_was_enabled = gc.isenabled()
    gc.disable()  # a collection inside a timed step measures Python, not the controller
    try:
        for k in range(warmup + steps):
            t_s = k * dt_s
            reference = _REFERENCE_AMPLITUDE * (1.0 if (t_s % 4.0) < 2.0 else -1.0)
            start = time.perf_counter_ns()
            step = controller.step(reference, position, dt_s, measured_rate=rate)
            commanded = time.perf_counter_ns()
            controller.learn_pending()  # what the daemon runs once the command is out
            done = time.perf_counter_ns()
            if k >= warmup:
                samples.append(done - start)
                command_samples.append(commanded - start)
            acceleration = _PLANT_GAIN * step.command
            rate = rate + acceleration * dt_s
            position = position + rate * dt_s
            measured = k - warmup + 1
            if progress is not None and measured > 0 and (measured % 1000 == 0 or measured == steps):
                progress(measured)
    finally:
        if gc_was_enabled:
            gc.enable()
    summary = summarise_us(samples)
    return {
        "learner_step_us": summary,  # the whole period: command, then the learning step it queued
        "command_us": summarise_us(command_samples),  # the part before the command goes out
        "steps_per_s": 1e6 / summary["mean"],
        "steps": steps,
        "axes": 4,
        "implementation": "C kernel (control/_kernel.c), hand-derived backward",
        "learning": controller.learning,
        "health_ok": bool(
            controller.health.skipped_updates.sum() == 0 and np.all(np.isfinite(controller.learner.params))
        ),
    }


def rss_mb() -> float:
    """Resident memory of this process [MB]."""
    with open("/proc/self/statm") as statm:
        resident_pages = int(statm.read().split()[1])
    return resident_pages * os.sysconf("SC_PAGE_SIZE") / 1e6


def bench_loop(config: Config, seconds: float, *, learn: bool = True) -> dict[str, object]:
    """Fly the daemon against the bundled SITL over UDP in real time and time telemetry in -> command out.

    The SITL runs as its own process, pinned to another core when there is one (on a vehicle the flight
    controller is separate hardware); the daemon runs here with its logs on, as in a real flight, in a
    temporary directory removed at the end (the figures are the result, not the logs).
    """
    from a2cpid_mav.daemon import Daemon, RunOptions
    from a2cpid_mav.daemon.connect import open_connection
    from a2cpid_mav.sitl_process import running_sitl

    cpus = sorted(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else []
    pin = len(cpus) >= 2
    key = config.link.signing_key_file
    with (
        tempfile.TemporaryDirectory(prefix="a2cpid-bench-") as log_name,
        running_sitl(cpu=cpus[1] if pin else None, extra_args=["--signing-key", key] if key else []) as sitl,
    ):
        log_dir = Path(log_name)
        if pin:
            os.sched_setaffinity(0, {cpus[0]})
        try:
            run_config = sitl.unattended_config(config)
            connection = open_connection(run_config, log_dir)
            try:
                daemon = Daemon(
                    run_config,
                    connection,
                    RunOptions(duration_s=seconds, learn=learn, log_dir=log_dir),
                    out=None,
                )
                rss_start = rss_mb()
                summary = daemon.run()
                rss_end = rss_mb()
            finally:
                connection.close()
        finally:
            if pin:
                os.sched_setaffinity(0, set(cpus))
    latencies = summary.latency_us.latest().tolist()
    settled = latencies[len(latencies) // 10 :]  # skip take-off transients and start-up
    if not settled:
        raise LinkError(f"no control step in {seconds:g} s: nothing to time (see the daemon's errors)")
    stats = summarise_us([int(us * 1000) for us in settled])
    return {
        "loop_latency_us": stats,
        "steps": summary.steps,
        "rate_hz": summary.steps / seconds,
        "control_rate_hz": config.control.rate_hz,
        "mode": config.for_mode().control.mode,
        "learning": learn,
        "rss_mb": {"start": rss_start, "end": rss_end},
        "pinned_cores": pin,
        "stale_position_steps": summary.stale_position,
    }
