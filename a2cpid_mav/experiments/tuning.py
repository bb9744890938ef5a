"""The ``tuned-pid`` baseline: fixed gains optimised offline with scipy.optimize, flown through the real loop.

Cost: mean roll, pitch and yaw RMSE [deg] plus 10 x z RMSE [m] of one run of the scenario's airframe
with every disturbance taken out (the ``square`` scenario by default, so steps on every axis), each
candidate flown by the
daemon against the SITL in lock-step over UDP, exactly as the experiments fly. Roll and pitch share
their gains (the airframe is symmetric); z keeps its static gains. Nelder-Mead on the logarithms of
the gains keeps them positive; so it starts from the static defaults with roll and pitch K_i 0.05
instead of their 0. A point already flown is not flown again. The result is written as a config
overlay (``configs/tuned_pid.yaml``) with the cost, scenario, seed and evaluations in its header.
"""

from __future__ import annotations

import math
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
from scipy.optimize import minimize

from a2cpid_mav.config import Config
from a2cpid_mav.errors import ConfigError
from a2cpid_mav.experiments.runner import RunSpec, run_one
from a2cpid_mav.experiments.scenario import (
    check_duration,
    check_sitl_side,
    load_scenario,
    resolve_scenario,
    write_scenario_copy,
)
from a2cpid_mav.fileio import check_writable

__all__ = ["tune_pid"]

_NAMES = ("roll/pitch kp", "roll/pitch ki", "roll/pitch kd", "yaw kp", "yaw kd")


def _overlay(gains: np.ndarray) -> dict[str, Any]:
    kp, ki, kd, ykp, ykd = (float(g) for g in gains)

    def attitude() -> dict[str, Any]:  # one mapping per axis: a shared one would be dumped as a YAML alias
        return {"static": {"kp": kp, "ki": ki, "kd": kd}}

    yaw = {"static": {"kp": ykp, "ki": 0.0, "kd": ykd}}
    return {"axes": {"roll": attitude(), "pitch": attitude(), "yaw": yaw}}


def _cost(result: dict[str, Any]) -> float:
    if result["handed_back"]:
        return 1e3  # unstable or diverging: the worst
    d = result["rmse_deg"]
    return float((d["roll"] + d["pitch"] + d["yaw"]) / 3.0 + 10.0 * result["rmse_z_m"])


def _check_out(out_path: Path) -> None:
    """The overlay file can be written (a ConfigError naming ``--out`` if not, e.g. a directory)."""
    try:
        check_writable(out_path)
    except OSError as err:
        raise _out_error(out_path, err) from None


def _out_error(out_path: Path, err: OSError) -> ConfigError:
    return ConfigError(f"--out {out_path}: cannot write the file: {err.strerror or err}")


def tune_pid(
    out_path: Path,
    *,
    scenario: str = "square",
    duration_s: float = 40.0,
    seed: int = 0,
    max_evaluations: int = 40,
    log: Callable[[str], None] = print,
) -> dict[str, Any]:
    """Optimise the static gains; write the overlay to ``out_path``; return the summary.

    The evaluations' runs go to a temporary directory, removed at the end: only the overlay is kept.
    """
    import yaml

    path = resolve_scenario(scenario)
    name = load_scenario(path).name
    check_sitl_side(path)
    check_duration(duration_s)
    _check_out(out_path)  # now, not after the last of the evaluations
    base = Config().axes
    start = np.log([base.roll.static.kp, 0.05, base.roll.static.kd, base.yaw.static.kp, base.yaw.static.kd])
    with tempfile.TemporaryDirectory(prefix="a2cpid-tune-") as work_name:
        work = Path(work_name)
        tuning_scenario = write_scenario_copy(
            path,
            work / "scenario.yaml",
            name=f"{name}-tune",
            duration_s=duration_s,
            disturbances={"gusts": {"preset": "none"}},  # nor a mass schedule, noise or latency
        )

        # Cost by log gains, in the order flown; Nelder-Mead asks for its start point again.
        flown: dict[tuple[float, ...], float] = {}

        def objective(log_gains: np.ndarray) -> float:
            key = tuple(float(g) for g in log_gains)
            if key in flown:
                return flown[key]
            gains = np.exp(log_gains)
            spec = RunSpec(
                tuning_scenario, "pid", seed, work, overrides=_overlay(gains), label=f"eval{len(flown)}"
            )
            cost = flown[key] = _cost(run_one(spec))
            log(f"  eval {len(flown):3d}: cost {cost:8.4f}  " + " ".join(f"{g:.4g}" for g in gains))
            return cost

        initial_cost = objective(start)
        # maxfev counts Nelder-Mead's calls, and its first asks for the start again (not flown again):
        # so N calls fly the N runs of --evaluations N.
        result = minimize(
            objective, start, method="Nelder-Mead", options={"maxfev": max_evaluations, "xatol": 0.02}
        )
    best_log_gains, best_cost = min(flown.items(), key=lambda item: item[1])
    best = np.exp(best_log_gains)
    header = (
        "# tuned-pid: fixed gains optimised offline by `a2cpid-mav experiment tune` (scipy Nelder-Mead on\n"
        f"# log gains), scenario '{scenario}' for {duration_s:g} s, seed {seed}, its airframe, no\n"
        f"# disturbance, {len(flown)} evaluations. Cost = mean attitude RMSE [deg] + 10 x z RMSE [m]:\n"
        f"# {initial_cost:.4f} at the start (the static defaults, roll/pitch K_i 0.05 for the log search),\n"
        f"# {best_cost:.4f} tuned. Laid over each scenario's config by `--controller tuned-pid`\n"
        "# (axes only).\n"
    )
    try:
        out_path.write_text(header + yaml.safe_dump(_overlay(best), sort_keys=True))
    except OSError as err:
        raise _out_error(out_path, err) from None
    return {
        "cost_initial": initial_cost,
        "cost_tuned": best_cost,
        "gains": dict(zip(_NAMES, (float(g) for g in best), strict=True)),
        "evaluations": len(flown),
        "converged": bool(result.success),
        "log10_change": [math.log10(b / math.exp(s)) for b, s in zip(best, start, strict=True)],
    }
