"""An experiment session: expand scenarios x controllers x seeds, run them, print progress, write reports."""

from __future__ import annotations

import contextlib
import json
import time
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path
from typing import Any, TextIO, cast

from a2cpid_mav.config import Config
from a2cpid_mav.errors import ConfigError, RunsFailedError
from a2cpid_mav.experiments.figures import make_figures, remove_figures
from a2cpid_mav.experiments.report import (
    FailedRun,
    RunName,
    mean_and_spread,
    spread_note,
    summarise,
    write_results_json,
    write_results_md,
)
from a2cpid_mav.experiments.runner import (
    CONTROLLERS,
    ControllerKind,
    RunFailure,
    RunSpec,
    Transport,
    lockstep_period_ms,
    run_many,
)
from a2cpid_mav.experiments.scenario import (
    Scenario,
    check_duration,
    check_sitl_side,
    load_scenario,
    resolve_scenario,
    write_scenario_copy,
)
from a2cpid_mav.fileio import check_writable, make_output_dir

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
    json_out: TextIO | None = None,
) -> list[dict[str, Any]]:
    """Fly every scenario with every controller for ``seeds`` seeds; write results.md/json and figures.

    Runs that fail do not stop the others: once those are written (results.md lists the failed ones),
    :class:`RunsFailedError` names them. An interrupt (KeyboardInterrupt) writes the runs that finished,
    without figures, and propagates. Every scenario, controller, the duration and the output paths are
    checked before the first run. ``json_out``: where to print the list of the runs that flew as JSON
    (also when some failed).
    """
    _check_controllers(controllers)
    if duration_s is not None:
        check_duration(duration_s)
    loaded = _load_scenarios(scenarios)
    _check_outputs(out_dir, figures=figures, copies=duration_s is not None)
    if log is not None:
        _warn_of_metrics_over_every_step(loaded, duration_s, log)
    specs: list[RunSpec] = []
    scenario_names: dict[Path, str] = {}  # by the file each run flies (the copy, with --duration)
    for scenario in loaded:
        path = scenario.path
        if duration_s is not None:
            path = _with_duration(scenario, out_dir, duration_s)
        scenario_names[path] = scenario.name
        for seed in range(scenario.seed, scenario.seed + seeds):
            specs.extend(
                RunSpec(path, cast(ControllerKind, c), seed, out_dir, transport=transport)
                for c in controllers
            )

    def run_name(spec: RunSpec) -> RunName:
        return RunName(scenario_names[spec.scenario_path], spec.controller, spec.seed)

    def failed(failures: list[RunFailure]) -> list[FailedRun]:
        return [FailedRun(run_name(f.spec), str(f.error)) for f in failures]

    progress = _Progress(log, run_name)
    try:
        results, failures = run_many(specs, jobs, progress)
    except KeyboardInterrupt:  # write what finished, then let the interrupt end the command
        finished = {run_name(f.spec) for f in progress.failures}
        finished |= {RunName(r["scenario"], r["controller"], r["seed"]) for r in progress.results}
        not_flown = [name for name in map(run_name, specs) if name not in finished]
        json_path, md_path, _ = _write_outputs(
            out_dir, progress.results, failed(progress.failures), figures=False, not_flown=not_flown
        )
        if log is not None:
            print(f"interrupted: wrote the runs that finished to {md_path} and {json_path}", file=log)
        raise
    failed_runs = failed(failures)
    try:
        json_path, md_path, written = _write_outputs(out_dir, results, failed_runs, figures=figures)
    except KeyboardInterrupt:
        if log is not None:
            print(
                f"interrupted while drawing the figures: wrote every run to {out_dir} (no figures)", file=log
            )
        raise
    if log is not None:
        if results:
            print(_table(results), file=log)
        drawn = f" and {len(written)} figures in {out_dir / 'figures'}" if figures else " (no figures)"
        print(f"wrote {md_path}, {json_path}{drawn}", file=log)
    if json_out is not None:
        print(json.dumps(results), file=json_out)
    if failures:
        kept = f"the results of the {len(results)} that flew are in {out_dir}" if results else "no run flew"
        raise RunsFailedError(
            f"{len(failures)} of {len(specs)} runs failed ({'; '.join(map(str, failed_runs))}); {kept}",
            failures[0].error.exit_code,
        )
    return results


class _Progress:
    """run_many's progress callback: one line per finished run on ``log``; keeps what finished, which
    an interrupt would otherwise lose with run_many's own lists."""

    def __init__(self, log: TextIO | None, run_name: Callable[[RunSpec], RunName]) -> None:
        self.log = log
        self.run_name = run_name
        self.results: list[dict[str, Any]] = []
        self.failures: list[RunFailure] = []
        self.start = time.perf_counter()

    def __call__(self, done: int, total: int, r: dict[str, Any] | RunFailure) -> None:
        if isinstance(r, RunFailure):
            self.failures.append(r)
        else:
            self.results.append(r)
        if self.log is None:
            return
        elapsed = time.perf_counter() - self.start
        eta = f"(eta {elapsed / done * (total - done):.0f} s)"
        if isinstance(r, RunFailure):
            print(
                f"[{done}/{total}] failed: {self.run_name(r.spec)}: {r.error} {eta}",
                file=self.log,
                flush=True,
            )
            return
        d = r["rmse_deg"]
        attitude = f"roll {d['roll']:.2f} pitch {d['pitch']:.2f} yaw {d['yaw']:.2f} deg"
        handed_back = ", handed back" if r["handed_back"] else ""
        print(
            f"[{done}/{total}] {r['scenario']:8s} {r['controller']:{_CONTROLLER_WIDTH}s} seed {r['seed']}: "
            f"RMSE {attitude}, "
            f"z {r['rmse_z_m']:.3f} m; {r['sim_s']:.0f} s in {r['wall_s']:.1f} s{handed_back} {eta}",
            file=self.log,
            flush=True,
        )


def _check_outputs(out_dir: Path, *, figures: bool, copies: bool) -> None:
    """Every output path can be written, checked before the first run rather than found out after the
    last: results.json and results.md as files, runs/, figures/ (if drawn) and scenarios/ (the copies
    of --duration) as directories."""
    make_output_dir(out_dir, "--out")
    for name in ("results.json", "results.md"):
        path = out_dir / name
        try:
            check_writable(path)
        except OSError as err:
            raise ConfigError(f"{path}: cannot write the file: {err.strerror or err}") from None
    for name, wanted in (("runs", True), ("figures", figures), ("scenarios", copies)):
        if wanted:
            make_output_dir(out_dir / name, "--out")


def _write_outputs(
    out_dir: Path,
    results: list[dict[str, Any]],
    failed: list[FailedRun],
    *,
    figures: bool,
    not_flown: list[RunName] | None = None,
) -> tuple[Path, Path, list[Path]]:
    """results.json first (so the numbers survive a failure of the rest), the figures, results.md; a
    file that cannot be written (a full disk) is a ConfigError naming it. Without figures, those of an
    earlier experiment are removed all the same: figures/ matches results.json."""
    json_path = out_dir / "results.json"
    with _naming_the_file(json_path):
        write_results_json(out_dir, results)
    kept = f" (the results are in {json_path})"
    written: list[Path] = []
    md_path = out_dir / "results.md"
    with _naming_the_file(out_dir / "figures", kept):
        if figures:
            try:
                written = make_figures(out_dir, results)
            except KeyboardInterrupt:  # every run flew: their table goes out all the same, figures none
                remove_figures(out_dir)
                with _naming_the_file(md_path, kept):
                    write_results_md(out_dir, results, [], failed, not_flown=[])
                raise
        else:
            remove_figures(out_dir)
    with _naming_the_file(md_path, kept):
        write_results_md(out_dir, results, written, failed, not_flown)
    return json_path, md_path, written


@contextlib.contextmanager
def _naming_the_file(path: Path, kept: str = "") -> Iterator[None]:
    """An OSError inside becomes a ConfigError naming the file (the one the error names, else ``path``)."""
    try:
        yield
    except OSError as err:
        raise ConfigError(f"{err.filename or path}: cannot write: {err.strerror or err}{kept}") from None


def _warn_of_metrics_over_every_step(
    scenarios: list[Scenario], duration_s: float | None, log: TextIO
) -> None:
    """A flight no longer than ``metrics_from_s`` is measured over every step, take-off included (see
    run_metrics): say so, once per scenario."""
    for scenario in scenarios:
        flown_s = scenario.duration_s if duration_s is None else duration_s
        if flown_s <= scenario.metrics_from_s:
            what = "its duration_s" if duration_s is None else "--duration"
            print(
                f"warning: {scenario.name}: {what} {flown_s:g} s is not longer than its metrics_from_s "
                f"{scenario.metrics_from_s:g} s, so the metrics cover every step (the take-off too)",
                file=log,
            )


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
        check_sitl_side(path)
        lockstep_period_ms(scenario.config(Config()), path)  # a control rate the SITL cannot step to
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


_CONTROLLER_WIDTH = max(len("controller"), *(len(c) for c in CONTROLLERS))


def _table(results: list[dict[str, Any]]) -> str:
    heads = ("roll", "pitch", "yaw")
    lines = [
        f"{'scenario':9s} {'controller':{_CONTROLLER_WIDTH}s} {'seeds':>5s} "
        + " ".join(f"{h:>12s}" for h in heads)
        + f"  {'z [m]':>6s}  hand-backs"
    ]
    rows = summarise(results)
    for r in rows:
        d, n = r["rmse_deg"], r["seeds"]
        cells = [mean_and_spread(d[a], 2, n) for a in heads]
        row = f"{r['scenario']:9s} {r['controller']:{_CONTROLLER_WIDTH}s} {n:5d} " + " ".join(
            f"{c:>12s}" for c in cells
        )
        lines.append(f"{row}  {mean_and_spread(r['rmse_z_m'], 3, n):>6s}  {r['handed_back']:10d}")
    lines.append(f"(RMSE, attitude in degrees; {spread_note(rows)})")
    return "\n".join(lines)


def _with_duration(scenario: Scenario, out_dir: Path, duration_s: float) -> Path:
    """A copy of the scenario file with another duration (the SITL reads the file too).

    The copy is ``OUT/scenarios/NAME.yaml``: names are unique within an experiment (see
    :func:`_load_scenarios`), so two files of the same base name (a user's ``gusts.yaml`` and the
    bundled one) never share a copy. It is given the scenario's name, in case that came from the
    original's stem (:func:`~a2cpid_mav.experiments.scenario.write_scenario_copy` keeps its airframe).
    """
    copy = out_dir / "scenarios" / f"{scenario.name}.yaml"
    return write_scenario_copy(scenario.path, copy, name=scenario.name, duration_s=duration_s)
