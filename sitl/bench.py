"""Throughput of the SITL without sockets: plant + onboard controller + MAVLink telemetry and command parsing.

The loop is the lockstep loop with an in-memory link: each 10 ms control period one SET_ATTITUDE_TARGET is
parsed and applied, physics runs 10 steps at 1 kHz, and ATTITUDE + LOCAL_POSITION_NED (plus the default
slower streams) are encoded at 100 Hz.
"""

from __future__ import annotations

import time
from dataclasses import asdict, dataclass
from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from .airframe import load_airframe
from .autopilot import Mode
from .endpoint import Endpoint
from .params import ParamStore
from .vehicle import Vehicle

__all__ = ["BenchResult", "best_of", "run_bench"]


@dataclass(frozen=True)
class BenchResult:
    realtime_factor: float
    physics_steps_per_s: float
    sim_seconds: float
    wall_seconds: float
    physics_hz: int
    telemetry_hz: float
    messages_per_s: float
    final_altitude_m: float

    def as_dict(self) -> dict[str, float]:
        return {k: float(v) for k, v in asdict(self).items()}


def best_of(repeat: int, **kwargs: Any) -> BenchResult:
    """Fastest of `repeat` runs (as timeit does): other load on the machine only ever slows a run down."""
    runs = [run_bench(**kwargs) for _ in range(max(1, repeat))]
    return max(runs, key=lambda r: r.realtime_factor)


def run_bench(
    seconds: float = 5.0,
    airframe: str = "paper",
    physics_hz: int = 1000,
    period_ms: int = 10,
    parse: bool = False,
) -> BenchResult:
    """Simulate `seconds` of flight (climb to about 1 m and hold) as fast as possible.

    parse=False applies the per-period SET_ATTITUDE_TARGET directly (the loop the target is set for);
    parse=True feeds it as MAVLink bytes through the endpoint's parser, as in lockstep over UDP.
    """
    params = ParamStore(None)
    v = Vehicle(load_airframe(airframe), params, physics_hz=physics_hz, period_us=period_ms * 1000)
    period_us = period_ms * 1000
    ep = Endpoint(v, ["bench"])
    link = ep.links[0]
    for msgid in (mavlink.MAVLINK_MSG_ID_ATTITUDE, mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED):
        link.overrides[msgid] = period_us
    gcs = mavlink.MAVLink(None, srcSystem=255, srcComponent=190)

    def command(thrust: float) -> bytes:
        msg = gcs.set_attitude_target_encode(0, 1, 1, 0, (1.0, 0.0, 0.0, 0.0), 0.0, 0.0, 0.0, thrust)
        return bytes(msg.pack(gcs))

    climb, hold = command(0.7), command(0.5)
    v.autopilot.set_mode(Mode.GUIDED)
    v.step()
    v.autopilot.arm(force=False)
    periods = max(1, round(seconds * 1e6 / period_us))
    tx0 = ep.count.tx_msgs
    t0 = time.perf_counter()
    ap = v.autopilot
    for k in range(periods):
        up = v.plant.s[2] < 1.0 and k < periods // 2
        if parse:
            ep.receive(0, climb if up else hold)
        else:
            ap.offboard_attitude(v.time_us, 0, (1.0, 0.0, 0.0, 0.0), (0.0, 0.0, 0.0), 0.7 if up else 0.5)
        v.advance(period_us)
        ep.poll()
        link.out.clear()
    wall = time.perf_counter() - t0
    sim = periods * period_us / 1e6
    steps = sim * physics_hz
    return BenchResult(
        realtime_factor=sim / wall,
        physics_steps_per_s=steps / wall,
        sim_seconds=sim,
        wall_seconds=wall,
        physics_hz=physics_hz,
        telemetry_hz=1e6 / period_us,
        messages_per_s=(ep.count.tx_msgs - tx0) / wall,
        final_altitude_m=v.plant.s[2],
    )
