"""The ``a2cpid-mav`` command line: one sub-command per job, errors as one line and an exit code."""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import sys
from collections.abc import Sequence
from pathlib import Path

from a2cpid_mav import __version__
from a2cpid_mav.argtypes import file_path, non_negative_float, non_negative_int, positive_float, positive_int
from a2cpid_mav.config import Config, default_yaml, field_docs, load_config, to_mapping
from a2cpid_mav.errors import A2cpidError, LinkError, ProtocolError
from a2cpid_mav.gains.cli import add_gains_commands
from a2cpid_mav.signals import (
    ignore_stop_signals,
    interrupt_signal,
    print_or_silence,
    stop_signals_as_interrupt,
)

__all__ = ["entry_point", "main"]

_DESCRIPTION = """\
A2CPID companion-computer autopilot tuner: an incremental PID per axis (roll, pitch, yaw, altitude)
whose dynamic gains are learned online by an actor-critic network that also identifies the plant.
"""


def entry_point() -> None:
    """The ``a2cpid-mav`` program: :func:`main`, then the exit, with the stop signals ignored once the
    command is done (see :func:`~a2cpid_mav.signals.ignore_stop_signals`)."""
    try:
        code = main()
    except BrokenPipeError:  # the reader went away (`| head`): the rest has no one to read it
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        code = 141  # as a shell reports a command ended by SIGPIPE
    ignore_stop_signals()
    sys.exit(code)


def main(argv: Sequence[str] | None = None) -> int:
    parser = _parser()
    args, unknown = parser.parse_known_args(argv)
    if unknown:  # told with the usage of the command they were given to, not the top level's
        getattr(args, "command_parser", parser).error(f"unrecognized arguments: {' '.join(unknown)}")
    if not hasattr(args, "handler"):  # a command group without its action: that group's help
        group = getattr(args, "help_parser", parser)
        group.print_help()
        print(f"{group.prog}: error: a command is required: one of those above", file=sys.stderr)
        return 2
    try:
        if getattr(args, "stops_on_signals", False):
            code: int = args.handler(args)
        else:
            with stop_signals_as_interrupt():
                code = args.handler(args)
        return code
    except A2cpidError as err:
        print(f"a2cpid-mav: error: {err}", file=sys.stderr)
        return err.exit_code
    except KeyboardInterrupt as interrupt:  # what was interrupted cleaned up after itself (a SITL
        # process stopped, a push rolled back); the exit code is a shell's for that signal
        sig = interrupt_signal(interrupt)
        print_or_silence(f"a2cpid-mav: interrupted ({sig.name})", sys.stderr)
        return 128 + sig


def _name_each_command(parser: argparse.ArgumentParser) -> None:
    """Let every command (a parser without subcommands) be found from its parsed arguments
    (``command_parser``), to report an argument it does not take with its own usage."""
    groups = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
    if not groups:
        parser.set_defaults(command_parser=parser)
    for group in groups:
        for sub in set(group.choices.values()):
            _name_each_command(sub)


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="a2cpid-mav", description=_DESCRIPTION, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--version", action="version", version=f"a2cpid-mav {__version__}")
    commands = parser.add_subparsers(title="commands", metavar="COMMAND")

    config = commands.add_parser("config", help="check or document configuration files")
    config.set_defaults(help_parser=config)
    config_commands = config.add_subparsers(title="config commands", metavar="ACTION")
    check = config_commands.add_parser(
        "check",
        help="validate a config file: prints 'ok' or every error (file, key, expectation); exit 2 on error",
    )
    check.add_argument("file", type=Path, help="YAML config file (keys not given keep their defaults)")
    check.set_defaults(handler=_config_check)
    doc = config_commands.add_parser(
        "doc", help="list every config key with unit, default, bounds and meaning"
    )
    doc.add_argument(
        "--yaml", action="store_true", help="print the defaults as commented YAML (configs/default.yaml)"
    )
    doc.set_defaults(handler=_config_doc)

    run = commands.add_parser(
        "run",
        help="fly: A2CPID closes the attitude and altitude loops over MAVLink",
        description=(
            "Connect to the vehicle, wait for its heartbeat, request telemetry at the control rate and "
            "command it with A2CPID while it is armed in the configured mode (GUIDED_NOGPS by default). "
            "Hands control back when the pilot changes mode or disarms, or on an attitude error over "
            "the limit; stops commanding on link loss and resumes when the link returns. SIGINT, SIGTERM "
            "and SIGHUP hand back, save the learner state (unless --no-learn) and exit."
        ),
    )
    run.add_argument(
        "--connect",
        metavar="URL",
        help="udpin:HOST:PORT, udpout:HOST:PORT, tcp:HOST:PORT, /dev/X,BAUD "
        "(default: the config's link.connect, udpin:127.0.0.1:14540)",
    )
    run.add_argument(
        "--config", type=Path, help="config file (default: built-in defaults, configs/default.yaml)"
    )
    run.add_argument(
        "--mode",
        choices=("rates", "torque", "tune"),
        help=(
            "command type (overrides control.mode); tune: tune the rate PIDs (docs/tune_mode.md), where "
            "--state, --no-learn, --take-control and --arm are refused"
        ),
    )
    run.add_argument(
        "--state",
        type=file_path,
        help="learner state file: resumed from if it exists, saved to (not with --no-learn)",
    )
    run.add_argument(
        "--duration",
        type=positive_float,
        metavar="S",
        help="stop after S seconds of vehicle time (default: run until stopped: Ctrl-C, SIGTERM)",
    )
    run.add_argument("--no-learn", action="store_true", help="fly the saved (or initial) networks, frozen")
    run.add_argument(
        "--log-dir", type=Path, default=Path("logs"), help="where .tlog and step logs go (default logs/)"
    )
    run.add_argument(
        "--take-control", action="store_true", help="switch the vehicle to the daemon's mode at start"
    )
    run.add_argument("--arm", action="store_true", help="arm the vehicle at start (implies --take-control)")
    run.add_argument("--allow-remote", action="store_true", help="allow udpin on a non-loopback address")
    _signing_option(run)
    run.add_argument("--quiet", action="store_true", help="no status line")
    # run (and tune mode) take the stop signals as a request to hand back, and keep that handler to the
    # end: entry_point then ignores them, with no moment between in which a SIGTERM would kill it.
    run.set_defaults(handler=_run, stops_on_signals=True)

    experiment = commands.add_parser("experiment", help="closed-loop experiments against the bundled SITL")
    experiment.set_defaults(help_parser=experiment)
    experiment_commands = experiment.add_subparsers(title="experiment commands", metavar="ACTION")
    exp_run = experiment_commands.add_parser(
        "run",
        help="fly scenarios with controllers and seeds; write results.md, results.json and figures",
        description=(
            "Each run starts the SITL in lock-step with the scenario and flies the daemon against it over "
            "MAVLink: on UDP, the SITL its own process (default), or with --transport memory in this process "
            "over an in-memory link. Scenarios are names in configs/scenarios (square, helix, mass, gusts) "
            "or files (./NAME for a file named like a bundled scenario)."
        ),
    )
    exp_run.add_argument("scenarios", nargs="+", metavar="SCENARIO_OR_FILE")
    exp_run.add_argument(
        "--controller",
        default="a2cpid,pid",
        help=(
            "comma-separated: a2cpid, pid (its static gains, nothing learned), tuned-pid (the fixed gains of "
            "configs/tuned_pid.yaml), tuned-a2cpid (A2CPID on those static gains) (default a2cpid,pid)"
        ),
    )
    exp_run.add_argument(
        "--seeds", type=positive_int, default=1, help="seeds per scenario (scenario seed + 0..N-1; default 1)"
    )
    exp_run.add_argument(
        "--jobs", type=positive_int, default=1, help="runs at once, each its own process (default 1)"
    )
    exp_run.add_argument(
        "--out", type=Path, default=Path("results"), help="output directory (default results/)"
    )
    exp_run.add_argument(
        "--duration", type=_scenario_duration, metavar="S", help="override every scenario's duration"
    )
    exp_run.add_argument(
        "--transport",
        choices=("udp", "memory"),
        default="udp",
        help="udp: the SITL as its own process over UDP (default); memory: in this process, in-memory link",
    )
    exp_run.add_argument("--no-figures", action="store_true", help="skip the PNG figures")
    exp_run.add_argument(
        "--json",
        action="store_true",
        help="print the list of the runs that flew as JSON on stdout (also when some failed)",
    )
    exp_run.set_defaults(handler=_experiment_run)

    tune = experiment_commands.add_parser(
        "tune",
        help="optimise the tuned-pid baseline's fixed gains offline (scipy) through the real closed loop",
    )
    tune.add_argument(
        "--scenario", default="square", help="scenario flown, without disturbance (default square)"
    )
    tune.add_argument(
        "--duration", type=_scenario_duration, default=40.0, help="seconds per evaluation (default 40)"
    )
    tune.add_argument("--seed", type=non_negative_int, default=0, help="seed (default 0)")
    tune.add_argument(
        "--evaluations",
        type=positive_int,
        default=40,
        help="closed-loop runs: the most it flies, a point asked for twice flown once (default 40)",
    )
    tune.add_argument("--out", type=Path, help="overlay file (default configs/tuned_pid.yaml)")
    tune.set_defaults(handler=_experiment_tune)

    demo = commands.add_parser(
        "demo",
        help="the main job: the bundled SITL flies the gusts scenario with A2CPID and PID; table and figures",
    )
    demo.add_argument(
        "--out", type=Path, default=Path("results/demo"), help="output directory (default results/demo)"
    )
    demo.add_argument("--seeds", type=positive_int, default=3, help="seeds per controller (default 3)")
    demo.set_defaults(handler=_demo)

    plot = commands.add_parser(
        "plot",
        help="one flight at a glance: a PNG and an RMSE table from the step log of a run",
        description="Draw a step log (LOG_DIR/steps-*.csv, written by 'run') into one PNG: per axis the "
        "reference and the measurement over the identifier's estimate s_m and its ±3 sigma band, and the "
        "dynamic gain increments. Prints RMSE, maximum error and the last dynamic gains per axis.",
    )
    plot.add_argument("step_log", type=Path, metavar="STEP_LOG", help="a steps-*.csv of 'run'")
    plot.add_argument("--out", type=Path, help="PNG to write (default: STEP_LOG with .png)")
    plot.add_argument(
        "--from",
        dest="from_s",
        type=non_negative_float,
        default=0.0,
        metavar="S",
        help="measure from S seconds after the first step, e.g. after the take-off (default 0)",
    )
    plot.set_defaults(handler=_plot)

    bench = commands.add_parser("bench", help="benchmarks that print figures")
    bench.set_defaults(help_parser=bench)
    bench_commands = bench.add_subparsers(title="benchmarks", metavar="BENCH")
    learner = bench_commands.add_parser(
        "learner",
        help="time the full 4-axis A2CPID control step (gains and command, then learn) on one thread",
    )
    learner.add_argument("--steps", type=positive_int, default=10_000, help="timed steps (default 10000)")
    learner.add_argument("--config", type=Path, help="config file (default: built-in defaults)")
    learner.add_argument("--json", action="store_true", help="print one JSON object instead of a table")
    learner.set_defaults(handler=_bench_learner)
    loop = bench_commands.add_parser(
        "loop",
        help="fly the daemon against the bundled SITL over UDP in real time; telemetry-to-command latency",
    )
    loop.add_argument("--seconds", type=positive_float, default=20.0, help="flight time (default 20 s)")
    loop.add_argument("--config", type=Path, help="config file (default: built-in defaults)")
    loop.add_argument("--mode", choices=("rates", "torque"), help="command type (overrides control.mode)")
    loop.add_argument(
        "--rate",
        type=positive_float,
        metavar="HZ",
        help="control rate (overrides control.rate_hz, default 100; within its bounds, 1..400)",
    )
    loop.add_argument("--no-learn", action="store_true", help="fly with learning off")
    loop.add_argument("--json", action="store_true", help="print one JSON object instead of a table")
    _signing_option(loop, both=True)
    loop.set_defaults(handler=_bench_loop)
    soak = bench_commands.add_parser(
        "soak",
        help="a long flight against the SITL (lock-step or a speed-up): memory and latency per window",
    )
    soak.add_argument("--minutes", type=positive_float, default=30.0, help="simulated minutes (default 30)")
    soak.add_argument(
        "--window", type=positive_float, default=5.0, help="simulated minutes per window (default 5)"
    )
    soak.add_argument(
        "--speedup",
        type=positive_float,
        help="SITL speed-up factor (default: lock-step, as fast as it goes)",
    )
    soak.add_argument("--config", type=Path, help="config file (default: built-in defaults)")
    soak.add_argument("--json", action="store_true", help="print one JSON object at the end")
    soak.set_defaults(handler=_bench_soak)
    add_gains_commands(commands)
    gains = commands.choices["gains"]
    gains.set_defaults(help_parser=gains)
    _name_each_command(parser)
    return parser


def _signing_option(parser: argparse.ArgumentParser, *, both: bool = False) -> None:
    where = "on the SITL and the daemon" if both else "(overrides link.signing_key_file)"
    parser.add_argument(
        "--signing-key",
        type=Path,
        metavar="FILE",
        help=f"MAVLink 2 signing {where}: FILE holds a passphrase on one line, the key is its sha256 "
        "(as MAVProxy's 'signing setup PASSPHRASE')",
    )


def _scenario_duration(text: str) -> float:
    """An argparse type: a scenario duration in seconds, finite and at least the shortest one allowed
    (each run would otherwise be tried and refused, naming the scenario's copy rather than the option)."""
    from a2cpid_mav.experiments.scenario import DURATION_EXPECTED, check_duration

    try:
        return check_duration(float(text))
    except ValueError:  # not a number, or refused (a ConfigError is a ValueError)
        raise argparse.ArgumentTypeError(f"{DURATION_EXPECTED}, got {text!r}") from None


def _config_check(args: argparse.Namespace) -> int:
    load_config(args.file)
    print("ok")
    return 0


def _config_doc(args: argparse.Namespace) -> int:
    if args.yaml:
        print(default_yaml(), end="")
        return 0
    for d in field_docs():
        bounds = f"  {d.bounds}" if d.bounds else ""
        print(f"{d.key} = {d.default!r}  [{d.unit}]{bounds}\n    {d.doc}")
    return 0


def _run(args: argparse.Namespace) -> int:
    import dataclasses

    from a2cpid_mav.fileio import removed_if_left_empty

    config = load_config(args.config)
    control = dataclasses.replace(config.control, mode=args.mode or config.control.mode)
    link = dataclasses.replace(
        config.link,
        connect=args.connect or config.link.connect,
        allow_remote=args.allow_remote or config.link.allow_remote,
        signing_key_file=str(args.signing_key) if args.signing_key else config.link.signing_key_file,
    )
    flight = dataclasses.replace(
        config.flight,
        take_control=config.flight.take_control or args.take_control or args.arm,
        arm=config.flight.arm or args.arm,
    )
    logging_ = dataclasses.replace(config.logging, status_interval_s=0.0) if args.quiet else config.logging
    config = dataclasses.replace(config, control=control, link=link, flight=flight, logging=logging_)
    # A run that fails before it wrote anything leaves none of the directories it made behind.
    state_dir = args.state.parent if args.state is not None else args.log_dir
    with removed_if_left_empty(args.log_dir), removed_if_left_empty(state_dir):
        if args.mode == "tune":
            from a2cpid_mav.tune_mode.cli import run_tune

            return run_tune(config, args)
        return _fly(config, args)


def _fly(config: Config, args: argparse.Namespace) -> int:
    from a2cpid_mav.daemon import Daemon, DaemonExit, RunOptions
    from a2cpid_mav.daemon.connect import open_connection
    from a2cpid_mav.daemon.persistence import StateFileLock, read_state_file
    from a2cpid_mav.signals import on_stop_signals

    # A state file in use by another run, or a bad one, is refused before any socket or log is opened
    # (checked as the daemon will load it); the lock is held to the end of the run. A run that does
    # not learn never writes the file: it takes no lock and the file may be read-only.
    learning = config.learner.updates and not args.no_learn
    state_lock = (
        StateFileLock(args.state) if args.state is not None and learning else contextlib.nullcontext()
    )
    with state_lock:
        if args.state is not None:
            read_state_file(args.state, config.for_mode(), writable=learning)
        connection = open_connection(config, args.log_dir)
        try:
            daemon = Daemon(
                config,
                connection,
                RunOptions(
                    state_path=args.state,
                    duration_s=args.duration,
                    learn=not args.no_learn,
                    log_dir=args.log_dir,
                ),
            )
            on_stop_signals(daemon.request_stop)
            summary = daemon.run()
        finally:
            connection.close()
    failed = {DaemonExit.VEHICLE_LOST: LinkError.exit_code, DaemonExit.TWO_VEHICLES: ProtocolError.exit_code}
    if summary.reason in failed:
        print(f"a2cpid-mav: error: {summary.reason.value}; {summary.steps} control steps", file=sys.stderr)
        return failed[summary.reason]
    print(
        f"a2cpid-mav: {summary.reason.value if summary.reason else 'stopped'}; {summary.steps} control steps"
    )
    return 0


def _experiment_run(args: argparse.Namespace) -> int:
    from a2cpid_mav.experiments.session import run_experiment

    controllers = [c.strip() for c in args.controller.split(",") if c.strip()]
    run_experiment(
        args.scenarios,
        controllers,
        seeds=args.seeds,
        jobs=args.jobs,
        out_dir=args.out,
        duration_s=args.duration,
        figures=not args.no_figures,
        log=sys.stderr,
        transport=args.transport,
        json_out=sys.stdout if args.json else None,
    )
    return 0


def _experiment_tune(args: argparse.Namespace) -> int:
    from a2cpid_mav.experiments.runner import TUNED_PID_FILE
    from a2cpid_mav.experiments.tuning import tune_pid

    out = args.out or TUNED_PID_FILE
    summary = tune_pid(
        out,
        scenario=args.scenario,
        duration_s=args.duration,
        seed=args.seed,
        max_evaluations=args.evaluations,
        log=lambda line: print(line, file=sys.stderr, flush=True),
    )
    print(json.dumps(summary, indent=2))
    print(f"wrote {out}", file=sys.stderr)
    return 0


def _demo(args: argparse.Namespace) -> int:
    import os

    from a2cpid_mav.experiments.session import run_experiment

    print(
        "a2cpid-mav demo: the bundled SITL flies the gusts scenario (100 s, lock-step, MAVLink over UDP) "
        f"with A2CPID and with the static PID, {args.seeds} seed{'s' if args.seeds != 1 else ''} each",
        flush=True,
    )
    jobs = min(2, len(os.sched_getaffinity(0))) if hasattr(os, "sched_getaffinity") else 2
    run_experiment(
        ["gusts"], ["a2cpid", "pid"], seeds=args.seeds, jobs=jobs, out_dir=args.out, log=sys.stdout
    )
    return 0


def _plot(args: argparse.Namespace) -> int:
    from a2cpid_mav.flight_plot import plot_flight

    drawn = plot_flight(args.step_log, args.out, args.from_s)
    print(f"{args.step_log}:")
    for line in drawn.summary_lines():
        print(f"  {line}")
    print(f"wrote {drawn.figure}")
    return 0


def _bench_loop(args: argparse.Namespace) -> int:
    import dataclasses

    from a2cpid_mav.bench import bench_loop

    config = load_config(args.config)
    if args.rate is not None:
        config = _with_rate(config, args.rate)
    control = dataclasses.replace(config.control, mode=args.mode or config.control.mode)
    config = dataclasses.replace(config, control=control)
    if args.signing_key:
        config = dataclasses.replace(
            config, link=dataclasses.replace(config.link, signing_key_file=str(args.signing_key))
        )
    if not args.json:
        print(f"flying {args.seconds:g} s against the bundled SITL ...", file=sys.stderr)
    result = bench_loop(config, args.seconds, learn=not args.no_learn)
    if args.json:
        print(json.dumps(result))
        return 0
    lat = result["loop_latency_us"]
    rss = result["rss_mb"]
    assert isinstance(lat, dict) and isinstance(rss, dict)
    print(
        f"daemon loop: {result['mode']} mode, {result['control_rate_hz']:g} Hz, learning {result['learning']}"
    )
    print(f"  latency median {lat['median']:8.0f} us")
    print(f"  latency p99    {lat['p99']:8.0f} us")
    print(f"  latency max    {lat['max']:8.0f} us")
    print(f"  achieved rate  {result['rate_hz']:8.1f} Hz over {result['steps']} steps")
    print(f"  memory         {rss['start']:8.1f} MB -> {rss['end']:.1f} MB")
    return 0


def _with_rate(config: Config, rate_hz: float) -> Config:
    """``config`` at the control rate of ``--rate``, held to the bounds of control.rate_hz."""
    from a2cpid_mav.config.schema import deep_merge, from_mapping

    merged = deep_merge(to_mapping(config), {"control": {"rate_hz": rate_hz}})
    return from_mapping(Config, merged, source="--rate")


def _bench_soak(args: argparse.Namespace) -> int:
    from a2cpid_mav.soak import bench_soak, soak_summary_lines

    def show(w: dict[str, object]) -> None:
        lat = w["latency_us"]
        assert isinstance(lat, dict)
        print(
            f"  {w['sim_min']:6.4g} min  RSS {w['rss_mb']:6.1f} MB  latency med {lat['median']:6.0f} us "
            f"p99 {lat['p99']:6.0f} us  {w['steps']} steps  {w['realtime_factor']}x real time",
            file=sys.stderr,
            flush=True,
        )

    result = bench_soak(
        load_config(args.config),
        args.minutes,
        window_minutes=args.window,
        speedup=args.speedup,
        progress=show,
    )
    if args.json:
        print(json.dumps(result))
    else:
        for line in soak_summary_lines(result):
            print(line)
    return 0


def _bench_learner(args: argparse.Namespace) -> int:
    from a2cpid_mav.bench import bench_learner

    config = load_config(args.config)
    progress = None if args.json else (lambda k: print(f"\r  step {k}/{args.steps}", end="", file=sys.stderr))
    result = bench_learner(config, args.steps, progress=progress)
    if args.json:
        print(json.dumps(result))
        return 0
    print(file=sys.stderr)
    step_us = result["learner_step_us"]
    assert isinstance(step_us, dict)
    print(f"A2CPID learner step, 4 axes, {result['implementation']}, {args.steps} steps")
    print(f"  median {step_us['median']:8.1f} us")
    print(f"  p99    {step_us['p99']:8.1f} us")
    print(f"  max    {step_us['max']:8.1f} us")
    print(f"  steps/s {result['steps_per_s']:8.0f}")
    command_us = result["command_us"]
    assert isinstance(command_us, dict)
    print(f"  of which before the command goes out: median {command_us['median']:.1f} us")
    return 0
