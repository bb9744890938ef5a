"""The simulated vehicle: plant + motors + gusts + mass schedule + sensors + onboard autopilot, no I/O.

Time is an integer count of microseconds (`time_us`), advanced by whole physics steps, so that lockstep runs
are bit-for-bit reproducible. All randomness comes from one seed, split into independent streams for the
gusts, the controller's sensor noise and the telemetry's sensor noise.
"""

from __future__ import annotations

from collections import deque
from math import cos
from typing import NamedTuple

import numpy as np

from .airframe import Airframe
from .autopilot import Autopilot, Sensed
from .motors import Motors
from .params import ParamStore
from .plant import Plant
from .rc import RcInput
from .scenario import Scenario
from .wind import GustConfig, GustModel

__all__ = ["Snapshot", "Vehicle"]


class Snapshot(NamedTuple):
    """Measured state in the paper frame (noise and latency applied), stamped with the sim time it shows."""

    time_us: int
    x: float
    y: float
    z: float
    phi: float
    theta: float
    psi: float
    vx: float
    vy: float
    vz: float
    dphi: float
    dtheta: float
    dpsi: float


class _Noise:
    """Block-drawn Gaussian noise from its own generator (scalar draws from numpy are slow)."""

    def __init__(self, rng: np.random.Generator) -> None:
        self.rng = rng
        self.buf: list[list[float]] = []
        self.i = 0

    def draw9(self) -> list[float]:
        if self.i >= len(self.buf):
            self.buf = self.rng.standard_normal((512, 9)).tolist()
            self.i = 0
        self.i += 1
        return self.buf[self.i - 1]


class Vehicle:
    def __init__(
        self,
        airframe: Airframe,
        params: ParamStore,
        scenario: Scenario | None = None,
        physics_hz: int = 1000,
        period_us: int = 10_000,
    ) -> None:
        if physics_hz <= 0 or 1_000_000 % physics_hz:
            raise ValueError(f"physics rate {physics_hz} Hz must divide 1e6 (a whole number of microseconds)")
        self.af = airframe
        self.params = params
        self.scenario = scenario or Scenario()
        self.step_us = 1_000_000 // physics_hz
        self.h = self.step_us * 1e-6
        self.period_us = period_us
        self.time_us = 0
        self.plant = Plant(airframe)
        self.motors = Motors(airframe)
        self.autopilot = Autopilot(params)
        self.rc = RcInput(params)
        self.full_thrust_n = airframe.full_thrust_n
        self.full_roll_n = airframe.full_roll_n
        self.full_yaw_n_m = airframe.full_yaw_n_m
        params.force("SIM_ACT_THR_N", self.full_thrust_n)
        params.force("SIM_ACT_RLL_N", self.full_roll_n)
        params.force("SIM_ACT_PIT_N", self.full_roll_n)
        params.force("SIM_ACT_YAW_NM", self.full_yaw_n_m)
        sc = self.scenario
        if sc.gusts is not None:
            for name, v in zip(
                ("SIM_GUST_TAU", "SIM_GUST_RHO", "SIM_GUST_RP_K", "SIM_GUST_YAW_K", "SIM_GUST_Z_K"),
                (sc.gusts.tau_s, sc.gusts.rho, sc.gusts.k_rp, sc.gusts.k_yaw, sc.gusts.k_z),
                strict=True,
            ):
                params.force(name, v)
        if sc.sensor_noise is not None:
            params.force("SIM_NOISE_ATT", sc.sensor_noise.attitude_rad)
            params.force("SIM_NOISE_RATE", sc.sensor_noise.rate_rad_s)
            params.force("SIM_NOISE_POS", sc.sensor_noise.position_m)
        if sc.telemetry_latency_periods is not None:
            params.force("SIM_TLM_LAT", sc.telemetry_latency_periods)
        gust_ss, ctrl_ss, tlm_ss = np.random.SeedSequence(sc.seed).spawn(3)
        self.gusts = GustModel(self._gust_cfg(), np.random.default_rng(gust_ss))
        self._ctrl_noise = _Noise(np.random.default_rng(ctrl_ss))
        self._tlm_noise = _Noise(np.random.default_rng(tlm_ss))
        self._pver = -1
        self._gusty = False
        self._noise = (0.0, 0.0, 0.0)
        self._latency = 0
        self._ctrl_phase = 0  # controller scheduling phase [Hz us]; fires when it reaches 1e6
        self._ctrl_inc = 0
        self._last_ctrl_us: int | None = None
        self._lag = self.motors.tau_s > 0.0
        self._w2 = (0.0, 0.0, 0.0, 0.0)
        self.az = 0.0
        self.gust = (0.0, 0.0, 0.0, 0.0)
        self._mass_next_us = 0
        self.mass_kg = airframe.mass_kg
        self._history: deque[Snapshot] = deque(maxlen=102)
        self._snap: Snapshot | None = None
        self._refresh_params()
        if self._latency:
            self._prime_latency()

    def _prime_latency(self) -> None:
        """With a telemetry latency from the start (a scenario's), the vehicle has run SIM_TLM_LAT
        periods, on the ground and idle, before its first sample is shown: from then on every sample
        shown is a new one, one period on per period, as a lock-step companion needs (it acts on new
        samples only, and the vehicle moves only when commanded). A latency set in flight starts a
        fresh history instead, whose first samples repeat: a lock-step run stalls on them."""
        self._history.append(self._measure(self.time_us))
        self.advance(self._latency * self.period_us)

    # ------------------------------------------------------------------ parameters
    def _gust_cfg(self) -> GustConfig:
        P = self.params
        return GustConfig(
            P["SIM_GUST_TAU"], P["SIM_GUST_RHO"], P["SIM_GUST_RP_K"], P["SIM_GUST_YAW_K"], P["SIM_GUST_Z_K"]
        )

    def _refresh_params(self) -> None:
        P = self.params
        self._pver = P.version
        self.gusts.reconfigure(self._gust_cfg())
        self._gusty = self.gusts.cfg.rho > 0.0
        if not self._gusty:
            # Gusts off: no gust acts (plant, accelerometer, SIM_GUST) and none is left to resume from.
            self.gust = (0.0, 0.0, 0.0, 0.0)
            self.gusts.d[:] = (0.0, 0.0, 0.0, 0.0)
        self._noise = (P["SIM_NOISE_ATT"], P["SIM_NOISE_RATE"], P["SIM_NOISE_POS"])
        latency = int(P["SIM_TLM_LAT"])
        if latency != self._latency:
            # The history is recorded only while latency is on: a new value starts from a fresh one
            # (never replaying snapshots from before a pause).
            self._history.clear()
            self._latency = latency
        # The controller runs SCHED_LOOP_RATE times per simulated second on physics-step boundaries
        # (e.g. 400 Hz at 1 kHz physics: every 3, 2, 3, 2 ... steps, with the true dt each time).
        self._ctrl_inc = min(int(P["SCHED_LOOP_RATE"]) * self.step_us, 1_000_000)
        if self._last_ctrl_us is None:
            self._ctrl_phase = 1_000_000 - self._ctrl_inc  # first step runs the controller

    # ------------------------------------------------------------------ simulation
    @property
    def landed(self) -> bool:
        return self.plant.on_ground

    def sensed(self) -> Sensed:
        """The controller's measurement (its own noise stream)."""
        s = self.plant.s
        na, nr, npos = self._noise
        if na or nr or npos:
            w = self._ctrl_noise.draw9()
            return Sensed(
                s[3] + na * w[0], s[4] + na * w[1], s[5] + na * w[2],
                s[9] + nr * w[3], s[10] + nr * w[4], s[11] + nr * w[5],
                s[2] + npos * w[6], s[8], self.az, s[0], s[1], s[6], s[7],
            )  # fmt: skip
        return Sensed(s[3], s[4], s[5], s[9], s[10], s[11], s[2], s[8], self.az, s[0], s[1], s[6], s[7])

    def _vertical_accel(self) -> float:
        """Accelerometer's vertical (earth z up) acceleration excluding gravity's bias [m/s^2]."""
        if self.plant.on_ground:
            return 0.0
        s = self.plant.s
        return self.motors.u[0] / self.mass_kg * cos(s[3]) * cos(s[4]) - self.af.gravity_m_s2 + self.gust[3]

    def step(self) -> None:
        """One physics step: controller (SCHED_LOOP_RATE times per second), motors, gusts, mass, RK4."""
        if self.params.version != self._pver:
            self._refresh_params()
        t_us = self.time_us
        if t_us >= self._mass_next_us:
            self._update_mass()
        motors = self.motors
        self._ctrl_phase += self._ctrl_inc
        if self._ctrl_phase >= 1_000_000:
            self._ctrl_phase -= 1_000_000
            self._control()
        if self._lag:
            motors.lag_step(self._w2, self.h)
        u1, u2, u3, u4 = motors.u
        if self._gusty:
            g = self.gust = self.gusts.step(self.h)
            self.plant.step(self.h, u1, u2, u3, u4, self.mass_kg, g[0], g[1], g[2], g[3])
        else:
            self.plant.step(self.h, u1, u2, u3, u4, self.mass_kg)
        self.time_us = t_us + self.step_us
        if self._latency and self.time_us // self.period_us != t_us // self.period_us:
            self._history.append(self._measure(self.time_us))

    def _control(self) -> None:
        self.az = self._vertical_accel()
        ap = self.autopilot
        last = self._last_ctrl_us
        # First run: the nominal period 1 / SCHED_LOOP_RATE, i.e. 1e6 / _ctrl_inc physics steps of step_us.
        dt = (self.time_us - last) * 1e-6 if last is not None else self.step_us / self._ctrl_inc
        self._last_ctrl_us = self.time_us
        out = ap.update(self.time_us, dt, self.sensed(), self.plant.on_ground)
        w2 = self._w2 = self.motors.command(
            out.thrust * self.full_thrust_n,
            out.roll * self.full_roll_n,
            out.pitch * self.full_roll_n,
            out.yaw * self.full_yaw_n_m,
            ap.armed,
        )
        if not self._lag:
            self.motors.set_demand(w2)

    def advance(self, dt_us: int) -> None:
        """Advance by whole physics steps covering dt_us."""
        end = self.time_us + dt_us
        while self.time_us < end:
            self.step()

    def _update_mass(self) -> None:
        sched = self.scenario.mass_schedule
        t_s = self.time_us * 1e-6
        factor = sched.factor(t_s)
        self.mass_kg = self.af.mass_kg * factor
        if sched.scale_inertia:
            self.plant.scale_inertia(factor)
        later = [t for t in sched.times_s if t > t_s]
        self._mass_next_us = round(later[0] * 1e6) if later else 2**62

    # ------------------------------------------------------------------ telemetry
    def _measure(self, time_us: int) -> Snapshot:
        s = self.plant.s
        na, nr, npos = self._noise
        if na or nr or npos:
            w = self._tlm_noise.draw9()
            return Snapshot(
                time_us,
                s[0] + npos * w[6], s[1] + npos * w[7], s[2] + npos * w[8],
                s[3] + na * w[0], s[4] + na * w[1], s[5] + na * w[2],
                s[6], s[7], s[8],
                s[9] + nr * w[3], s[10] + nr * w[4], s[11] + nr * w[5],
            )  # fmt: skip
        return Snapshot(time_us, *s)

    def snapshot(self) -> Snapshot:
        """What telemetry shows now: fresh (one noise draw per sim instant) or SIM_TLM_LAT periods old."""
        if self._latency:
            if len(self._history) > self._latency:
                return self._history[-1 - self._latency]
            if self._history:
                return self._history[0]
        if self._snap is None or self._snap.time_us != self.time_us:
            self._snap = self._measure(self.time_us)
        return self._snap
