"""`a2cpid-sitl`: run the bundled SITL quadrotor on UDP, or `a2cpid-sitl bench` to time it."""

from __future__ import annotations

import argparse
import dataclasses
import gc
import json
import math
import os
import signal
import sys
from collections.abc import Callable
from pathlib import Path
from types import FrameType

from .airframe import load_airframe, missing_airframe
from .bench import best_of
from .clock import ClockConfig, Sitl
from .errors import SitlError
from .params import ParamStore
from .scenario import Scenario, load_scenario
from .signing import Signer, key_from_file
from .transport import DEFAULT_OUTPUTS, SitlTransport, UdpTransport, parse_output
from .vehicle import Vehicle

__all__ = ["build_sitl", "check_airframe_option", "main", "package_version", "run_parser"]

_DISTRIBUTION = "a2cpid_mav"  # the distribution that installs this package (pyproject.toml)

_EPILOG = """\
The vehicle is the paper's quadrotor with an ArduCopter-like flight controller (sysid 1, compid 1, MAVLink
2): modes STABILIZE 0, ALT_HOLD 2, GUIDED 4, LOITER 5, RTL 6, LAND 9, BRAKE 17, GUIDED_NOGPS 20 (GUIDED
without offboard commands, LOITER, RTL, LAND and BRAKE hold a horizontal position; RTL climbs to RTL_ALT,
flies home and lands). Offboard control in GUIDED and GUIDED_NOGPS: SET_ATTITUDE_TARGET (type_mask 128:
body rates + thrust; else quaternion + thrust; thrust is a climb rate request, 0.5 = hold, unless
GUID_OPTIONS bit 3 (8) makes it raw thrust) and SET_ACTUATOR_CONTROL_TARGET group 0 (normalised roll,
pitch, yaw torque -1..1 and thrust 0..1; full scales in the read-only params SIM_ACT_THR_N, SIM_ACT_RLL_N,
SIM_ACT_PIT_N, SIM_ACT_YAW_NM).

Clock: real time by default; --speedup N runs N times faster; --lockstep advances the simulation by one
control period (--lockstep-period-ms) per control message received, sends the telemetry due, and resends
the current telemetry every 100 ms of wall time while no control message arrives (deterministic).

Parameters persist in --params FILE. See docs/sitl.md for everything else.
Exit codes: 0 clean stop (SIGINT/SIGTERM), 2 bad configuration or command line.
"""


def _positive_float(text: str) -> float:
    """An argparse type: a finite number > 0 (a speed-up or a duration of 0, NaN or inf cannot run)."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a positive number, got {text!r}") from None
    if not (math.isfinite(value) and value > 0.0):
        raise argparse.ArgumentTypeError(f"expected a positive finite number, got {text!r}")
    return value


MAX_SPEEDUP = 10_000.0  # far beyond what the physics can keep up with (it drops the backlog then)


def _speedup(text: str) -> float:
    """An argparse type: --speedup, a positive number up to MAX_SPEEDUP."""
    value = _positive_float(text)
    if value > MAX_SPEEDUP:
        raise argparse.ArgumentTypeError(f"at most {MAX_SPEEDUP:g}, got {text!r}")
    return value


def package_version() -> str:
    """The installed distribution's version, as its metadata gives it (the SITL imports nothing from
    a2cpid_mav, so not its ``__version__``)."""
    from importlib import metadata  # here, not at the top: importing it costs every start ~20 ms

    try:
        return metadata.version(_DISTRIBUTION)
    except metadata.PackageNotFoundError:
        return "unknown (not installed)"


class _PrintVersion(argparse.Action):
    """``--version``: the version is looked up only when asked for."""

    def __init__(self, option_strings: list[str], dest: str, **kwargs: object) -> None:
        super().__init__(option_strings, dest=argparse.SUPPRESS, default=argparse.SUPPRESS, nargs=0)
        self.help = "show the installed version and exit"

    def __call__(
        self,
        parser: argparse.ArgumentParser,
        namespace: argparse.Namespace,
        values: object,
        option: object = None,
    ) -> None:
        print(f"a2cpid-sitl {package_version()}")
        parser.exit()


def run_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="a2cpid-sitl",
        description="Bundled SITL quadrotor speaking MAVLink over UDP. Subcommand: 'bench' ('bench --help').",
        epilog=_EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("--version", action=_PrintVersion)
    p.add_argument(
        "--airframe", metavar="FILE", help="airframe YAML or a name in configs/airframes (default: paper)"
    )
    p.add_argument(
        "--scenario", metavar="FILE", type=Path, help="scenario YAML (seed, disturbances, airframe)"
    )
    p.add_argument(
        "--out",
        metavar="URL",
        action="append",
        help="udpout:HOST:PORT (send there) or udpin:HOST:PORT (listen, reply to last sender); repeatable; "
        f"default {' and '.join(DEFAULT_OUTPUTS)}",
    )
    clock = p.add_mutually_exclusive_group()
    clock.add_argument(
        "--lockstep", action="store_true", help="advance one control period per control message"
    )
    clock.add_argument(
        "--speedup",
        type=_speedup,
        default=1.0,
        metavar="N",
        help="run N times real time (default 1, at most 10000)",
    )
    p.add_argument(
        "--lockstep-period-ms", type=int, default=10, metavar="MS", help="lockstep period (default 10)"
    )
    p.add_argument(
        "--spin-us",
        type=int,
        default=0,
        metavar="US",
        help="poll the sockets without sleeping for up to US microseconds before blocking (lockstep with a "
        "core to spare: an idle core wakes up slower than the companion replies); default 0",
    )
    p.add_argument(
        "--params",
        type=Path,
        default=Path("eeprom.params"),
        metavar="FILE",
        help="parameter file (default ./eeprom.params)",
    )
    p.add_argument("--physics-hz", type=int, default=1000, metavar="HZ", help="physics rate (default 1000)")
    p.add_argument(
        "--bind-all", action="store_true", help="bind udpout sockets to 0.0.0.0 (default loopback)"
    )
    p.add_argument("--quiet", action="store_true", help="no status line on stderr")
    p.add_argument(
        "--exit-with-parent",
        nargs="?",
        type=_pid,
        const=0,
        metavar="PID",
        help="stop (saving the parameters) once the process that started it (or PID, which should "
        "be that process) is gone: the companion's commands that start a SITL pass their own pid, so "
        "a runner killed with SIGKILL, even while the SITL still starts, leaves no SITL behind",
    )
    p.add_argument(
        "--signing-key",
        type=Path,
        metavar="FILE",
        help="MAVLink 2 signing: FILE holds a passphrase on one line, the key is its sha256 (as MAVProxy's "
        "'signing setup PASSPHRASE'); sign everything sent, act only on frames signed with it",
    )
    p.add_argument(
        "--seed",
        type=int,
        metavar="N",
        help="seed of every random stream, overrides the scenario's (default: the scenario's, 0 without one)",
    )
    return p


def bench_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="a2cpid-sitl bench",
        description="Time plant + onboard controller + telemetry encoding (1 kHz physics, 100 Hz telemetry), "
        "no sockets. Prints physics steps/s and the real-time factor.",
    )
    p.add_argument("--seconds", type=_positive_float, default=10.0, help="simulated seconds (default 10)")
    p.add_argument("--airframe", default="paper", help="airframe name or file (default paper)")
    p.add_argument(
        "--parse", action="store_true", help="also parse one MAVLink command per period (lockstep cost)"
    )
    p.add_argument("--repeat", type=int, default=3, help="report the fastest of this many runs (default 3)")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    return p


def check_airframe_option(name: str) -> None:
    """Refuse an --airframe that names no file, naming the option and the known airframe names."""
    why = missing_airframe(name)
    if why is not None:
        raise SitlError(f"--airframe {name}: {why}")


def build_sitl(args: argparse.Namespace, transport: SitlTransport | None = None) -> Sitl:
    """The SITL of a parsed command line; ``transport`` replaces the UDP outputs (an in-process host)."""
    scenario = load_scenario(args.scenario) if args.scenario else Scenario()
    if args.seed is not None:
        if args.seed < 0:
            raise SitlError(f"--seed {args.seed}: must be a non-negative integer")
        scenario = dataclasses.replace(scenario, seed=args.seed)
    if args.airframe:
        check_airframe_option(args.airframe)
    airframe = load_airframe(args.airframe or scenario.airframe)
    if args.physics_hz <= 0 or 1_000_000 % args.physics_hz:
        raise SitlError(f"--physics-hz {args.physics_hz}: must divide 1000000")
    step_us = 1_000_000 // args.physics_hz
    period_us = args.lockstep_period_ms * 1000
    if args.lockstep and (period_us <= 0 or period_us % step_us):
        raise SitlError(
            f"--lockstep-period-ms {args.lockstep_period_ms}: must be a positive multiple of the physics "
            f"step ({step_us} us at --physics-hz {args.physics_hz})"
        )
    if not (math.isfinite(args.speedup) and args.speedup > 0):
        raise SitlError(f"--speedup {args.speedup}: must be a positive finite number")
    params = ParamStore(args.params)
    params.load()
    vehicle = Vehicle(airframe, params, scenario, physics_hz=args.physics_hz, period_us=period_us)
    specs = [parse_output(u) for u in (args.out or list(DEFAULT_OUTPUTS))]
    signer = Signer(key_from_file(args.signing_key)) if args.signing_key is not None else None
    if transport is None:
        if args.spin_us < 0:
            raise SitlError(f"--spin-us {args.spin_us}: must not be negative")
        transport = UdpTransport(specs, bind_all=args.bind_all, spin_s=args.spin_us / 1e6)
    clock = ClockConfig(lockstep=args.lockstep, speedup=args.speedup, period_us=period_us)
    return Sitl(vehicle, transport, clock, status=None if args.quiet else sys.stderr, signer=signer)


def _bench(argv: list[str]) -> int:
    a = bench_parser().parse_args(argv)
    try:
        check_airframe_option(a.airframe)
        r = best_of(a.repeat, seconds=a.seconds, airframe=a.airframe, parse=a.parse)
    except (SitlError, ValueError) as exc:
        print(f"a2cpid-sitl bench: error: {exc}", file=sys.stderr)
        return 2
    if a.json:
        print(json.dumps(r.as_dict()))
    else:
        print(
            f"physics {r.physics_steps_per_s:,.0f} steps/s at {r.physics_hz} Hz: real-time factor "
            f"{r.realtime_factor:.1f} ({r.sim_seconds:g} s simulated in {r.wall_seconds:.3f} s, "
            f"{r.messages_per_s:,.0f} MAVLink messages/s encoded)"
        )
    return 0


class _StopSignal(BaseException):
    """SIGTERM or SIGINT arrived: unwind the serving loop at once, then save and exit 0 (a
    BaseException, like KeyboardInterrupt, so no ``except Exception`` on the way swallows it)."""


def _ignore_stop_signals() -> None:
    signal.signal(signal.SIGTERM, signal.SIG_IGN)
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def _pid(text: str) -> int:
    """An argparse type: a process id (> 1: init adopts orphans, so it can be no parent to watch)."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a process id, got {text!r}") from None
    if value <= 1:
        raise argparse.ArgumentTypeError(f"expected a process id above 1, got {text!r}")
    return value


def _alive(pid: int) -> bool:
    """``pid`` runs (a zombie, dead and not yet reaped, does not)."""
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except FileNotFoundError:
        return False
    except OSError:  # no /proc: ask the kernel
        try:
            os.kill(pid, 0)
        except ProcessLookupError:
            return False
        except PermissionError:  # another user's
            return True
        return True
    return stat.rpartition(")")[2].split()[:1] != ["Z"]  # the state follows the command's ")"


def _parent_gone(parent: int) -> Callable[[], bool]:
    """True once the process ``parent`` (0: the one that started this one, as it is now) has exited:
    this one is then another's child. Given, it holds from the start when the parent died before."""
    parent = parent or os.getppid()
    return lambda: os.getppid() != parent


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if argv[:1] == ["bench"]:
        return _bench(argv[1:])
    args = run_parser().parse_args(argv)
    if args.exit_with_parent and args.exit_with_parent != os.getppid() and _alive(args.exit_with_parent):
        # Watched through our parent id, another living process would read as gone at once.
        print(
            f"a2cpid-sitl: error: --exit-with-parent {args.exit_with_parent}: that process is not this "
            f"one's parent (pid {os.getppid()})",
            file=sys.stderr,
        )
        return 2
    try:
        sitl = build_sitl(args)
    except SitlError as exc:
        print(f"a2cpid-sitl: error: {exc}", file=sys.stderr)
        return 2

    def _stop(signum: int, frame: FrameType | None) -> None:
        # Raised, not flagged: a flag would wait out the select the loop is in (up to 100 ms idle).
        _ignore_stop_signals()
        raise _StopSignal

    outs = ", ".join(f"{s} (local {sitl.t.local_address(i)[1]})" for i, s in enumerate(sitl.t.specs))
    mode = "lockstep" if args.lockstep else f"speedup {args.speedup:g}"
    if sitl.ep.signer is not None:
        mode += ", MAVLink 2 signing"
    try:
        signal.signal(signal.SIGTERM, _stop)
        signal.signal(signal.SIGINT, _stop)
        if not args.quiet:
            print(f"a2cpid-sitl: airframe {sitl.v.af.name}, {mode}, outputs {outs}", file=sys.stderr)
        # What exists now (modules, the vehicle) lives as long as the process: frozen out of the
        # collector, the full collections the loop's allocations trigger now and then only look at
        # what the loop made (a lock-step run stood still about 10 ms for each one, twice a run).
        gc.freeze()
        watch = _parent_gone(args.exit_with_parent) if args.exit_with_parent is not None else lambda: False
        sitl.serve(watch)  # or a signal unwinds it
    except _StopSignal:
        pass
    finally:
        _ignore_stop_signals()  # the parameters are saved whole, whatever arrives now
        sitl.t.close()
        try:
            sitl.v.params.save()
        except OSError as exc:
            print(f"a2cpid-sitl: warning: cannot save parameters: {exc}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
