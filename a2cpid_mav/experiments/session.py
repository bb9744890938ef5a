"""An experiment session: expand scenarios x controllers x seeds, run them, print progress, write reports."""

from __future__ import annotations

import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any, TextIO, cast

from a2cpid_mav.errors import ConfigError, RunsFailedError
from a2cpid_mav.experiments.figures import make_figures
from a2cpid_mav.experiments.report import summarise, write_results
from a2cpid_mav.experiments.runner import (
    CONTROLLERS,
    ControllerKind,
    RunFailure,
    RunSpec,
    Transport,
    run_many,
)
from a2cpid_mav.experiments.scenario import load_scenario, resolve_scenario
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
    """
    for c in controllers:
        if c not in CONTROLLERS:
            raise ConfigError(f"--controller: unknown controller {c!r} (known: {', '.join(CONTROLLERS)})")
    make_output_dir(out_dir, "--out")
    specs: list[RunSpec] = []
    for name in scenarios:
        path = resolve_scenario(name)
        scenario = load_scenario(path)
        _check_sitl_side(path)
        if duration_s is not None:
            path = _with_duration(path, out_dir, duration_s)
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


def _check_sitl_side(path: Path) -> None:
    """The SITL's part of the scenario (airframe, disturbances) is read before any run, so that a bad
    file fails at once rather than after each run's wait for a vehicle that refused it."""
    try:
        load_airframe(load_sitl_scenario(path).airframe)
    except SitlError as err:
        raise ConfigError(f"{path}: {err}") from None


_CONTROLLER_WIDTH = max(len("controller"), *(len(c) for c in CONTROLLERS))


def _table(results: list[dict[str, Any]]) -> str:
    heads = ("roll", "pitch", "yaw")
    lines = [
        f"{'scenario':9s} {'controller':{_CONTROLLER_WIDTH}s} {'seeds':>5s} "
        + " ".join(f"{h:>12s}" for h in heads)
        + "  z [m]"
    ]
    for r in summarise(results):
        d = r["rmse_deg"]
        cells = [f"{d[a]['mean']:5.2f} ± {d[a]['std']:4.2f}" for a in ("roll", "pitch", "yaw")]
        z = r["rmse_z_m"]
        row = f"{r['scenario']:9s} {r['controller']:{_CONTROLLER_WIDTH}s} {r['seeds']:5d} " + " ".join(
            f"{c:>12s}" for c in cells
        )
        lines.append(f"{row}  {z['mean']:6.3f} ± {z['std']:5.3f}")
    lines.append("(RMSE, attitude in degrees; mean ± standard deviation over seeds)")
    return "\n".join(lines)


def _with_duration(path: Path, out_dir: Path, duration_s: float) -> Path:
    """A copy of the scenario file with another duration (the SITL reads the file too)."""
    import yaml

    data = yaml.safe_load(path.read_text())
    data["duration_s"] = float(duration_s)
    copy = out_dir / "scenarios" / path.name
    copy.parent.mkdir(parents=True, exist_ok=True)
    copy.write_text(yaml.safe_dump(data, sort_keys=False))
    return copy
