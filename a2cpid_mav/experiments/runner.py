"""One experiment run: the SITL in lock-step and the daemon, meeting over MAVLink on UDP.

Each run starts ``a2cpid-sitl --lockstep --scenario FILE --seed N`` as its own process and flies the
daemon in this process against it for the scenario's duration, with the SITL's truth streams (gusts,
mass) recorded in the run's .tlog for the figures. Runs are independent, so several can run at once.
"""

from __future__ import annotations

import dataclasses
import functools
import os
import signal
import threading
import time
from collections.abc import Callable, Mapping, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass
from multiprocessing import get_context
from pathlib import Path
from types import FrameType
from typing import Any, Literal

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from a2cpid_mav.config import Config, to_mapping
from a2cpid_mav.config.schema import deep_merge, from_mapping, load_yaml_mapping
from a2cpid_mav.daemon import Daemon, DaemonExit, RunOptions, RunSummary
from a2cpid_mav.daemon.connect import open_connection
from a2cpid_mav.daemon.steplog import read_step_log
from a2cpid_mav.errors import A2cpidError, ConfigError, LinkError
from a2cpid_mav.experiments.in_process import in_process_sitl
from a2cpid_mav.experiments.metrics import run_metrics
from a2cpid_mav.experiments.scenario import load_scenario
from a2cpid_mav.mavlink.connection import Connection
from a2cpid_mav.sitl_process import running_sitl, unattended

__all__ = [
    "CONTROLLERS",
    "TUNED_PID_FILE",
    "ControllerKind",
    "RunFailure",
    "RunSpec",
    "controller_config",
    "lockstep_period_ms",
    "run_many",
    "run_one",
]

ControllerKind = Literal["a2cpid", "pid", "tuned-pid", "tuned-a2cpid"]
Transport = Literal["udp", "memory"]
CONTROLLERS: tuple[ControllerKind, ...] = ("a2cpid", "pid", "tuned-pid", "tuned-a2cpid")
TUNED_PID_FILE = Path(__file__).resolve().parents[2] / "configs" / "tuned_pid.yaml"
# The run's link carries what control uses, plus the SITL's truth (gusts, mass) for the figures at
# 10 Hz (the gusts' correlation time is seconds); the SITL's other default streams are switched off.
_TRUTH_HZ = 10.0
_SPIN_WAIT_S = 0.002
_WATCH_S = 0.1  # how often a run looks whether its SITL process is still there
_STREAM_RATES_HZ = {
    mavlink2.MAVLINK_MSG_ID_DEBUG_VECT: _TRUTH_HZ,
    mavlink2.MAVLINK_MSG_ID_NAMED_VALUE_FLOAT: _TRUTH_HZ,
    mavlink2.MAVLINK_MSG_ID_ATTITUDE_QUATERNION: 0.0,
    mavlink2.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: 0.0,
    mavlink2.MAVLINK_MSG_ID_ATTITUDE_TARGET: 0.0,
    mavlink2.MAVLINK_MSG_ID_SERVO_OUTPUT_RAW: 0.0,
}


@dataclass(frozen=True)
class RunSpec:
    scenario_path: Path
    controller: ControllerKind
    seed: int
    out_dir: Path
    overrides: Mapping[str, Any] | None = None  # a config overlay laid over the controller's config last
    label: str | None = None  # run directory name (default scenario-controller-seedN)
    transport: Transport = "udp"  # udp: the SITL as its own process; memory: in this process
    spin_wait_s: float = 0.0  # udp: both ends busy-poll this long before sleeping (see run_many)


def controller_config(config: Config, controller: ControllerKind, seed: int) -> Config:
    """The scenario's config flown by ``controller``.

    a2cpid: as is. pid: without dynamic gains. tuned-pid: without dynamic gains, on the static gains of
    ``configs/tuned_pid.yaml``. tuned-a2cpid: A2CPID on those static gains, each dynamic domain scaled
    by the factor its static gain was (the paper's K_dom = 0.5 K_s stays 0.5 K_s); a domain around a
    static gain of 0 (the reference design's I entry) is kept as it is.
    """
    learner = dataclasses.replace(config.learner, seed=seed)
    if controller in ("pid", "tuned-pid"):
        learner = dataclasses.replace(learner, dynamic_gains=False)
    config = dataclasses.replace(config, learner=learner)
    if controller in ("tuned-pid", "tuned-a2cpid"):
        axes = load_yaml_mapping(TUNED_PID_FILE).get("axes", {})
        if controller == "tuned-a2cpid":
            axes = {name: _with_scaled_domain(config, name, entry) for name, entry in axes.items()}
        merged = deep_merge(to_mapping(config), {"axes": axes})
        config = from_mapping(Config, merged, source=str(TUNED_PID_FILE))
    return config


def _with_scaled_domain(config: Config, axis: str, entry: Mapping[str, Any]) -> dict[str, Any]:
    """An axis entry of the tuned-PID overlay plus the dynamic domain scaled with its static gains."""
    base = getattr(config.axes, axis)
    domain: dict[str, float] = {}
    for gain, tuned in entry.get("static", {}).items():
        static, dom = getattr(base.static, gain), getattr(base.dynamic_domain, gain)
        domain[gain] = dom * float(tuned) / static if static > 0.0 else dom
    return {**entry, "dynamic_domain": domain}


def run_one(spec: RunSpec) -> dict[str, Any]:
    """Fly one run and return its result record (metrics, wall time, log paths)."""
    scenario = load_scenario(spec.scenario_path)
    config = controller_config(scenario.config(Config()), spec.controller, spec.seed)
    if spec.overrides:
        config = from_mapping(Config, deep_merge(to_mapping(config), spec.overrides), source="run overrides")
    run_dir = spec.out_dir / "runs" / (spec.label or f"{scenario.name}-{spec.controller}-seed{spec.seed}")
    run_dir.mkdir(parents=True, exist_ok=True)
    sitl_args = ["--lockstep", "--scenario", str(scenario.path), "--seed", str(spec.seed)]
    sitl_args += ["--lockstep-period-ms", str(lockstep_period_ms(config, scenario.path))]
    if spec.spin_wait_s > 0 and spec.transport == "udp":
        sitl_args += ["--spin-us", str(round(spec.spin_wait_s * 1e6))]
        config = dataclasses.replace(
            config, link=dataclasses.replace(config.link, spin_wait_s=spec.spin_wait_s)
        )
    options = RunOptions(
        duration_s=scenario.duration_s,
        log_dir=run_dir,
        stream_rates_hz=_STREAM_RATES_HZ,
        stop_on_handback=True,
        stop_on_link_loss=True,
        lockstep=True,
    )
    start = time.perf_counter()
    fly = _fly_in_process if spec.transport == "memory" else _fly_over_udp
    summary, tlog = fly(config, sitl_args, run_dir, options)
    wall_s = time.perf_counter() - start
    if summary.step_log_path is None:
        raise ConfigError(f"{scenario.path}: the run produced no step log")
    if summary.log_errors:  # its metrics would be of the part that was written
        raise ConfigError(f"{run_dir}: {'; '.join(summary.log_errors)}")
    if summary.steps == 0:
        raise LinkError(f"{run_dir}: the daemon never commanded the vehicle (see sitl.err there)")
    metrics = run_metrics(read_step_log(summary.step_log_path), scenario.metrics_from_s)
    _check_flown(summary, metrics["sim_s"], scenario.duration_s, config.control.rate_hz, run_dir)
    return {
        "scenario": scenario.name,
        "controller": spec.controller,
        "seed": spec.seed,
        **metrics,
        "wall_s": wall_s,
        "steps": summary.steps,
        "handed_back": summary.reason is DaemonExit.HANDED_BACK,
        "step_log": str(summary.step_log_path),
        "tlog": str(tlog) if tlog else None,
    }


def lockstep_period_ms(config: Config, scenario_path: Path) -> int:
    """The SITL's lock-step period for the scenario's control rate: whole milliseconds, as it takes."""
    period_ms = 1000.0 / config.control.rate_hz
    if abs(period_ms - round(period_ms)) > 1e-9:
        raise ConfigError(
            f"{scenario_path}: controller.control.rate_hz {config.control.rate_hz:g} Hz: a lock-step run "
            f"needs a period of whole milliseconds (e.g. 50, 100, 200 or 250 Hz), not {period_ms:g} ms"
        )
    return round(period_ms)


def _check_flown(
    summary: RunSummary, flown_s: float, duration_s: float, rate_hz: float, run_dir: Path
) -> None:
    """A run must fly its whole duration, or end by a hand-back (recorded as such); one that stopped
    short (the SITL died or stopped answering) is a failure, not a result."""
    if summary.reason is DaemonExit.HANDED_BACK:
        return
    if summary.reason is DaemonExit.VEHICLE_LOST or flown_s < duration_s - 2.0 / rate_hz:
        raise LinkError(
            f"{run_dir}: flew {flown_s:.2f} s of {duration_s:g} s: the vehicle stopped answering "
            "(see sitl.err there)"
        )


def _fly(
    config: Config, connection: Connection, options: RunOptions, gone: Callable[[], bool] | None = None
) -> tuple[RunSummary, Path | None]:
    """Run the daemon to the end over ``connection`` (closed afterwards); the summary and the .tlog.
    Once ``gone()`` (the SITL process has exited) the daemon is asked to stop: it would wait for a
    heartbeat that cannot come, or for the link to be lost."""
    tlog = connection.tlog.path if connection.tlog is not None else None
    try:
        daemon = Daemon(config, connection, options, out=None)
        if gone is None:
            return daemon.run(), tlog
        done = threading.Event()

        def watch() -> None:
            while not done.wait(_WATCH_S):
                if gone():
                    daemon.request_stop()
                    return

        watcher = threading.Thread(target=watch, daemon=True)
        watcher.start()
        try:
            return daemon.run(), tlog
        finally:
            done.set()
            watcher.join()
    finally:
        connection.close()


def _fly_over_udp(
    config: Config, sitl_args: list[str], run_dir: Path, options: RunOptions
) -> tuple[RunSummary, Path | None]:
    with running_sitl(
        extra_args=sitl_args, params_path=run_dir / "eeprom.params", stderr_path=run_dir / "sitl.err"
    ) as sitl:
        config = sitl.unattended_config(config)
        process = sitl.process

        def exited() -> bool:
            return process.poll() is not None

        try:
            summary, tlog = _fly(config, open_connection(config, run_dir), options, gone=exited)
        except LinkError:
            if exited():  # the SITL refused the scenario: say why
                raise ConfigError(_sitl_error(run_dir)) from None
            raise
        if summary.steps == 0 and exited():
            raise ConfigError(_sitl_error(run_dir))
        return summary, tlog


def _sitl_error(run_dir: Path) -> str:
    """What the SITL said on its way out (its stderr, kept in the run's directory)."""
    said = (run_dir / "sitl.err").read_text().strip()
    return said or f"{run_dir}: the SITL exited before the run (nothing on its stderr)"


def _fly_in_process(
    config: Config, sitl_args: list[str], run_dir: Path, options: RunOptions
) -> tuple[RunSummary, Path | None]:
    with in_process_sitl([*sitl_args, "--params", str(run_dir / "eeprom.params")]) as link:
        config = unattended(config, "memory")
        return _fly(config, open_connection(config, run_dir, transport=link), options)


@dataclass(frozen=True)
class RunFailure:
    """A run that ended in an error the package raises on purpose (no vehicle, bad file, ...)."""

    spec: RunSpec
    error: A2cpidError


def run_many(
    specs: Sequence[RunSpec],
    jobs: int,
    progress: Callable[[int, int, dict[str, Any] | RunFailure], None] | None = None,
) -> tuple[list[dict[str, Any]], list[RunFailure]]:
    """Run every spec (``jobs`` at a time, each in its own process).

    Returns the results in the order of ``specs`` and the runs that failed: one failed run does not
    lose the others. Errors that are not :class:`A2cpidError` (bugs) still propagate.

    When every process of the runs at once has a core of its own (2 per run, counting the cores this
    process may use), UDP runs busy-poll for up to 2 ms between messages instead of sleeping: in
    lock-step the other side answers within a fraction of a millisecond, and waking a sleeping core
    costs about 25 us each way on this machine.
    """
    if 2 * jobs <= _usable_cores():
        specs = [dataclasses.replace(s, spin_wait_s=_SPIN_WAIT_S) if s.spin_wait_s == 0 else s for s in specs]
    results: list[dict[str, Any] | None] = [None] * len(specs)
    failures: list[RunFailure] = []

    def record(done: int, i: int, outcome: Callable[[], dict[str, Any]]) -> None:
        reported: dict[str, Any] | RunFailure
        try:
            reported = results[i] = outcome()
        except A2cpidError as err:
            reported = RunFailure(specs[i], err)
            failures.append(reported)
        if progress is not None:
            progress(done, len(specs), reported)

    if jobs <= 1:
        for i, spec in enumerate(specs):
            record(i + 1, i, functools.partial(run_one, spec))
    else:
        pool = ProcessPoolExecutor(
            max_workers=jobs, mp_context=get_context("spawn"), initializer=_worker_start
        )
        try:
            futures = {pool.submit(_run_in_worker, spec): i for i, spec in enumerate(specs)}
            for done, future in enumerate(as_completed(futures), start=1):
                record(done, futures[future], future.result)
        except BaseException:  # an interrupt (or a bug): the runs still flying stop, their SITLs too
            _interrupt_workers(pool)
            raise
        finally:
            pool.shutdown(wait=True, cancel_futures=True)
    return [r for r in results if r is not None], failures


class _Worker:
    """What a run's worker process knows of itself: whether it is flying, whether the runner stopped it."""

    flying = False
    stopped = False


def _run_in_worker(spec: RunSpec) -> dict[str, Any]:
    if _Worker.stopped:  # a run queued to this worker before the runner stopped it is not flown
        raise KeyboardInterrupt
    _Worker.flying = True
    try:
        return run_one(spec)
    finally:
        _Worker.flying = False


def _worker_start() -> None:
    """A run's worker process is stopped by the runner, not by the terminal: Ctrl-C reaches every
    process of the terminal's group, and a second interrupt in the middle of a run's clean-up would
    leave its SITL running. The runner's SIGTERM (:func:`_interrupt_workers`) interrupts the run being
    flown, once, and the run stops its SITL on its way out (a SITL has a session of its own: the
    terminal's signals do not reach it either)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGHUP, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, _stop_worker)
    threading.Thread(target=_exit_with_runner, args=(os.getppid(),), daemon=True).start()


def _exit_with_runner(runner_pid: int) -> None:
    """A worker whose runner is gone (killed with SIGKILL: nothing could stop the worker) would wait
    for its next run forever: it interrupts the run in flight (which stops its SITL), then exits."""
    while os.getppid() == runner_pid:
        time.sleep(_WATCH_S)
    os.kill(os.getpid(), signal.SIGTERM)  # to the main thread: :func:`_stop_worker`
    deadline_s = time.monotonic() + 10.0
    while _Worker.flying and time.monotonic() < deadline_s:
        time.sleep(_WATCH_S)
    os._exit(1)


def _stop_worker(_signum: int, _frame: FrameType | None) -> None:
    first = not _Worker.stopped
    _Worker.stopped = True
    if first and _Worker.flying:
        raise KeyboardInterrupt


def _interrupt_workers(pool: ProcessPoolExecutor) -> None:
    """SIGTERM every worker process of ``pool`` still alive (:func:`_stop_worker` makes it an interrupt
    of its run). The executor has no public list of its processes; ``_processes`` has been it since
    Python 3.2."""
    for process in list(getattr(pool, "_processes", {}).values()):
        if process.is_alive():
            process.terminate()


def _usable_cores() -> int:
    """Cores this process may run on (taskset and cgroups count; cpu_count where affinity is unknown)."""
    affinity = getattr(os, "sched_getaffinity", None)
    return len(affinity(0)) if affinity is not None else (os.cpu_count() or 1)
