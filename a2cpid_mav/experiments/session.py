"""An experiment session: expand scenarios x controllers x seeds, run them, print progress, write reports."""

from __future__ import annotations

import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any, TextIO, cast

from a2cpid_mav.config.schema import load_yaml_mapping
from a2cpid_mav.errors import ConfigError, RunsFailedError
from a2cpid_mav.experiments.figures import make_figures
from a2cpid_mav.experiments.report import mean_and_spread, spread_note, summarise, write_results
from a2cpid_mav.experiments.runner import (
    CONTROLLERS,
    ControllerKind,
    RunFailure,
    RunSpec,
    Transport,
    run_many,
)
from a2cpid_mav.experiments.scenario import Scenario, check_duration, load_scenario, resolve_scenario
from a2cpid_mav.fileio import make_output_dir
from sitl.airframe import load_airframe
from sitl.errors import SitlError
from sitl.scenario import load_scenario as load_sitl_scenario

__all__ = ["run_experiment"]


def run_experiment(
    scenarios: Sequence[str],
    controllers: Sequence[str],
    *,
    seeds: int,
    jobs: int,
    out_dir: Path,
    duration_s: float | None = None,
    figures: bool = True,
    log: TextIO | None = None,
    transport: Transport = "udp",
) -> list[dict[str, Any]]:
    """Fly every scenario with every controller for ``seeds`` seeds; write results.md/json and figures.

    Runs that fail do not stop the others: once those are written, :class:`RunsFailedError` names them.
    Every scenario, controller and the duration are checked before the first run.
    """
    _check_controllers(controllers)
    if duration_s is not None:
        check_duration(duration_s)
    loaded = _load_scenarios(scenarios)
    make_output_dir(out_dir, "--out")
    specs: list[RunSpec] = []
    for scenario in loaded:
        path = scenario.path
        if duration_s is not None:
            path = _with_duration(scenario, out_dir, duration_s)
        for seed in range(scenario.seed, scenario.seed + seeds):
            specs.extend(
                RunSpec(path, cast(ControllerKind, c), seed, out_dir, transport=transport)
                for c in controllers
            )
    start = time.perf_counter()

    def progress(done: int, total: int, r: dict[str, Any] | RunFailure) -> None:
        if log is None:
            return
        elapsed = time.perf_counter() - start
        eta = elapsed / done * (total - done)
        if isinstance(r, RunFailure):
            print(f"[{done}/{total}] failed: {r} (eta {eta:.0f} s)", file=log, flush=True)
            return
        d = r["rmse_deg"]
        attitude = f"roll {d['roll']:.2f} pitch {d['pitch']:.2f} yaw {d['yaw']:.2f} deg"
        print(
            f"[{done}/{total}] {r['scenario']:8s} {r['controller']:{_CONTROLLER_WIDTH}s} seed {r['seed']}: "
            f"RMSE {attitude}, "
            f"z {r['rmse_z_m']:.3f} m; {r['sim_s']:.0f} s in {r['wall_s']:.1f} s (eta {eta:.0f} s)",
            file=log,
            flush=True,
        )

    results, failures = run_many(specs, jobs, progress)
    if results:
        written = make_figures(out_dir, results) if figures else []
        json_path, md_path = write_results(out_dir, results, written)
        if log is not None:
            print(_table(results), file=log)
            print(
                f"wrote {md_path}, {json_path} and {len(written)} figures in {out_dir / 'figures'}", file=log
            )
    if failures:
        kept = f"; the results of the {len(results)} that flew are in {out_dir}" if results else ""
        raise RunsFailedError(
            f"{len(failures)} of {len(specs)} runs failed ({'; '.join(map(str, failures))}){kept}",
            failures[0].error.exit_code,
        )
    return results


def _check_controllers(controllers: Sequence[str]) -> None:
    """At least one controller, each known and given once (runs and results are kept by name)."""
    if not controllers:
        raise ConfigError("--controller: no controller given")
    for i, c in enumerate(controllers):
        if c not in CONTROLLERS:
            raise ConfigError(f"--controller: unknown controller {c!r} (known: {', '.join(CONTROLLERS)})")
        if c in controllers[:i]:
            raise ConfigError(f"--controller: {c} given twice")


def _load_scenarios(names: Sequence[str]) -> list[Scenario]:
    """Every scenario, loaded and checked by the SITL's reader too, names unique.

    A run's directory (``runs/NAME-CONTROLLER-seedN``) and its row in the results are keyed by the
    scenario's name, so two files of one name would overwrite each other's runs and be averaged
    together as if they were more seeds of one scenario: refused here, naming both files.
    """
    by_name: dict[str, Scenario] = {}
    for name in names:
        path = resolve_scenario(name)
        scenario = load_scenario(path)
        _check_sitl_side(path)
        other = by_name.get(scenario.name)
        if other is not None:
            if other.path.resolve() == path.resolve():
                raise ConfigError(f"{path}: scenario given twice")
            raise ConfigError(
                f"{other.path} and {path}: both scenarios are named {scenario.name!r} (runs and results "
                "are kept by name): give one of them another 'name:'"
            )
        by_name[scenario.name] = scenario
    return list(by_name.values())


def _check_sitl_side(path: Path) -> None:
    """The SITL's part of the scenario (airframe, disturbances) is read before any run, so that a bad
    file fails at once rather than after each run's wait for a vehicle that refused it."""
    try:
        load_airframe(load_sitl_scenario(path).airframe)
    except SitlError as err:
        message = str(err)  # the scenario's own errors name it already; the airframe's name theirs
        raise ConfigError(message if message.startswith(f"{path}:") else f"{path}: {message}") from None


_CONTROLLER_WIDTH = max(len("controller"), *(len(c) for c in CONTROLLERS))


def _table(results: list[dict[str, Any]]) -> str:
    heads = ("roll", "pitch", "yaw")
    lines = [
        f"{'scenario':9s} {'controller':{_CONTROLLER_WIDTH}s} {'seeds':>5s} "
        + " ".join(f"{h:>12s}" for h in heads)
        + "  z [m]"
    ]
    rows = summarise(results)
    for r in rows:
        d, n = r["rmse_deg"], r["seeds"]
        cells = [mean_and_spread(d[a], 2, n) for a in heads]
        row = f"{r['scenario']:9s} {r['controller']:{_CONTROLLER_WIDTH}s} {n:5d} " + " ".join(
            f"{c:>12s}" for c in cells
        )
        lines.append(f"{row}  {mean_and_spread(r['rmse_z_m'], 3, n):>6s}")
    lines.append(f"(RMSE, attitude in degrees; {spread_note(rows)})")
    return "\n".join(lines)


def _with_duration(scenario: Scenario, out_dir: Path, duration_s: float) -> Path:
    """A copy of the scenario file with another duration (the SITL reads the file too).

    The copy is ``OUT/scenarios/NAME.yaml``: names are unique within an experiment (see
    :func:`_load_scenarios`), so two files of the same base name (a user's ``gusts.yaml`` and the
    bundled one) never share a copy. It is given the scenario's name, in case that came from the
    original's stem.
    """
    import yaml

    data = load_yaml_mapping(scenario.path)
    data["name"] = scenario.name
    data["duration_s"] = float(duration_s)
    copy = out_dir / "scenarios" / f"{scenario.name}.yaml"
    copy.parent.mkdir(parents=True, exist_ok=True)
    copy.write_text(yaml.safe_dump(data, sort_keys=False))
    return copy
