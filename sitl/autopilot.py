"""ArduCopter-like onboard controller: modes, arming, offboard inputs, angle P -> rate PID, altitude loops.

Everything here works in the paper frame (phi, theta, psi, z up); MAVLink FRD/NED inputs are converted once,
on arrival. Outputs are normalised: thrust 0..1 of the full thrust, torques -1..1 of the full scales
(see docs/sitl.md and airframe.Airframe.full_*). No I/O: time comes in as `t_us` / `dt_s`.
"""

from __future__ import annotations

import math
from enum import IntEnum
from typing import NamedTuple

from .params import ParamStore

__all__ = [
    "GUIDED_MODES",
    "Autopilot",
    "Mode",
    "Output",
    "RatePid",
    "Sensed",
    "level_angles",
    "quat_to_euler_frd",
]

LAND_DISARM_DELAY_US = 1_000_000
_DEG = math.pi / 180.0
_PI = math.pi
LEVEL_LIMIT_RAD = math.radians(25.0)


class Mode(IntEnum):
    STABILIZE = 0
    ALT_HOLD = 2
    GUIDED = 4
    LOITER = 5
    RTL = 6
    LAND = 9
    BRAKE = 17
    GUIDED_NOGPS = 20


GUIDED_MODES = (Mode.GUIDED, Mode.GUIDED_NOGPS)
# Modes that hold a horizontal position (GPS modes; GUIDED while no offboard command steers it).
POSITION_MODES = (Mode.GUIDED, Mode.LOITER, Mode.RTL, Mode.LAND, Mode.BRAKE)
_NOT_ARMABLE = (Mode.LAND, Mode.BRAKE, Mode.RTL)  # as ArduCopter's allows_arming()
# Modes that need a position estimate (ArduCopter's requires_GPS()); LAND holds one only if it has it.
_NEEDS_POSITION = (Mode.GUIDED, Mode.LOITER, Mode.RTL, Mode.BRAKE)
_RTL_ARRIVED_M = 1.0  # [m] from home (and slower than 0.5 m/s): RTL has returned (WPNAV_RADIUS-like)


class RtlStage(IntEnum):
    """ArduCopter's RTL, simplified: climb to RTL_ALT, fly home, loiter RTL_LOIT_TIME, land."""

    CLIMB = 0
    RETURN = 1
    LOITER = 2
    LAND = 3


_GRAVITY_M_S2 = 9.80665


class Sensed(NamedTuple):
    """What the controller measures (paper frame).

    Angles [rad], Euler rates [rad/s], z [m], vz [m/s], vertical acceleration az [m/s^2].
    """

    phi: float
    theta: float
    psi: float
    dphi: float
    dtheta: float
    dpsi: float
    z: float
    vz: float
    az: float
    x: float = 0.0  # horizontal position [m] and velocity [m/s], paper frame (x north, y west)
    y: float = 0.0
    vx: float = 0.0
    vy: float = 0.0


class Output(NamedTuple):
    """Normalised demand: thrust 0..1, roll/pitch/yaw torque -1..1 in the paper's signs."""

    thrust: float = 0.0
    roll: float = 0.0
    pitch: float = 0.0
    yaw: float = 0.0


def _clip(v: float, lo: float, hi: float) -> float:
    return lo if v < lo else hi if v > hi else v


def _wrap(a: float) -> float:
    return (a + math.pi) % (2.0 * math.pi) - math.pi


def _sqrt_controller(error: float, p: float, accel: float) -> float:
    """ArduPilot's sqrt_controller for an error >= 0: ``p`` times it near the target, and beyond
    ``accel / p^2`` the speed that stops on it at ``accel`` (so the demand never asks for more)."""
    linear = accel / (p * p)
    if error <= linear:
        return p * error
    return math.sqrt(2.0 * accel * (error - linear / 2.0))


def level_angles(phi: float, theta: float) -> tuple[float, float]:
    """Roll and pitch of the attitude (phi, theta) in the principal ranges (-pi..pi, -pi/2..pi/2).

    The same rotation as the Euler angles given, whatever turns they have accumulated: the ZYX angles of
    its rotation matrix (third row -sin(theta), sin(phi) cos(theta), cos(phi) cos(theta)), so an upright
    vehicle after a flip (phi = 2 pi, or phi = theta = pi) is level.
    """
    ct = math.cos(theta)
    return math.atan2(math.sin(phi) * ct, math.cos(phi) * ct), math.asin(_clip(math.sin(theta), -1.0, 1.0))


def quat_to_euler_frd(w: float, x: float, y: float, z: float) -> tuple[float, float, float]:
    """ZYX Euler (roll, pitch, yaw) of a unit quaternion (MAVLink convention)."""
    roll = math.atan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
    pitch = math.asin(_clip(2.0 * (w * y - z * x), -1.0, 1.0))
    yaw = math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
    return roll, pitch, yaw


class RatePid:
    """Rate PID with clamped integrator and low-passed derivative of the error (ArduPilot style)."""

    __slots__ = ("actual", "d_filt", "d_term", "integ", "p_term", "prev_err", "target")

    def __init__(self) -> None:
        self.integ = 0.0
        self.prev_err: float | None = None
        self.d_filt = 0.0
        # Last terms, for PID_TUNING: target and actual rate [rad/s], P and D contributions.
        self.target = self.actual = self.p_term = self.d_term = 0.0

    def reset(self) -> None:
        self.integ = 0.0
        self.prev_err = None
        self.d_filt = 0.0

    def update(
        self,
        target: float,
        actual: float,
        dt: float,
        kp: float,
        ki: float,
        kd: float,
        imax: float,
        alpha: float,
    ) -> float:
        """One step; alpha is the D-term low-pass factor dt / (dt + 1 / (2 pi FLTD)), 1 = unfiltered."""
        err = target - actual
        integ = self.integ + ki * err * dt
        self.integ = -imax if integ < -imax else imax if integ > imax else integ
        if self.prev_err is not None and dt > 0.0:
            self.d_filt += alpha * ((err - self.prev_err) / dt - self.d_filt)
        self.prev_err = err
        self.target, self.actual = target, actual
        p = self.p_term = kp * err
        d = self.d_term = kd * self.d_filt
        return p + self.integ + d


class Autopilot:
    """State machine + cascaded controller. Call `update` at SCHED_LOOP_RATE."""

    def __init__(self, params: ParamStore) -> None:
        self.params = params
        self.mode = Mode.STABILIZE
        self.armed = False
        self.texts: list[tuple[int, str]] = []  # (MAV_SEVERITY, text) for the endpoint to send
        self.pids = (RatePid(), RatePid(), RatePid())
        self.acc_i = 0.0  # altitude accel-loop integrator [1/1000 throttle]
        self.z_target = 0.0
        self.psi_hold = 0.0
        self._landed_since: int | None = None
        # Offboard command state (paper frame). kind: "" none, "rates", "attitude", "actuator".
        self.off_kind = ""
        self.off_t_us: int | None = None
        self.off_rates = (0.0, 0.0, 0.0)
        self.off_angles = (0.0, 0.0, 0.0)
        self.off_thrust = 0.5
        self.off_thrust_ignored = False
        self.off_actuator = Output()
        self.failsafe = False
        self.takeoff_z: float | None = None  # GUIDED takeoff (MAV_CMD_NAV_TAKEOFF) climbing to this z [m]
        self.xy_target: tuple[float, float] | None = None  # position held in POSITION_MODES [m]
        # Where an RTL is (meaningful in RTL only); None: decided at the next update, which knows
        # whether the vehicle is on the ground (a noisy height does not).
        self.rtl_stage: RtlStage | None = None
        self._rtl_z = 0.0  # the altitude RTL returns at [m]
        self._rtl_loiter_since: int | None = None
        # Last targets, for ATTITUDE_TARGET.
        self.target_angles = (0.0, 0.0, 0.0)
        self.target_rates = (0.0, 0.0, 0.0)
        self.last = Output()
        self._last_t_us = 0
        self._last_sensed: Sensed | None = None
        self._gains_ver = -1
        # per controller dt (it alternates when SCHED_LOOP_RATE does not divide the physics rate)
        self._gains: dict[float, tuple[tuple[float, float, float, float, float], ...]] = {}
        self._view_ver = -1
        self._pd: dict[str, float] = {}

    # ------------------------------------------------------------------ commands
    def text(self, msg: str, severity: int = 6) -> None:
        self.texts.append((severity, msg))

    def set_mode(self, mode: int) -> bool:
        """Switch to ``mode``; False (and a STATUSTEXT) for an unknown mode, or, while armed, one that
        needs a position estimate the vehicle does not have (as ArduCopter: disarmed, any mode goes, and
        the pre-arm check refuses to arm in it)."""
        try:
            m = Mode(mode)
        except ValueError:
            return False
        if m in _NEEDS_POSITION and self.armed and not self.position_ok():
            self.text(f"Mode change failed: {m.name} requires position", 4)
            return False
        if m != self.mode:
            self.mode = m
            self.off_kind, self.off_t_us, self.failsafe = "", None, False
            self.takeoff_z = self.xy_target = None
            self._capture_hold()
            if m == Mode.RTL:
                self._start_rtl()
        return True

    def _start_rtl(self) -> None:
        """RTL starts again: its first stage is chosen by the next update (see :meth:`_rtl`)."""
        self.rtl_stage = None
        self._rtl_loiter_since = None

    def takeoff(self, altitude_m: float, landed: bool) -> tuple[bool, str]:
        """MAV_CMD_NAV_TAKEOFF as ArduCopter's GUIDED takes it: armed, on the ground, to an altitude above
        the vehicle's; it climbs at WPNAV_SPEED_UP and then holds, until a mode change, an offboard
        command or a disarm ends it."""
        if self.mode != Mode.GUIDED:
            return False, "Takeoff: only in GUIDED"
        if not self.armed:
            return False, "Takeoff: motors not armed"
        if not landed:
            return False, "Takeoff: already flying"
        s = self._last_sensed
        if not math.isfinite(altitude_m) or (s is not None and altitude_m <= s.z):
            return False, "Takeoff: altitude not above the vehicle"
        self.takeoff_z = altitude_m
        self.off_kind = ""
        return True, ""

    def position_ok(self) -> bool:
        """A position estimate (GPS fix) exists: not while SIM_GPS_DISABLE is set."""
        return self._view()["SIM_GPS_DISABLE"] < 1

    def _capture_hold(self) -> None:
        s = self._last_sensed
        if s is not None:
            self.z_target = s.z
            self.psi_hold = s.psi

    def arm(self, force: bool) -> tuple[bool, str]:
        if self.armed:
            return True, ""
        if self.mode in _NOT_ARMABLE and not force:
            return False, "Arm: Mode not armable"
        if not force and (why := self.prearm_failure()):
            return False, why
        self.armed = True
        self.takeoff_z = self.xy_target = None  # a takeoff is flown from its own arming, never resumed
        self._start_rtl()  # likewise an RTL (a forced arm in it): from the ground it only lands
        for p in self.pids:
            p.reset()
        self.acc_i = 0.0
        self._capture_hold()
        self.text("Arming motors")
        return True, ""

    def prearm_failure(self) -> str:
        """The first pre-arm check that fails ("" if all pass, or the vehicle is armed: ArduCopter checks
        only before arming): a mode that needs a position without one (mandatory, as ArduCopter's: also
        with ARMING_CHECK 0), or, unless ARMING_CHECK is 0, the vehicle tilted more than
        LEVEL_LIMIT_RAD, or a fresh raw-thrust offboard demand above hover in GUIDED. What SYS_STATUS's
        pre-arm health bit says too (ground stations show "ready to arm" from it)."""
        if self.armed:
            return ""
        if self.mode in _NEEDS_POSITION and not self.position_ok():
            return "PreArm: Need Position Estimate"
        if self.params["ARMING_CHECK"] < 1:
            return ""
        s = self._last_sensed
        if s is not None:
            roll, pitch = level_angles(s.phi, s.theta)
            if abs(roll) > LEVEL_LIMIT_RAD or abs(pitch) > LEVEL_LIMIT_RAD:
                return "PreArm: vehicle not level"
        fresh = self.mode in GUIDED_MODES and self._fresh(self._last_t_us)
        if fresh and self._raw_thrust_demand() > self.params["MOT_THST_HOVER"]:
            return "PreArm: offboard thrust above hover"
        return ""

    def disarm(self, force: bool, landed: bool) -> tuple[bool, str]:
        if not self.armed:
            return True, ""
        if not landed and not force:
            return False, "Disarm: vehicle flying (use force)"
        self.armed = False
        self.takeoff_z = None
        self.text("Disarming motors")
        return True, ""

    def _raw_thrust_demand(self) -> float:
        if self.off_kind == "actuator":
            return self.off_actuator.thrust
        if int(self.params["GUID_OPTIONS"]) & 8 and not self.off_thrust_ignored:
            return self.off_thrust
        return 0.0

    def offboard_attitude(
        self,
        t_us: int,
        type_mask: int,
        q: tuple[float, float, float, float],
        body_rates_frd: tuple[float, float, float],
        thrust: float,
    ) -> bool:
        """SET_ATTITUDE_TARGET. Returns False (ignored) outside GUIDED / GUIDED_NOGPS or on bad values."""
        if self.mode not in GUIDED_MODES:
            return False
        vals = (*q, *body_rates_frd, thrust)
        if not all(math.isfinite(v) for v in vals):
            return False
        if type_mask & 128:
            r = tuple(0.0 if type_mask & bit else v for bit, v in zip((1, 2, 4), body_rates_frd, strict=True))
            self.off_rates = (r[0], -r[1], -r[2])
            self.off_kind = "rates"
        else:
            n = math.sqrt(sum(c * c for c in q))
            if n < 1e-6:
                return False
            roll, pitch, yaw = quat_to_euler_frd(*(c / n for c in q))
            self.off_angles = (roll, -pitch, -yaw)
            self.off_kind = "attitude"
        self.off_thrust = _clip(thrust, 0.0, 1.0)
        self.off_thrust_ignored = bool(type_mask & 64)
        self._offboard_seen(t_us)
        return True

    def offboard_actuator(self, t_us: int, controls: tuple[float, ...]) -> bool:
        """SET_ACTUATOR_CONTROL_TARGET group 0: FRD roll, pitch, yaw -1..1, thrust 0..1."""
        if self.mode not in GUIDED_MODES or not all(math.isfinite(c) for c in controls[:4]):
            return False
        r, p, y, t = (_clip(c, -1.0, 1.0) for c in controls[:4])
        self.off_actuator = Output(_clip(t, 0.0, 1.0), r, -p, -y)
        self.off_kind = "actuator"
        self._offboard_seen(t_us)
        return True

    def _offboard_seen(self, t_us: int) -> None:
        self.takeoff_z = None  # an offboard command replaces a takeoff
        if self.failsafe:
            self.text("Guided: offboard stream resumed")
        self.failsafe = False
        self.off_t_us = t_us

    def _fresh(self, t_us: int) -> bool:
        return self.off_t_us is not None and t_us - self.off_t_us <= self.params["GUID_TIMEOUT"] * 1e6

    # ------------------------------------------------------------------ control
    def _view(self) -> dict[str, float]:
        """Plain-dict copy of the params, refreshed on change (a dict lookup is cheaper than a method)."""
        if self._view_ver != self.params.version:
            self._view_ver = self.params.version
            self._pd = {spec.name: v for _, spec, v in self.params}
        return self._pd

    def update(self, t_us: int, dt: float, s: Sensed, landed: bool) -> Output:
        self._last_t_us = t_us
        self._last_sensed = s
        P = self._view()
        if not self.armed:
            for pid in self.pids:
                pid.reset()
            self.acc_i = 0.0
            self.z_target, self.psi_hold = s.z, s.psi
            self.target_angles, self.target_rates = (s.phi, s.theta, s.psi), (0.0, 0.0, 0.0)
            self.last = Output()
            self._landed_since = None
            return self.last

        position_ok = self.position_ok()
        if not position_ok:
            self.xy_target = None  # a position held from before is stale when the GPS comes back
            if self.mode in _NEEDS_POSITION:
                self.set_mode(Mode.LAND)  # ArduCopter's EKF failsafe (FS_EKF_ACTION 1): no position, land
                self.text("EKF failsafe: no position estimate, LAND", 2)
        angles: tuple[float, float, float] | None = (0.0, 0.0, self.psi_hold)
        rates = (0.0, 0.0, 0.0)
        raw_thrust: float | None = None
        climb = 0.0
        mode = self.mode
        if mode in GUIDED_MODES and self.off_kind:
            if self.off_t_us is not None and t_us - self.off_t_us <= P["GUID_TIMEOUT"] * 1e6:
                if self.off_kind == "actuator":
                    self.last = self.off_actuator
                    self.psi_hold, self.z_target = s.psi, s.z
                    self.target_angles, self.target_rates = (s.phi, s.theta, s.psi), (0.0, 0.0, 0.0)
                    return self.last
                if self.off_kind == "rates":
                    angles, rates = None, self.off_rates
                    self.psi_hold = s.psi
                else:
                    angles = self.off_angles
                if self.off_thrust_ignored:
                    climb = 0.0
                elif int(P["GUID_OPTIONS"]) & 8:
                    raw_thrust = self.off_thrust
                else:
                    climb = self._climb_from_thrust(self.off_thrust)
            elif not self.failsafe:
                self.failsafe = True
                self.psi_hold = s.psi
                self.z_target = s.z
                self.text("Guided: offboard timeout, levelling", 4)
        elif self.takeoff_z is not None:
            climb, reached = self._climb_to(self.takeoff_z, dt, P)
            if reached:
                self.takeoff_z = None  # hold it
        elif mode == Mode.STABILIZE:
            raw_thrust = P["MOT_THST_HOVER"]  # RC-less: throttle stick at mid
        elif mode == Mode.LAND:
            climb = self._descent(s, P)
        elif mode == Mode.RTL:
            climb = self._rtl(t_us, dt, s, landed, P)
        if mode in POSITION_MODES and not self.off_kind and position_ok:
            angles = self._hold_position(s, landed, P)

        if angles is not None:
            lim = P["ATC_RATE_MAX"] * _DEG
            # Errors the short way round: after a flip phi (or theta) is 2 pi, which is level again.
            e0 = angles[0] - s.phi
            if not -_PI <= e0 <= _PI:
                e0 = _wrap(e0)
            e1 = angles[1] - s.theta
            if not -_PI <= e1 <= _PI:
                e1 = _wrap(e1)
            r0 = P["ATC_ANG_RLL_P"] * e0
            r1 = P["ATC_ANG_PIT_P"] * e1
            r2 = P["ATC_ANG_YAW_P"] * _wrap(angles[2] - s.psi)
            rates = (
                -lim if r0 < -lim else lim if r0 > lim else r0,
                -lim if r1 < -lim else lim if r1 > lim else r1,
                -lim if r2 < -lim else lim if r2 > lim else r2,
            )
            self.target_angles = angles
        else:
            self.target_angles = (s.phi, s.theta, s.psi)
        self.target_rates = rates

        if raw_thrust is not None:
            thrust = raw_thrust
            self.z_target = s.z
        else:
            thrust = self._altitude(dt, s, climb, landed)
        idle = landed and thrust <= P["MOT_THST_HOVER"] * 0.999 and raw_thrust is None
        meas = (s.dphi, s.dtheta, s.dpsi)
        out = [0.0, 0.0, 0.0]
        if not idle:
            gains = self._rate_gains(dt)
            for k in range(3):
                pid = self.pids[k]
                if landed:
                    pid.reset()  # no integrator wind-up while sitting on the ground
                v = pid.update(rates[k], meas[k], dt, *gains[k])
                out[k] = -1.0 if v < -1.0 else 1.0 if v > 1.0 else v
        else:
            for pid in self.pids:
                pid.reset()
        self.last = Output(_clip(thrust, 0.0, 1.0), out[0], out[1], out[2])

        if self.landing() and landed:
            if self._landed_since is None:
                self._landed_since = t_us
            elif t_us - self._landed_since >= LAND_DISARM_DELAY_US:
                self.armed = False
                self.text("Land complete, disarming")
        else:
            self._landed_since = None
        return self.last

    def _hold_position(self, s: Sensed, landed: bool, P: dict[str, float]) -> tuple[float, float, float]:
        """Roll and pitch that hold the horizontal position (ArduPilot AC_PosControl xy, simplified):
        position error -> speed demand (PSC_POSXY_P, square-root shaped to stop at half of WPNAV_ACCEL:
        the other half is the speed loop's room to follow it, or it passes the target); speed
        error x PSC_VELXY_P -> acceleration, at most WPNAV_ACCEL (in LAND less over the last metre);
        tilted for it through the plant's x'' = g (theta cos psi + phi sin psi), y'' = g (theta sin psi
        - phi cos psi). The position held is where the vehicle stops when the hold begins (its stopping
        point at WPNAV_ACCEL), as LOITER and BRAKE take it; on the ground, none."""
        if landed:
            self.xy_target = None
            return (0.0, 0.0, self.psi_hold)
        accel = P["WPNAV_ACCEL"] / 100.0
        if self.xy_target is None:
            reach = math.hypot(s.vx, s.vy) / (2.0 * accel)
            self.xy_target = (s.x + s.vx * reach, s.y + s.vy * reach)
        kp, kv = P["PSC_POSXY_P"], P["PSC_VELXY_P"]
        ex, ey = self.xy_target[0] - s.x, self.xy_target[1] - s.y
        error_m = math.hypot(ex, ey)
        speed = _sqrt_controller(error_m, kp, 0.5 * accel)
        if self.mode == Mode.RTL:  # on its way home, at most RTL_SPEED (0: WPNAV_SPEED)
            speed = min(speed, (P["RTL_SPEED"] or P["WPNAV_SPEED"]) / 100.0)
        speed = speed / error_m if error_m > 0.0 else 0.0
        ax = kv * (speed * ex - s.vx)
        ay = kv * (speed * ey - s.vy)
        if self.landing():  # lean less near the ground: it touches down level (the plant freezes it)
            accel *= min(max(s.z, 0.0), 1.0)
        norm = math.hypot(ax, ay)
        if norm > accel:
            ax, ay = ax * accel / norm, ay * accel / norm
        c, sn = math.cos(s.psi), math.sin(s.psi)
        theta = math.atan2(ax * c + ay * sn, _GRAVITY_M_S2)
        phi = math.atan2(ax * sn - ay * c, _GRAVITY_M_S2)
        return (phi, theta, self.psi_hold)

    def landing(self) -> bool:
        """Descending to land: LAND, or RTL's last stage (both disarm a second after touch-down)."""
        return self.mode == Mode.LAND or (self.mode == Mode.RTL and self.rtl_stage == RtlStage.LAND)

    def _climb_to(self, z_m: float, dt: float, P: dict[str, float]) -> tuple[float, bool]:
        """The climb rate [m/s] that takes the altitude target up to ``z_m`` at WPNAV_SPEED_UP, slowing
        at WPNAV_ACCEL_Z to stop there (NAV_TAKEOFF's and RTL's climb), and whether it is there."""
        remaining_m = max(z_m - self.z_target, 0.0)
        stopping = math.sqrt(2.0 * P["WPNAV_ACCEL_Z"] / 100.0 * remaining_m)
        climb = min(P["WPNAV_SPEED_UP"] / 100.0, stopping, remaining_m / dt) if dt > 0.0 else 0.0
        return climb, remaining_m <= climb * dt

    @staticmethod
    def _descent(s: Sensed, P: dict[str, float]) -> float:
        """LAND's climb rate [m/s]: WPNAV_SPEED_DN down to LAND_ALT_LOW, then LAND_SPEED (ArduCopter's
        LAND_SPEED_HIGH 0)."""
        if s.z > P["LAND_ALT_LOW"] / 100.0:
            return -max(P["WPNAV_SPEED_DN"], P["LAND_SPEED"]) / 100.0
        return -P["LAND_SPEED"] / 100.0

    def _rtl(self, t_us: int, dt: float, s: Sensed, landed: bool, P: dict[str, float]) -> float:
        """Advance RTL's stages; the climb rate demand [m/s] (the horizontal target is set here, the
        position hold flies to it). It starts with the climb to RTL_ALT (or, above it, at the current
        altitude); on the ground it only lands (ArduCopter's RTL there disarms)."""
        if self.rtl_stage is None:
            self._rtl_z = max(s.z, P["RTL_ALT"] / 100.0)
            self.rtl_stage = RtlStage.LAND if landed else RtlStage.CLIMB
        if self.rtl_stage == RtlStage.CLIMB:
            climb, reached = self._climb_to(self._rtl_z, dt, P)
            if reached:
                self.rtl_stage = RtlStage.RETURN
                self.xy_target = (0.0, 0.0)  # home, held through the return, the wait and the landing
            return climb
        if self.rtl_stage == RtlStage.RETURN:
            if math.hypot(s.x, s.y) < _RTL_ARRIVED_M and math.hypot(s.vx, s.vy) < 0.5:
                self.rtl_stage = RtlStage.LOITER
                self._rtl_loiter_since = t_us
            return 0.0
        if self.rtl_stage == RtlStage.LOITER:
            since = self._rtl_loiter_since if self._rtl_loiter_since is not None else t_us
            if t_us - since >= P["RTL_LOIT_TIME"] * 1000.0:
                self.rtl_stage = RtlStage.LAND
            return 0.0
        return self._descent(s, P)

    def _rate_gains(self, dt: float) -> tuple[tuple[float, float, float, float, float], ...]:
        """(P, I, D, IMAX, D filter factor) per axis, recomputed only when a parameter or dt changed."""
        P = self.params
        if self._gains_ver != P.version:
            self._gains_ver = P.version
            self._gains.clear()
        g = self._gains.get(dt)
        if g is None:
            gains = []
            for a in ("RLL", "PIT", "YAW"):
                n = f"ATC_RAT_{a}_"
                f = P[n + "FLTD"]
                alpha = 1.0 if f <= 0.0 else dt / (dt + 1.0 / (2.0 * math.pi * f))
                gains.append((P[n + "P"], P[n + "I"], P[n + "D"], P[n + "IMAX"], alpha))
            g = self._gains[dt] = tuple(gains)
        return g

    def _climb_from_thrust(self, thrust: float) -> float:
        """ArduPilot climb-rate semantics: 0.5 hold, 1 full PILOT_SPEED_UP, 0 full PILOT_SPEED_DN [m/s]."""
        P = self._view()
        if thrust >= 0.5:
            return (thrust - 0.5) * 2.0 * P["PILOT_SPEED_UP"] / 100.0
        return -(0.5 - thrust) * 2.0 * P["PILOT_SPEED_DN"] / 100.0

    def _altitude(self, dt: float, s: Sensed, climb_m_s: float, landed: bool) -> float:
        """Position P -> velocity P -> acceleration PI (ArduPilot AC_PosControl z, units as its params)."""
        P = self._view()
        hover = P["MOT_THST_HOVER"]
        if landed and climb_m_s <= 0.0:
            self.acc_i = 0.0
            self.z_target = s.z
            return 0.0
        self.z_target += climb_m_s * dt
        leash = 2.0  # m: keep the target near the vehicle so a stuck climb does not wind up
        self.z_target = _clip(self.z_target, s.z - leash, s.z + leash)
        vz_d = P["PSC_POSZ_P"] * (self.z_target - s.z) + climb_m_s
        az_d = P["PSC_VELZ_P"] * (vz_d - s.vz)  # m/s^2
        err_cmss = (az_d - s.az) * 100.0
        imax = P["PSC_ACCZ_IMAX"]
        self.acc_i = _clip(self.acc_i + P["PSC_ACCZ_I"] * err_cmss * dt, -imax, imax)
        thr = hover + (P["PSC_ACCZ_P"] * err_cmss + self.acc_i) * 0.001
        tilt = max(math.cos(s.phi) * math.cos(s.theta), 0.5)
        return _clip(thr / tilt, 0.0, 1.0)
