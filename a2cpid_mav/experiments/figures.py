"""PNG figures like the paper's, from the runs' step logs and .tlogs (the SITL's truth streams)."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

from a2cpid_mav.daemon.steplog import read_step_log
from a2cpid_mav.mavlink.tlog import TlogReader

__all__ = ["make_figures", "plot_dynamic_gains", "plot_tracking", "remove_figures"]


def _truth(tlog: Path) -> dict[str, np.ndarray]:
    """The SITL's SIM_GUST (rad/s^2) and SIM_MASS (kg) streams from a run's .tlog."""
    gust_t, gust, mass_t, mass = [], [], [], []
    for _, msg in TlogReader(tlog):
        kind = msg.get_type()
        if kind == "DEBUG_VECT":
            gust_t.append(msg.time_usec / 1e6)
            gust.append((msg.x, msg.y, msg.z))
        elif kind == "NAMED_VALUE_FLOAT":
            mass_t.append(msg.time_boot_ms / 1e3)
            mass.append(msg.value)
    return {
        "gust_t": np.asarray(gust_t),
        "gust": np.asarray(gust).reshape(-1, 3),
        "mass_t": np.asarray(mass_t),
        "mass": np.asarray(mass),
    }


def _pair(
    results: list[dict[str, Any]], scenario: str, first: str, second: str
) -> tuple[dict[str, Any] | None, dict[str, Any] | None]:
    """The runs of two controllers to draw together: those of the lowest seed both flew (the same gusts
    and masses); where they share none (a run failed), ``first``'s lowest seed and no ``second``."""

    def by_seed(controller: str) -> dict[int, dict[str, Any]]:
        return {r["seed"]: r for r in results if r["scenario"] == scenario and r["controller"] == controller}

    a, b = by_seed(first), by_seed(second)
    common = sorted(a.keys() & b.keys())
    if common:
        return a[common[0]], b[common[0]]
    return (a[min(a)] if a else None), None


def _has_gusts(truth: dict[str, np.ndarray] | None) -> bool:
    return truth is not None and len(truth["gust"]) > 0 and bool(np.abs(truth["gust"]).max() > 0)


def remove_figures(out_dir: Path) -> None:
    """Remove the PNGs of ``OUT/figures`` (they are ours: those of an earlier experiment there would not
    match this one's results)."""
    fig_dir = out_dir / "figures"
    if fig_dir.is_dir():
        for png in fig_dir.glob("*.png"):
            png.unlink()


def make_figures(out_dir: Path, results: list[dict[str, Any]]) -> list[Path]:
    """Write the figures of every scenario that has the runs they need into ``OUT/figures``, and only
    those (an earlier experiment's are removed first); return their paths."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig_dir = out_dir / "figures"
    fig_dir.mkdir(parents=True, exist_ok=True)
    remove_figures(out_dir)
    written: list[Path] = []

    def save(fig: Any, name: str) -> None:
        path = fig_dir / f"{name}.png"
        fig.tight_layout()
        fig.savefig(path, dpi=110)
        plt.close(fig)
        written.append(path)

    for scenario in sorted({r["scenario"] for r in results}):
        a2c, pid = _pair(results, scenario, "a2cpid", "pid")
        if a2c is not None:
            log = read_step_log(Path(a2c["step_log"]))
            t = log["t_s"] - log["t_s"][0]
            # Tracking with the identifier's estimate and its ±3 sigma band, over the gains: roll and
            # pitch, or the altitude where the attitude never moved (the mass schedule's hover).
            tracked = _tracked_axes(log)
            fig, axes = plt.subplots(2 * len(tracked), 1, figsize=(9, 5 * len(tracked)), sharex=True)
            for row, axis in enumerate(tracked):
                plot_tracking(axes[2 * row], t, log, axis)
                plot_dynamic_gains(axes[2 * row + 1], t, log, axis)
            axes[-1].set_xlabel("t [s]")
            if tracked == ("z",):
                fig.suptitle(f"{scenario}: A2CPID altitude tracking (roll and pitch stayed level)")
                save(fig, f"{scenario}_altitude")
            else:
                fig.suptitle(f"{scenario}: A2CPID {' and '.join(tracked)} tracking")
                save(fig, f"{scenario}_attitude")
            # x-y path.
            fig, ax = plt.subplots(figsize=(5.5, 5))
            ax.plot(log["x_ref_m"], log["y_ref_m"], "k--", lw=1, label="reference")
            ax.plot(log["x_m"], log["y_m"], lw=1.2, label="A2CPID")
            if pid is not None:
                plog = read_step_log(Path(pid["step_log"]))
                ax.plot(plog["x_m"], plog["y_m"], lw=1, alpha=0.7, label="PID")
            ax.set_xlabel("x north [m]")
            ax.set_ylabel("y west [m]")
            ax.axis("equal")
            ax.legend(fontsize=8)
            ax.set_title(f"{scenario}: x-y path")
            save(fig, f"{scenario}_xy")
            # Rewards.
            fig, ax = plt.subplots(figsize=(9, 3.5))
            for axis in ("roll", "pitch", "yaw", "z"):
                ax.plot(t, log[f"{axis}_reward"], lw=0.8, label=axis)
            ax.set_xlabel("t [s]")
            ax.set_ylabel("reward")
            ax.set_yscale("symlog", linthresh=1e-4)
            ax.legend(fontsize=8)
            ax.set_title(f"{scenario}: rewards during learning")
            save(fig, f"{scenario}_rewards")
        tuned_a2c, tuned_pid = _pair(results, scenario, "tuned-a2cpid", "tuned-pid")
        # The SITL's truth (gusts, mass) is the scenario's: read it once, from one learning run's tlog.
        truth_run = a2c if a2c is not None else tuned_a2c
        truth = _truth(Path(truth_run["tlog"])) if truth_run is not None and truth_run.get("tlog") else None
        if tuned_a2c is not None and tuned_pid is not None and _has_gusts(truth):
            pair = ((tuned_a2c, "A2CPID on the tuned gains"), (tuned_pid, "tuned PID"))
            save(_against(plt, scenario, *pair), f"{scenario}_tuned_a2cpid_vs_tuned_pid")
        if a2c is None or pid is None:
            continue
        alog, plog = read_step_log(Path(a2c["step_log"])), read_step_log(Path(pid["step_log"]))
        ta, tp = alog["t_s"] - alog["t_s"][0], plog["t_s"] - plog["t_s"][0]
        if truth is not None and len(truth["mass"]) and np.ptp(truth["mass"]) > 0:
            fig, (ax, mx) = plt.subplots(2, 1, figsize=(9, 5.5), sharex=True, height_ratios=(3, 1))
            ax.plot(ta, alog["z_ref"], "k--", lw=1, label="reference")
            ax.plot(ta, alog["z"], lw=1.2, label="A2CPID")
            ax.plot(tp, plog["z"], lw=1, label="PID")
            ax.set_ylabel("z [m]")
            ax.legend(fontsize=8)
            mx.plot(truth["mass_t"] - truth["mass_t"][0], truth["mass"], color="gray")
            mx.set_ylabel("mass [kg]")
            mx.set_xlabel("t [s]")
            fig.suptitle(f"{scenario}: altitude under the mass schedule")
            save(fig, f"{scenario}_altitude_mass")
        if truth is not None and _has_gusts(truth):
            fig, ax = plt.subplots(figsize=(9, 3.5))
            tg = truth["gust_t"] - truth["gust_t"][0]
            for i, name in enumerate(("d1 (phi)", "d2 (theta)", "d3 (psi)")):
                ax.plot(tg, truth["gust"][:, i], lw=0.8, label=name)
            ax.set_xlabel("t [s]")
            ax.set_ylabel("gust [rad/s^2]")
            ax.legend(fontsize=8)
            ax.set_title(f"{scenario}: Gauss-Markov gust disturbances")
            save(fig, f"{scenario}_gusts")
            save(_against(plt, scenario, (a2c, "A2CPID"), (pid, "PID")), f"{scenario}_a2cpid_vs_pid")
    return written


def _tracked_axes(log: dict[str, np.ndarray]) -> tuple[str, ...]:
    """The attitude axes (roll, pitch) whose reference or measurement moved during the flight; the
    altitude alone when neither did: a level hover's tracking figure would show only the estimate's
    noise around a flat line."""
    moved = tuple(axis for axis in ("roll", "pitch") if _moved(log[axis]) or _moved(log[f"{axis}_ref"]))
    return moved or ("z",)


def _moved(values: np.ndarray) -> bool:
    finite = values[np.isfinite(values)]
    return finite.size > 0 and float(np.ptp(finite)) > 0.0


# Drawing order of the tracking plot, bottom to top: the measurement must never be hidden.
_Z_BAND, _Z_ESTIMATE, _Z_REFERENCE, _Z_MEASURED = 1, 2, 3, 4


def plot_tracking(ax: Any, t: np.ndarray, log: dict[str, np.ndarray], axis: str) -> None:
    """One axis's reference and measurement over the identifier's estimate s_m and its ±3 sigma band:
    the band translucent at the bottom, s_m dashed above it, the measurement solid on top. Attitude
    axes in degrees, z in metres."""
    scale, unit = (1.0, "m") if axis == "z" else (math.degrees(1.0), "deg")
    sm, sig = log[f"{axis}_sm"] * scale, log[f"{axis}_sigma"] * scale
    ax.fill_between(
        t, sm - 3 * sig, sm + 3 * sig, color="tab:orange", alpha=0.2, lw=0, zorder=_Z_BAND, label="s_m ± 3σ"
    )
    ax.plot(t, sm, color="tab:orange", ls="--", lw=0.7, zorder=_Z_ESTIMATE, label="s_m")
    ax.plot(t, log[f"{axis}_ref"] * scale, "k--", lw=1, zorder=_Z_REFERENCE, label="reference")
    ax.plot(t, log[axis] * scale, color="tab:blue", lw=1.4, zorder=_Z_MEASURED, label=f"{axis} (measured)")
    # The band of the first, untrained steps is wide: scale the axis to the flight, not to the band.
    flown = np.concatenate([log[f"{axis}_ref"], log[axis]]) * scale
    flown = flown[np.isfinite(flown)]
    if flown.size:
        low, high = float(flown.min()), float(flown.max())
        margin = 0.25 * (high - low) if high > low else 1.0
        ax.set_ylim(low - margin, high + margin)
    ax.set_ylabel(f"{axis} [{unit}]")
    ax.legend(loc="upper right", fontsize=7)


def plot_dynamic_gains(ax: Any, t: np.ndarray, log: dict[str, np.ndarray], axis: str) -> None:
    """One axis's dynamic gain increments K_d (kp, ki, kd) over time."""
    for gain in ("kp", "ki", "kd"):
        ax.plot(t, log[f"{axis}_{gain}_d"], lw=1, label=f"{gain} dynamic")
    ax.set_ylabel(f"{axis} K_d")
    ax.legend(loc="upper right", fontsize=7)


def _against(
    plt: Any, scenario: str, learner: tuple[dict[str, Any], str], baseline: tuple[dict[str, Any], str]
) -> Any:
    """Roll, pitch and yaw of a learning run against a fixed-gain run of the same scenario and seed."""
    (lrun, lname), (brun, bname) = learner, baseline
    llog, blog = read_step_log(Path(lrun["step_log"])), read_step_log(Path(brun["step_log"]))
    tl, tb = llog["t_s"] - llog["t_s"][0], blog["t_s"] - blog["t_s"][0]
    deg = math.degrees(1.0)
    fig, axes = plt.subplots(3, 1, figsize=(9, 8), sharex=True)
    for ax, axis in zip(axes, ("roll", "pitch", "yaw"), strict=True):
        ax.plot(tl, llog[f"{axis}_ref"] * deg, "k--", lw=1, label="reference")
        ax.plot(tb, blog[axis] * deg, lw=1, label=f"{bname} ({brun['rmse_deg'][axis]:.2f} deg RMSE)")
        ax.plot(tl, llog[axis] * deg, lw=1, label=f"{lname} ({lrun['rmse_deg'][axis]:.2f} deg RMSE)")
        ax.set_ylabel(f"{axis} [deg]")
        ax.legend(fontsize=8, loc="upper right")
    axes[-1].set_xlabel("t [s]")
    fig.suptitle(f"{scenario}, seed {lrun['seed']}: {lname} against {bname}")
    return fig
