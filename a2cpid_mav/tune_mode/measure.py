"""Measure tune mode: rate-tracking RMSE with the default gains and with tune mode, over seeds.

    python -m a2cpid_mav.tune_mode.measure [--seeds 5] [--duration 60] [--speed 3] [--json]

Each run is the lock-step SITL with ``configs/scenarios/tune_mass.yaml`` (mass x2 from t = 0; the seed
varies the gusts) and the scripted pilot (:mod:`.pilot`) flying hover then the square path. A tune
run adds ``a2cpid-mav run --mode tune`` as its own process, stopped by SIGTERM after the flight; the
run fails unless every gain reads back equal to its original afterwards. The RMSE of desired - achieved
body rate [rad/s] per axis is taken from the pilot's own PID_TUNING stream, after take-off (t >= 3 s)
and over the second half of the flight.
"""

from __future__ import annotations

import argparse
import json
import math
import signal
import subprocess
import sys
import tempfile
from pathlib import Path
from typing import Any

import yaml

from a2cpid_mav.argtypes import positive_float, positive_int
from a2cpid_mav.config.schema import load_yaml_mapping
from a2cpid_mav.mavlink.params import values_match
from a2cpid_mav.sitl_process import free_udp_port, start_sitl
from a2cpid_mav.tune_mode.pilot import ScriptedPilot
from a2cpid_mav.tune_mode.rate_model import gain_params

__all__ = ["fly_once", "main"]

SCENARIO = Path(__file__).resolve().parent.parent.parent / "configs" / "scenarios" / "tune_mass.yaml"
_FROM_S = 3.0


def _tuner(url: str, tmp: Path, config: Path | None) -> subprocess.Popen[bytes]:
    command = [sys.executable, "-m", "a2cpid_mav", "run", "--mode", "tune", "--connect", url, "--quiet"]
    command += ["--log-dir", str(tmp / "logs"), "--config", str(_tuner_overlay(tmp, config))]
    return subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.PIPE)


def _tuner_overlay(tmp: Path, config: Path | None) -> Path:
    """``config`` (read as the product reads it) plus this run's backup dir and link timeouts, in ``tmp``."""
    overlay = tmp / "tune.yaml"
    base = load_yaml_mapping(config) if config is not None else {}
    base.setdefault("tune", {})["backup_dir"] = str(tmp)
    # Lock-step heartbeats are 1 Hz of wall time with three processes on two cores: allow for late ones.
    base.setdefault("link", {}).setdefault("heartbeat_timeout_s", 3.0)
    base["link"].setdefault("telemetry_timeout_s", 1.0)
    overlay.write_text(yaml.safe_dump(base))
    return overlay


def fly_once(
    seed: int, *, tune: bool, duration_s: float, speed: float, config: Path | None = None
) -> dict[str, Any]:
    """One flight; the RMSE per axis and, for a tune run, the tuner's output and the read-back check."""
    with tempfile.TemporaryDirectory(prefix="a2cpid-tune-") as name:
        tmp = Path(name)
        scenario = load_yaml_mapping(SCENARIO)
        scenario["seed"] = seed
        (tmp / "scenario.yaml").write_text(yaml.safe_dump(scenario))
        gcs_port = free_udp_port()
        sitl = start_sitl(
            params_path=tmp / "eeprom.params",
            extra_args=[
                "--lockstep",
                "--scenario",
                str(tmp / "scenario.yaml"),
                "--out",
                f"udpin:127.0.0.1:{gcs_port}",
            ],
        )
        pilot = ScriptedPilot(gcs_port)
        tuner = None
        try:
            pilot.hello()
            originals = {n: pilot.read_param(n) for n in gain_params()}
            if tune:
                tuner = _tuner(sitl.companion_url, tmp, config)
                _wait_for_tuner(pilot, tuner)
            pilot.prepare()
            pilot.fly(duration_s, speed=speed)
            out: dict[str, Any] = {"seed": seed, "tune": tune}
            if tuner is not None:
                tuner.send_signal(signal.SIGTERM)
                stdout, stderr = tuner.communicate(timeout=60)
                out["tuner_exit"] = tuner.returncode
                out["tuner"] = stdout.decode().strip() or stderr.decode().strip()[-400:]
                back = {n: pilot.read_param(n) for n in gain_params()}
                out["restored"] = all(values_match(originals[n], back[n]) for n in originals)
                tuned = sorted(tmp.glob("tuned-gains-*.yaml"))
                if tuned:
                    data = load_yaml_mapping(tuned[-1])
                    out["tuned_gains"] = {p["name"]: p["value"] for p in data["params"]}
            rec = pilot.record
            out["rmse"] = rec.rmse(_FROM_S)
            out["rmse_second_half"] = rec.rmse(duration_s / 2.0)
            return out
        finally:
            if tuner is not None and tuner.poll() is None:
                tuner.kill()
                tuner.wait()
            pilot.close()
            sitl.stop()


def _wait_for_tuner(pilot: ScriptedPilot, tuner: subprocess.Popen[bytes], timeout_s: float = 20.0) -> None:
    """The tuner is ready when it has enabled PID_TUNING (after its backup): GCS_PID_MASK reads 7."""
    import time

    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if tuner.poll() is not None:
            raise RuntimeError(f"the tuner exited early: {tuner.communicate()[1].decode()[-400:]}")
        if int(pilot.read_param("GCS_PID_MASK")) == 7:
            time.sleep(0.5)  # its stream requests follow the mask
            return
        time.sleep(0.1)
    raise TimeoutError("the tuner never enabled PID_TUNING")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m a2cpid_mav.tune_mode.measure", description=__doc__)
    parser.add_argument("--seeds", type=positive_int, default=5)
    parser.add_argument("--first-seed", type=int, default=1)
    parser.add_argument("--duration", type=positive_float, default=60.0, help="flight time [s] (default 60)")
    parser.add_argument("--speed", type=positive_float, default=3.0, help="times real time (default 3)")
    parser.add_argument("--config", type=Path, help="config overlay for the tuner")
    parser.add_argument("--json", type=Path, help="write the runs to this JSON file")
    args = parser.parse_args(argv)
    runs = []
    for seed in range(args.first_seed, args.first_seed + args.seeds):
        for tune in (False, True):
            run = fly_once(seed, tune=tune, duration_s=args.duration, speed=args.speed, config=args.config)
            runs.append(run)
            extra = f" restored={run.get('restored')}" if tune else ""
            rmse = " ".join(f"{v:.4f}" for v in run["rmse"])
            half = " ".join(f"{v:.4f}" for v in run["rmse_second_half"])
            print(
                f"seed {seed} {'tune   ' if tune else 'default'} rmse {rmse}  2nd half {half}{extra}",
                flush=True,
            )
    _summary(runs)
    if args.json:
        args.json.write_text(json.dumps(runs, indent=2))
    return 0


def _summary(runs: list[dict[str, Any]]) -> None:
    for key in ("rmse", "rmse_second_half"):
        print(f"{key} [rad/s], mean over seeds: axis default tune change")
        for axis, name in enumerate(("roll", "pitch", "yaw")):
            d = [r[key][axis] for r in runs if not r["tune"]]
            t = [r[key][axis] for r in runs if r["tune"]]
            md, mt = sum(d) / len(d), sum(t) / len(t)
            per_seed = " ".join(f"{100 * (b / a - 1):+.1f}" for a, b in zip(d, t, strict=True))
            print(f"  {name:5s} {md:.4f} {mt:.4f} {100 * (mt / md - 1):+.1f} %   per seed [%]: {per_seed}")
    bad = [r["seed"] for r in runs if r["tune"] and not r.get("restored")]
    print("originals read back after every tune run" if not bad else f"NOT restored: seeds {bad}")
    if any(math.isnan(v) for r in runs for v in r["rmse"]):
        print("warning: some axis had no PID_TUNING samples")


if __name__ == "__main__":
    raise SystemExit(main())
