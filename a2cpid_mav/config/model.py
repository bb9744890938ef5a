"""The configuration tree of a2cpid_mav: frozen dataclasses whose defaults are the documented defaults.

Units. Each control axis has an *axis unit* (rad for roll, pitch and yaw; m for z) and a *command unit*
(N for roll and pitch, the paper's u2 and u3 as differential rotor thrust; N m for yaw, the paper's u4;
m/s^2 for z, the vertical acceleration asked of the collective thrust on top of gravity). Gains are
command units per axis unit (kp), per axis unit second (ki) and per axis unit per second (kd).

Defaults come from the authors' reference implementation (REFERENCE §1): static gains, a dynamic
domain of half the static gains (0.1 for the attitude I terms), hidden layers of 5 units, weights
drawn from U(-1e-3, 1e-3), gamma 0.99, learning rates 0.01 (z), 1e-4 (roll, pitch), 1e-3 (yaw).
The default scales are 1, so the networks see radians, metres and command units as the authors' code
does; the scales let another airframe or unit choice keep the network inputs near one.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Literal

from a2cpid_mav.config.schema import section, setting
from a2cpid_mav.connection_string import connection_string_problem

__all__ = [
    "AXIS_NAMES",
    "AxesConfig",
    "AxisConfig",
    "Config",
    "ControlConfig",
    "FlightConfig",
    "LearnerConfig",
    "LinkConfig",
    "LoggingConfig",
    "OuterLoopConfig",
    "PersistenceConfig",
    "PidGains",
    "RateAxesConfig",
    "ReferenceConfig",
    "SafetyConfig",
    "TuneConfig",
    "VehicleConfig",
]

AXIS_NAMES = ("roll", "pitch", "yaw", "z")


@dataclass(frozen=True)
class PidGains:
    """Proportional, integral and derivative gains of one axis."""

    kp: float = setting(0.0, unit="command unit / axis unit", doc="proportional gain", min=0.0)
    ki: float = setting(0.0, unit="command unit / (axis unit s)", doc="integral gain", min=0.0)
    kd: float = setting(0.0, unit="command unit / (axis unit / s)", doc="derivative gain", min=0.0)

    def as_tuple(self) -> tuple[float, float, float]:
        return (self.kp, self.ki, self.kd)


@dataclass(frozen=True)
class AxisConfig:
    """PID limits and A2CPID hyper-parameters of one axis (see the module docstring for units)."""

    static: PidGains = section(PidGains, doc="static gains K_s, fixed for the whole flight")
    dynamic_domain: PidGains = section(
        PidGains, doc="K_dom: the dynamic increments K_d lie in [-K_dom, K_dom] by construction"
    )
    integral_limit: float = setting(
        1.0,
        unit="axis unit s",
        doc="anti-windup clamp on the error integral e_i",
        min=0.0,
        min_exclusive=True,
    )
    output_limit: float = setting(
        1.0,
        unit="command unit",
        doc="the command is saturated to [-limit, limit]",
        min=0.0,
        min_exclusive=True,
    )
    derivative_filter_s: float = setting(
        0.02,
        unit="s",
        doc="time constant of the low-pass on the error difference, used when no measured rate is given",
        min=0.0,
    )
    state_scale: float = setting(
        1.0,
        unit="axis unit",
        doc="network inputs are states and errors divided by this, so radians and metres share one design",
        min=0.0,
        min_exclusive=True,
    )
    command_scale: float = setting(
        1.0,
        unit="command unit",
        doc="network inputs are commands divided by this",
        min=0.0,
        min_exclusive=True,
    )
    learning_rate: float = setting(1e-4, unit="1", doc="Adam step size of this axis", min=0.0, max=1.0)
    gamma: float = setting(0.99, unit="1", doc="discount factor of the TD error", min=0.0, max=1.0)
    eta: float = setting(
        0.1, unit="1", doc="keeps the actor loss alive when the TD error vanishes: (eta + |delta|)", min=0.0
    )
    sigma_domain: float = setting(
        math.pi / 36,
        unit="axis unit",
        doc="identifier spread bound: sigma = sigma_domain (1 + tanh(.)), so 0 < sigma < 2 sigma_domain",
        min=0.0,
        min_exclusive=True,
    )
    w_estimate: float = setting(1.0, unit="1", doc="w1: weight of (s_m - s)^2 (eta + |delta|)", min=0.0)
    w_spread: float = setting(1.0, unit="1", doc="w2: weight of sqrt(2 pi e sigma^2)", min=0.0)
    w_critic: float = setting(1.0, unit="1", doc="w3: weight of the critic loss delta^2", min=0.0)
    r_estimate: float = setting(1.0, unit="1", doc="r1: reward weight of (s_m - s)^2", min=0.0)
    r_estimate_rate: float = setting(
        0.0, unit="1", doc="r2: reward weight of (ds_m - ds)^2, differences per control period", min=0.0
    )
    r_effort: float = setting(0.0, unit="1", doc="r3: reward weight of u^2 (scaled command)", min=0.0)
    r_tracking: float = setting(
        1.0,
        unit="1",
        doc="reward weight of (s_m - s_ref)^2, the tracking term of the authors' code (0 = the paper's text)",
        min=0.0,
    )


def _axis(
    static: tuple[float, float, float],
    domain: tuple[float, float, float],
    *,
    learning_rate: float,
    sigma_domain: float,
    integral_limit: float,
    output_limit: float,
    state_scale: float,
    command_scale: float,
) -> AxisConfig:
    return AxisConfig(
        static=PidGains(*static),
        dynamic_domain=PidGains(*domain),
        integral_limit=integral_limit,
        output_limit=output_limit,
        state_scale=state_scale,
        command_scale=command_scale,
        learning_rate=learning_rate,
        sigma_domain=sigma_domain,
    )


def _roll_pitch() -> AxisConfig:
    return _axis(
        (0.5, 0.0, 0.2),
        (0.25, 0.1, 0.1),
        learning_rate=1e-4,
        sigma_domain=math.pi / 36,
        integral_limit=1.0,
        output_limit=3.0,
        state_scale=1.0,
        command_scale=1.0,
    )


def _yaw() -> AxisConfig:
    return _axis(
        (3.0, 0.0, 0.3),
        (1.5, 0.1, 0.15),
        learning_rate=1e-3,
        sigma_domain=math.pi / 36,
        integral_limit=1.0,
        output_limit=0.15,
        state_scale=1.0,
        command_scale=1.0,
    )


def _z() -> AxisConfig:
    return _axis(
        (15.0, 2.0, 15.0),
        (7.5, 1.0, 7.5),
        learning_rate=1e-2,
        sigma_domain=0.5,
        integral_limit=2.0,
        output_limit=9.0,
        state_scale=1.0,
        command_scale=1.0,
    )


def _rate_attitude(static: tuple[float, float, float], domain: tuple[float, float, float]) -> AxisConfig:
    return _axis(
        static,
        domain,
        learning_rate=1e-3,
        sigma_domain=math.pi / 36,
        integral_limit=0.5,
        output_limit=3.0,
        state_scale=1.0,
        command_scale=1.0,
    )


def _rate_roll_pitch() -> AxisConfig:
    return _rate_attitude((4.5, 0.0, 0.05), (2.25, 0.5, 0.025))


def _rate_yaw() -> AxisConfig:
    return _rate_attitude((2.5, 0.0, 0.0), (1.25, 0.25, 0.025))


@dataclass(frozen=True)
class RateAxesConfig:
    """Attitude axes for ``rates`` mode: the command is a body rate [rad/s] for the autopilot's rate loop.

    Command unit here is rad/s, so gains are (rad/s)/rad, (rad/s)/(rad s) and (rad/s)/(rad/s). The z
    axis is shared with torque mode (``axes.z``).
    """

    roll: AxisConfig = section(_rate_roll_pitch, doc="roll angle -> roll rate command (command unit rad/s)")
    pitch: AxisConfig = section(
        _rate_roll_pitch, doc="pitch angle -> pitch rate command (command unit rad/s)"
    )
    yaw: AxisConfig = section(_rate_yaw, doc="yaw angle -> yaw rate command (command unit rad/s)")


@dataclass(frozen=True)
class AxesConfig:
    """The four SISO channels of the paper."""

    roll: AxisConfig = section(_roll_pitch, doc="roll phi (axis unit rad, command unit N)")
    pitch: AxisConfig = section(_roll_pitch, doc="pitch theta (axis unit rad, command unit N)")
    yaw: AxisConfig = section(_yaw, doc="yaw psi (axis unit rad, command unit N m)")
    z: AxisConfig = section(_z, doc="altitude z, up (axis unit m, command unit m/s^2)")

    def in_order(self) -> tuple[AxisConfig, AxisConfig, AxisConfig, AxisConfig]:
        """The axes in AXIS_NAMES order, the order of every per-axis array."""
        return (self.roll, self.pitch, self.yaw, self.z)


@dataclass(frozen=True)
class LearnerConfig:
    """Shape and optimiser of the A2CPID networks (shared by the four axes, which are batched)."""

    dynamic_gains: bool = setting(
        True, unit="1", doc="false gives the static-only PID baseline (K_d = 0, nothing learned)"
    )
    learn: bool = setting(True, unit="1", doc="false keeps the current networks frozen (no updates)")
    seed: int = setting(0, unit="1", doc="seed of weight initialisation and identifier sampling", min=0)
    # At most 256 units: the learner is sized for a small computer (the paper's nets have 5), and a
    # width of 100000 passed the check only to fail allocating 75 GB.
    tuner_hidden: int = setting(
        5, unit="units", doc="width of each of the two self-tuning hidden layers", min=1, max=256
    )
    identifier_hidden: int = setting(
        5, unit="units", doc="width of each of the two actor and critic hidden layers", min=1, max=256
    )
    init_range: float = setting(
        1e-3, unit="1", doc="weights and biases start uniform in [-init_range, init_range]", min=0.0
    )
    adam_beta1: float = setting(0.9, unit="1", doc="Adam first-moment decay", min=0.0, max=0.999999)
    adam_beta2: float = setting(0.999, unit="1", doc="Adam second-moment decay", min=0.0, max=0.999999)
    adam_epsilon: float = setting(1e-8, unit="1", doc="Adam denominator guard", min=0.0, min_exclusive=True)
    adam_amsgrad: bool = setting(
        False,
        unit="1",
        doc="AMSGrad (Reddi et al. 2018): the denominator keeps the largest second moment seen, so steps "
        "shrink with the gradients instead of growing back to the full learning rate; false is the "
        "paper's Adam",
    )
    actor_loss: Literal["paper", "reference_code"] = setting(
        "paper",
        unit="1",
        doc="paper: L_a = w1 (s_m - s)^2 (eta + |delta|) + w2 sqrt(2 pi e sigma^2), on the sample "
        "s_m; reference_code: the authors' code's L_a = w1 (mu - s)^2 (eta + |delta|) "
        "+ (c (sigma - |mu - s|))^2 + w2 sqrt(2 pi e sigma^2), on the mean mu, with c = "
        "sigma_match_weight (reward, TD error and critic loss are the same in both)",
    )
    sigma_match_weight: float = setting(
        0.1,
        unit="1",
        doc="c of the reference_code actor loss's sigma-matching term (c (sigma - |mu - s|))^2; "
        "unused with actor_loss: paper",
        min=0.0,
    )

    @property
    def updates(self) -> bool:
        """The networks are trained while flying (dynamic gains on and learning not frozen)."""
        return self.learn and self.dynamic_gains


@dataclass(frozen=True)
class ControlConfig:
    """The control loop."""

    rate_hz: float = setting(
        100.0, unit="Hz", doc="control loop rate (one learner step per period)", min=1.0, max=400.0
    )
    mode: Literal["rates", "torque"] = setting(
        "rates",
        unit="1",
        doc="rates: SET_ATTITUDE_TARGET body rates + thrust (portable); torque: SET_ACTUATOR_CONTROL_TARGET",
    )


@dataclass(frozen=True)
class ReferenceConfig:
    """What to fly, in the paper's frame: x north, y west, z up, from the origin ``origin`` names."""

    kind: Literal["hover", "waypoint", "square", "helix", "figure_eight"] = setting(
        "hover", unit="1", doc="shape of the reference (hover and waypoint hold center and altitude)"
    )
    origin: Literal["takeover", "home"] = setting(
        "takeover",
        unit="1",
        doc="takeover: the shape is flown from where the vehicle is, and the way it heads, when the daemon "
        "takes control (on the ground: the take-off point; in the air: where the pilot handed over); "
        "home: from the origin of the vehicle's LOCAL_POSITION_NED, heading north",
    )
    center_x_m: float = setting(0.0, unit="m", doc="centre of the shape, north of the origin")
    center_y_m: float = setting(0.0, unit="m", doc="centre of the shape, west of the origin")
    altitude_m: float = setting(1.0, unit="m", doc="height above the origin", min=0.0, max=500.0)
    amplitude_m: float = setting(
        1.0,
        unit="m",
        doc="half-size of the square, radius of the helix, half-width of the figure-eight",
        min=0.0,
    )
    period_s: float = setting(20.0, unit="s", doc="one lap of the shape", min=0.1)
    yaw_amplitude_rad: float = setting(
        0.0,
        unit="rad",
        doc="yaw of hover/waypoint, or amplitude of the square path's yaw square wave (from the origin's "
        "heading)",
    )
    climb_rate_m_s: float = setting(0.0, unit="m/s", doc="climb rate of the helix")
    start_delay_s: float = setting(
        5.0, unit="s", doc="hover at the shape's start point before it begins", min=0.0
    )


@dataclass(frozen=True)
class OuterLoopConfig:
    """Position PID (static gains, the same for x and y) giving the desired pitch and roll."""

    kp: float = setting(
        0.122, unit="rad/m", doc="tilt per metre of position error (0.122 = 7 deg/m)", min=0.0
    )
    ki: float = setting(0.0, unit="rad/(m s)", doc="tilt per metre second of error integral", min=0.0)
    kd: float = setting(0.122, unit="rad/(m/s)", doc="tilt per metre per second of velocity error", min=0.0)
    tilt_limit_rad: float = setting(0.35, unit="rad", doc="largest desired roll or pitch", min=0.0, max=1.2)


@dataclass(frozen=True)
class VehicleConfig:
    """What the command mapping needs to know of the airframe (defaults: the SITL's paper airframe)."""

    mass_kg: float = setting(
        0.65, unit="kg", doc="nominal mass, for the thrust feed-forward", min=0.0, min_exclusive=True
    )
    gravity_m_s2: float = setting(
        9.81, unit="m/s^2", doc="gravitational acceleration", min=0.0, min_exclusive=True
    )
    thrust_full_scale_n: float = setting(
        12.753, unit="N", doc="collective thrust at normalised thrust 1", min=0.0, min_exclusive=True
    )
    roll_torque_full_scale_n: float = setting(
        3.188,
        unit="N",
        doc="roll input u2 at normalised roll torque 1 (torque mode)",
        min=0.0,
        min_exclusive=True,
    )
    pitch_torque_full_scale_n: float = setting(
        3.188,
        unit="N",
        doc="pitch input u3 at normalised pitch torque 1 (torque mode)",
        min=0.0,
        min_exclusive=True,
    )
    yaw_torque_full_scale_nm: float = setting(
        0.1528,
        unit="N m",
        doc="yaw input u4 at normalised yaw torque 1 (torque mode)",
        min=0.0,
        min_exclusive=True,
    )
    read_full_scales: bool = setting(
        True,
        unit="1",
        doc="in torque mode, read the full scales from the vehicle's SIM_ACT_* params if it has them",
    )


@dataclass(frozen=True)
class LinkConfig:
    """MAVLink connection and link-loss detection."""

    connect: str = setting(
        "udpin:127.0.0.1:14540",
        unit="1",
        doc="pymavlink/MAVProxy style URL (udpin:, udpout:, tcp:, /dev/tty...,BAUD); --connect overrides",
        check=connection_string_problem,
    )
    allow_remote: bool = setting(False, unit="1", doc="allow udpin on a non-loopback address")
    heartbeat_wait_s: float = setting(
        10.0, unit="s", doc="how long start-up waits for the vehicle's heartbeat", min=0.0, min_exclusive=True
    )
    heartbeat_timeout_s: float = setting(
        3.5,
        unit="s",
        doc="no vehicle heartbeat (1 Hz) for this long = link lost; a lost stream is caught sooner by the "
        "telemetry timeout, so this need not be tight (1.2 s tripped on one lost heartbeat)",
        min=0.0,
        min_exclusive=True,
    )
    telemetry_timeout_s: float = setting(
        0.5, unit="s", doc="no attitude telemetry for this long = link lost", min=0.0, min_exclusive=True
    )
    signing_key_file: str = setting(
        "",
        unit="1",
        doc="MAVLink 2 signing: file with a passphrase on one line, key = its sha256 (as MAVProxy's "
        "'signing setup'); sign all sent, accept only signed; empty = off; --signing-key overrides",
    )
    spin_wait_s: float = setting(
        0.0,
        unit="s",
        doc="busy-poll the link this long before sleeping: for lock-step simulation with a core per "
        "process (a sleeping core wakes slower than the simulator replies); 0 on a vehicle (burns CPU)",
        min=0.0,
        max=0.01,
    )


@dataclass(frozen=True)
class FlightConfig:
    """How the daemon takes and gives back control."""

    vehicle_mode: Literal["GUIDED_NOGPS", "GUIDED"] = setting(
        "GUIDED_NOGPS", unit="1", doc="the autopilot mode in which the daemon commands"
    )
    take_control: bool = setting(
        False, unit="1", doc="switch the vehicle to vehicle_mode at start-up (else wait for the pilot to)"
    )
    arm: bool = setting(
        False, unit="1", doc="arm the vehicle at start-up (else wait for the pilot to arm it)"
    )
    raw_thrust: bool = setting(
        True,
        unit="1",
        doc="set GUID_OPTIONS bit 3 so SET_ATTITUDE_TARGET thrust is raw thrust, not climb rate "
        "(rates mode; the old value is restored on exit)",
    )
    handback_mode: Literal["none", "ALT_HOLD", "LOITER", "RTL", "LAND"] = setting(
        "ALT_HOLD",
        unit="1",
        doc="mode to switch to when the daemon gives control back on an abnormality or exit (LOITER "
        "holds the position, RTL flies home and lands; a vehicle that refuses them, having no position "
        "estimate, gets ALT_HOLD for LOITER and LAND for RTL)",
    )


@dataclass(frozen=True)
class SafetyConfig:
    """Limits past which the daemon stops commanding."""

    max_attitude_error_rad: float = setting(
        0.6, unit="rad", doc="roll or pitch error above this hands control back", min=0.0, min_exclusive=True
    )
    max_telemetry_age_s: float = setting(
        0.1,
        unit="s",
        doc="never act on attitude that arrived this much later than the fastest sample, nor on a "
        "position this much older (vehicle clock) than the attitude it goes with",
        min=0.0,
        min_exclusive=True,
    )
    max_packet_loss: float = setting(
        0.2,
        unit="1",
        doc="vehicle packet loss (sequence gaps over the last 1000 expected frames) above this = "
        "degraded link: hand back and do not take control until it is below again",
        min=0.0,
        max=1.0,
        min_exclusive=True,
    )


@dataclass(frozen=True)
class PersistenceConfig:
    """Saving what was learned."""

    save_interval_s: float = setting(
        10.0, unit="s", doc="save the learner state this often while learning (and on exit)", min=0.1
    )


@dataclass(frozen=True)
class LoggingConfig:
    """Logs and the status line."""

    tlog: bool = setting(True, unit="1", doc="record all MAVLink traffic to a .tlog in the log directory")
    step_log: bool = setting(True, unit="1", doc="write the per-step CSV log (see docs/daemon.md)")
    status_interval_s: float = setting(1.0, unit="s", doc="status line period on stderr (0 = off)", min=0.0)


@dataclass(frozen=True)
class TuneConfig:
    """``run --mode tune``: A2CPID adapts the autopilot's rate PIDs (ATC_RAT_*) in flight, docs/tune_mode.md.

    Rate-loop units: axis unit rad/s (body rate), command unit the autopilot's normalised torque (-1..1),
    so the gains are ATC_RAT_*_P [1/(rad/s)], _I [1/rad], _D [s/rad], the autopilot's own.
    """

    axes_mask: int = setting(
        3,
        unit="bitmask",
        doc="axes tuned: 1 roll, 2 pitch, 4 yaw (the others are watched, never written)",
        min=1,
        max=7,
    )
    rate_hz: float = setting(
        100.0,
        unit="Hz",
        doc="ATTITUDE and PID_TUNING stream rate asked of the vehicle (one learner step each)",
        min=10.0,
        max=400.0,
    )
    write_rate_hz: float = setting(
        5.0,
        unit="Hz",
        doc="at most this many gain-write rounds (PARAM_SET, each echo-confirmed) per second",
        min=0.1,
        max=20.0,
    )
    max_step_pct: float = setting(
        5.0,
        unit="%",
        doc="largest change of one gain per write, in percent of its original value",
        min=0.0,
        max=50.0,
        min_exclusive=True,
    )
    deadband_pct: float = setting(
        0.5,
        unit="%",
        doc="a gain is written only when its target differs from the vehicle's by more than this",
        min=0.0,
        max=10.0,
    )
    domain_pct: float = setting(
        60.0,
        unit="%",
        doc="K_dom and the written gains' band around the originals, in percent of each original",
        min=0.0,
        max=90.0,
        min_exclusive=True,
    )
    max_decrease_pct: float = setting(
        10.0,
        unit="%",
        doc="a written gain never goes more than this below its original (lower gains track worse)",
        min=0.0,
        max=90.0,
    )
    yaw_domain_pct: float = setting(
        10.0,
        unit="%",
        doc="the same band for yaw (its authority is small and its loop slow)",
        min=0.0,
        max=90.0,
        min_exclusive=True,
    )
    learning_rate: float = setting(
        2e-3, unit="1", doc="Adam step size of the rate-loop learner", min=0.0, max=1.0
    )
    state_scale_rad_s: float = setting(
        1.0,
        unit="rad/s",
        doc="network inputs are rates and rate errors divided by this",
        min=0.0,
        min_exclusive=True,
    )
    command_scale: float = setting(
        0.1,
        unit="normalised torque",
        doc="network inputs are rate-loop outputs divided by this",
        min=0.0,
        min_exclusive=True,
    )
    derivative_filter_s: float = setting(
        0.008,
        unit="s",
        doc="low-pass time constant on the rate-error difference (ATC_RAT_*_FLTD 20 Hz)",
        min=0.0,
    )
    integral_limit_rad: float = setting(
        5.0, unit="rad", doc="clamp on the learner's rate-error integral", min=0.0, min_exclusive=True
    )
    sigma_domain_rad_s: float = setting(
        0.05,
        unit="rad/s",
        doc="identifier spread bound of the rate-loop learner",
        min=0.0,
        min_exclusive=True,
    )
    max_error_slew_rad_s2: float = setting(
        40.0,
        unit="rad/s^2",
        doc="oscillation: low-passed |d(rate error)/dt| above this on any axis aborts",
        min=0.0,
        min_exclusive=True,
    )
    slew_filter_s: float = setting(
        0.3, unit="s", doc="time constant of the low-pass on |d(rate error)/dt|", min=0.01, max=10.0
    )
    max_attitude_error_rad: float = setting(
        0.35,
        unit="rad",
        doc="roll or pitch away from ATTITUDE_TARGET by more than this aborts",
        min=0.0,
        min_exclusive=True,
    )
    restore_timeout_s: float = setting(
        30.0,
        unit="s",
        doc="how long restoring the original gains keeps retrying (link loss) before giving up",
        min=1.0,
    )
    guard_window_s: float = setting(
        3.0,
        unit="s",
        doc="performance guard window: per axis the rate-error energy per unit of desired-rate energy is "
        "compared with the originals' every this long; 0 = no guard",
        min=0.0,
        max=60.0,
    )
    guard_min_rate_rad_s: float = setting(
        0.1,
        unit="rad/s",
        doc="a guard window whose RMS desired rate is below this is too quiet to compare and is skipped",
        min=0.0,
        min_exclusive=True,
    )
    guard_margin_pct: float = setting(
        0.0,
        unit="%",
        doc="a window this much worse than the originals' baseline halves the axis' trust in the learner",
        min=0.0,
        max=50.0,
    )
    abort_rc_channel: int = setting(
        0,
        unit="1",
        doc="RC channel (RC_CHANNELS) of the pilot's abort switch: above abort_rc_pwm_us restores; 0 = off",
        min=0,
        max=16,
    )
    abort_rc_pwm_us: float = setting(
        1800.0,
        unit="us",
        doc="the abort switch is on when its channel reads above this (ArduPilot's switch high)",
        min=900.0,
        max=2200.0,
    )
    backup_dir: str = setting(
        ".", unit="1", doc="directory of the backup of the original gains and of the tuned-gains file"
    )


@dataclass(frozen=True)
class Config:
    """The whole configuration of a2cpid_mav."""

    control: ControlConfig = section(ControlConfig, doc="control loop")
    learner: LearnerConfig = section(LearnerConfig, doc="A2CPID networks and optimiser")
    axes: AxesConfig = section(
        AxesConfig, doc="per-axis PID and learner settings (torque mode; z in both modes)"
    )
    rate_axes: RateAxesConfig = section(RateAxesConfig, doc="roll, pitch and yaw settings in rates mode")
    reference: ReferenceConfig = section(ReferenceConfig, doc="the reference trajectory")
    outer_loop: OuterLoopConfig = section(OuterLoopConfig, doc="position outer loop")
    vehicle: VehicleConfig = section(VehicleConfig, doc="airframe facts for the command mapping")
    link: LinkConfig = section(LinkConfig, doc="MAVLink link")
    flight: FlightConfig = section(FlightConfig, doc="taking and giving back control")
    safety: SafetyConfig = section(SafetyConfig, doc="safety limits")
    persistence: PersistenceConfig = section(PersistenceConfig, doc="learner state saving")
    logging: LoggingConfig = section(LoggingConfig, doc="logs and status line")
    tune: TuneConfig = section(TuneConfig, doc="tune mode: in-flight tuning of the autopilot's rate PIDs")

    def cross_field_problems(self) -> list[str]:
        """What is wrong with keys that are each within their range but not together."""
        problems = []
        timeout_s = self.link.telemetry_timeout_s
        for key, rate_hz in (("control.rate_hz", self.control.rate_hz), ("tune.rate_hz", self.tune.rate_hz)):
            if timeout_s < 2.0 / rate_hz:
                problems.append(
                    f"link.telemetry_timeout_s: {timeout_s:g} s is less than two periods of {key} "
                    f"{rate_hz:g} Hz ({2.0 / rate_hz:g} s): the link would be lost between two samples"
                )
        return problems

    def for_mode(self) -> Config:
        """This config with ``axes`` set to the axes flown in ``control.mode`` (rates mode: ``rate_axes``)."""
        if self.control.mode == "torque":
            return self
        r = self.rate_axes
        return dataclasses.replace(
            self, axes=AxesConfig(roll=r.roll, pitch=r.pitch, yaw=r.yaw, z=self.axes.z)
        )
