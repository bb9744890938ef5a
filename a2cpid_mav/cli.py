"""The ``a2cpid-mav`` command line: one sub-command per job, errors as one line and an exit code."""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence
from pathlib import Path

from a2cpid_mav import __version__
from a2cpid_mav.config import default_yaml, field_docs, load_config
from a2cpid_mav.errors import A2cpidError

__all__ = ["main"]

_DESCRIPTION = """\
A2CPID companion-computer autopilot tuner: an incremental PID per axis (roll, pitch, yaw, altitude)
whose dynamic gains are learned online by an actor-critic network that also identifies the plant.
"""


def main(argv: Sequence[str] | None = None) -> int:
    parser = _parser()
    args = parser.parse_args(argv)
    if not hasattr(args, "handler"):
        parser.print_help()
        return 2
    try:
        code: int = args.handler(args)
        return code
    except A2cpidError as err:
        print(f"a2cpid-mav: error: {err}", file=sys.stderr)
        return err.exit_code
    except KeyboardInterrupt:
        return 130


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="a2cpid-mav", description=_DESCRIPTION, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--version", action="version", version=f"a2cpid-mav {__version__}")
    commands = parser.add_subparsers(title="commands", metavar="COMMAND")

    config = commands.add_parser("config", help="check or document configuration files")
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

    bench = commands.add_parser("bench", help="benchmarks that print figures")
    bench_commands = bench.add_subparsers(title="benchmarks", metavar="BENCH")
    learner = bench_commands.add_parser(
        "learner",
        help="time the full 4-axis A2CPID control step (learn, then gains and command) on one thread",
    )
    learner.add_argument("--steps", type=_positive_int, default=10_000, help="timed steps (default 10000)")
    learner.add_argument("--config", type=Path, help="config file (default: built-in defaults)")
    learner.add_argument("--json", action="store_true", help="print one JSON object instead of a table")
    learner.set_defaults(handler=_bench_learner)
    return parser


def _positive_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {text!r}") from None
    if value <= 0:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {value}")
    return value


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
    return 0
