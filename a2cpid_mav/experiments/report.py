"""results.json and results.md of an experiment: every run, and mean ± spread per scenario and controller."""

from __future__ import annotations

import json
from collections import defaultdict
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from a2cpid_mav.fileio import write_atomic

__all__ = [
    "PAPER_GUSTS_RMSE_DEG",
    "FailedRun",
    "RunName",
    "mean_and_spread",
    "spread_note",
    "summarise",
    "write_results_json",
    "write_results_md",
]

# The paper's table (RMSE in degrees under gusts), roll / pitch / yaw.
PAPER_GUSTS_RMSE_DEG = {"pid": (4.49, 3.85, 2.50), "a2cpid": (1.20, 1.83, 0.35)}
_AXES = ("roll", "pitch", "yaw")


@dataclass(frozen=True)
class RunName:
    """One run of an experiment, as its directory ``runs/SCENARIO-CONTROLLER-seedN`` names it."""

    scenario: str  # the scenario's ``name:``
    controller: str
    seed: int

    def __str__(self) -> str:
        return f"{self.scenario} {self.controller} seed {self.seed}"


@dataclass(frozen=True)
class FailedRun:
    run: RunName
    error: str

    def __str__(self) -> str:
        return f"{self.run}: {self.error}"


def summarise(results: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """One row per (scenario, controller): mean and standard deviation over seeds."""
    groups: dict[tuple[str, str], list[dict[str, Any]]] = defaultdict(list)
    for r in results:
        groups[(r["scenario"], r["controller"])].append(r)
    rows = []
    for (scenario, controller), runs in groups.items():

        def stat(values: list[float]) -> dict[str, float]:
            a = np.asarray(values)
            return {"mean": float(a.mean()), "std": float(a.std(ddof=1)) if len(a) > 1 else 0.0}

        rows.append(
            {
                "scenario": scenario,
                "controller": controller,
                "seeds": len(runs),
                "rmse_deg": {axis: stat([r["rmse_deg"][axis] for r in runs]) for axis in _AXES},
                "rmse_z_m": stat([r["rmse_z_m"] for r in runs]),
                "rmse_xy_m": stat([r["rmse_xy_m"] for r in runs]),
                "wall_s": stat([r["wall_s"] for r in runs]),
                "sim_s": stat([r["sim_s"] for r in runs]),
                "handed_back": sum(bool(r["handed_back"]) for r in runs),
            }
        )
    return rows


def mean_and_spread(s: dict[str, float], digits: int, seeds: int) -> str:
    """``mean ± std`` over the seeds of a row; one seed has no spread, so its value alone."""
    if seeds == 1:
        return f"{s['mean']:.{digits}f}"
    return f"{s['mean']:.{digits}f} ± {s['std']:.{digits}f}"


def spread_note(rows: list[dict[str, Any]]) -> str:
    """What the numbers of the summary ``rows`` are: with one seed a row's value stands alone."""
    seeds = {r["seeds"] for r in rows}
    if seeds == {1}:
        return "one seed per row, so no spread"
    spread = "mean ± sample standard deviation over seeds"
    return f"{spread}; a row of one seed: its value alone" if 1 in seeds else spread


def write_results_json(out_dir: Path, results: list[dict[str, Any]]) -> Path:
    """Write results.json: the list of the runs that flew (a reader sees the old file or the new one)."""
    path = out_dir / "results.json"
    write_atomic(path, (json.dumps(results, indent=2) + "\n").encode())
    return path


def write_results_md(
    out_dir: Path,
    results: list[dict[str, Any]],
    figures: list[Path],
    failed: Sequence[FailedRun] = (),
    not_flown: Sequence[RunName] | None = None,
) -> Path:
    """Write results.md: the summary table, the paper's (when gusts flew), the runs that failed, the figures.

    ``not_flown``: the runs an interrupt left unflown (None: the experiment was not interrupted; empty:
    it was, while the figures were drawn).
    """
    rows = summarise(results)
    lines = ["# Results", ""]
    if not_flown is not None and not not_flown:
        lines += [
            "**The experiment was interrupted** while its figures were drawn: every run flew; no figures.",
            "",
        ]
    elif not_flown is not None:
        finished = len(results) + len(failed)
        lines += [
            f"**The experiment was interrupted** after {finished} of {finished + len(not_flown)} runs; "
            "these did not fly, or not to the end:",
            "",
            *(f"- {run}" for run in not_flown),
            "",
        ]
    if not rows:
        lines.append("No run succeeded.")
    else:
        lines += [
            f"RMSE ({spread_note(rows)}); attitude in degrees, z and x-y in metres;",
            "wall is the wall-clock time of one run (SITL in lock-step and the daemon over MAVLink: UDP, or",
            "the in-memory link of `--transport memory`).",
            "",
            "| scenario | controller | seeds | roll | pitch | yaw | z | x-y | sim s | wall s | hand-backs |",
            "|---|---|---|---|---|---|---|---|---|---|---|",
        ]
        for r in rows:
            d = r["rmse_deg"]
            cells = [r["scenario"], r["controller"], str(r["seeds"])]
            n = r["seeds"]
            cells += [mean_and_spread(d[axis], 2, n) for axis in _AXES]
            cells += [mean_and_spread(r["rmse_z_m"], 3, n), mean_and_spread(r["rmse_xy_m"], 3, n)]
            cells += [f"{r['sim_s']['mean']:.0f}", f"{r['wall_s']['mean']:.1f}", str(r["handed_back"])]
            lines.append("| " + " | ".join(cells) + " |")
    if failed:
        lines += ["", "## Failed runs", "", "Not in the table above nor in results.json:", ""]
        lines += [f"- {f.run}: {' '.join(f.error.split())}" for f in failed]  # an error of one line
    if any(r["scenario"] == "gusts" for r in results):  # the paper's figures are of that scenario only
        paper = "; ".join(
            f"{k} {' / '.join(str(v) for v in vals)}" for k, vals in PAPER_GUSTS_RMSE_DEG.items()
        )
        lines += ["", f"The paper's table under gusts (RMSE, degrees, roll / pitch / yaw): {paper}"]
    lines.append("")
    lines += [f"![{p.stem}]({p.relative_to(out_dir)})" for p in figures]
    path = out_dir / "results.md"
    write_atomic(path, ("\n".join(lines) + "\n").encode())
    return path
