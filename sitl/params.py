"""The vehicle's parameter table (ArduPilot-style names), validation and persistence.

Every parameter has a default, a closed range, a MAVLink type and a unit. Values are floats in memory; integer
parameters are whole numbers and go on the wire as the float of the integer (PARAM_ENCODE_C_CAST, as
ArduPilot). Read-only parameters (the SIM_ACT_* full scales) are set by the vehicle itself; sets are refused.
"""

from __future__ import annotations

import errno
import math
import os
import stat
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

from .errors import ParamFileError

__all__ = ["INT32", "PARAM_SPECS", "REAL32", "ParamSpec", "ParamStore", "SetResult"]

REAL32 = 9  # MAV_PARAM_TYPE_REAL32
INT32 = 6  # MAV_PARAM_TYPE_INT32


@dataclass(frozen=True)
class ParamSpec:
    name: str
    default: float
    lo: float
    hi: float
    ptype: int = REAL32
    unit: str = ""
    doc: str = ""
    read_only: bool = False


def _rate(axis: str, p: float, i: float, d: float, fltd: float) -> list[ParamSpec]:
    n = f"ATC_RAT_{axis}_"
    return [
        ParamSpec(n + "P", p, 0.0, 2.0, unit="1/(rad/s)", doc=f"{axis} rate P: normalised torque per rad/s"),
        ParamSpec(n + "I", i, 0.0, 2.0, unit="1/rad", doc=f"{axis} rate I: normalised torque per rad"),
        ParamSpec(n + "D", d, 0.0, 0.2, unit="s/rad", doc=f"{axis} rate D: normalised torque per rad/s^2"),
        ParamSpec(n + "IMAX", 0.5, 0.0, 1.0, unit="1", doc=f"{axis} rate integrator limit (normalised)"),
        ParamSpec(n + "FLTD", fltd, 0.0, 200.0, unit="Hz", doc=f"{axis} D-term low-pass cut-off, 0 = none"),
    ]


PARAM_SPECS: tuple[ParamSpec, ...] = (
    ParamSpec("ATC_ANG_RLL_P", 4.5, 0.5, 40.0, unit="1/s", doc="roll angle P: desired rate per rad of error"),
    ParamSpec("ATC_ANG_PIT_P", 4.5, 0.5, 40.0, unit="1/s", doc="pitch angle P"),
    ParamSpec("ATC_ANG_YAW_P", 4.5, 0.5, 40.0, unit="1/s", doc="yaw angle P"),
    *_rate("RLL", 0.135, 0.135, 0.0036, 20.0),
    *_rate("PIT", 0.135, 0.135, 0.0036, 20.0),
    *_rate("YAW", 0.18, 0.018, 0.0, 0.0),
    ParamSpec("ATC_RATE_MAX", 360.0, 10.0, 1080.0, unit="deg/s", doc="limit of the angle loop's rate demand"),
    ParamSpec("PSC_POSZ_P", 1.0, 0.0, 5.0, unit="1/s", doc="altitude error (m) -> climb rate (m/s)"),
    ParamSpec(
        "PSC_VELZ_P", 5.0, 0.0, 20.0, unit="1/s", doc="climb-rate error (m/s) -> vertical accel (m/s^2)"
    ),
    ParamSpec(
        "PSC_ACCZ_P", 0.5, 0.0, 5.0, unit="1/(1000 cm/s^2)", doc="accel error -> throttle, x0.001/cm/s^2"
    ),
    ParamSpec("PSC_ACCZ_I", 1.0, 0.0, 10.0, unit="1/(1000 cm/s)", doc="integral of accel error -> throttle"),
    ParamSpec("PSC_ACCZ_IMAX", 800.0, 0.0, 1000.0, unit="1/1000", doc="throttle integrator limit (x0.001)"),
    ParamSpec("MOT_THST_HOVER", 0.5, 0.1, 0.9, unit="1", doc="hover throttle (fraction of full thrust)"),
    ParamSpec("PILOT_SPEED_UP", 250.0, 10.0, 1000.0, unit="cm/s", doc="climb rate at thrust 1 (climb mode)"),
    ParamSpec(
        "PILOT_SPEED_DN", 150.0, 10.0, 1000.0, unit="cm/s", doc="descent rate at thrust 0 (climb mode)"
    ),
    ParamSpec("LAND_SPEED", 50.0, 10.0, 200.0, unit="cm/s", doc="LAND's descent rate below LAND_ALT_LOW"),
    ParamSpec("LAND_ALT_LOW", 1000.0, 100.0, 10000.0, unit="cm", doc="LAND slows to LAND_SPEED below this"),
    ParamSpec("WPNAV_SPEED_DN", 150.0, 10.0, 500.0, unit="cm/s", doc="LAND's descent above LAND_ALT_LOW"),
    ParamSpec("WPNAV_SPEED_UP", 250.0, 10.0, 1000.0, unit="cm/s", doc="GUIDED takeoff climb rate"),
    ParamSpec("WPNAV_ACCEL_Z", 100.0, 10.0, 500.0, unit="cm/s/s", doc="GUIDED takeoff's deceleration"),
    ParamSpec("PSC_POSXY_P", 1.0, 0.5, 2.0, unit="1/s", doc="horizontal position error (m) -> speed (m/s)"),
    ParamSpec("PSC_VELXY_P", 2.0, 1.0, 6.0, unit="1/s", doc="horizontal speed error (m/s) -> accel (m/s^2)"),
    ParamSpec("WPNAV_ACCEL", 250.0, 50.0, 500.0, unit="cm/s/s", doc="horizontal acceleration limit (hold)"),
    ParamSpec("WPNAV_SPEED", 1000.0, 20.0, 2000.0, unit="cm/s", doc="horizontal speed of RTL's return"),
    ParamSpec("RTL_ALT", 1500.0, 30.0, 300000.0, unit="cm", doc="RTL climbs to this altitude first"),
    ParamSpec("RTL_SPEED", 0.0, 0.0, 2000.0, unit="cm/s", doc="RTL's return speed (0: WPNAV_SPEED)"),
    ParamSpec("RTL_LOIT_TIME", 5000.0, 0.0, 60000.0, INT32, "ms", "RTL waits this long above home"),
    ParamSpec(
        "GUID_OPTIONS", 0.0, 0.0, 255.0, INT32, "bitmask", "bit 3 (8): SET_ATTITUDE_TARGET thrust is raw"
    ),
    ParamSpec("GUID_TIMEOUT", 3.0, 0.1, 30.0, unit="s", doc="offboard stream timeout before levelling"),
    ParamSpec("ARMING_CHECK", 1.0, 0.0, 1.0, INT32, "bool", "1: run pre-arm checks, 0: skip them"),
    ParamSpec("SCHED_LOOP_RATE", 400.0, 50.0, 1000.0, INT32, "Hz", "onboard controller rate"),
    ParamSpec("SR_ATT_HZ", 50.0, 0.0, 1000.0, unit="Hz", doc="default rate of ATTITUDE, ATTITUDE_QUATERNION"),
    ParamSpec(
        "SR_POS_HZ", 50.0, 0.0, 1000.0, unit="Hz", doc="default rate of LOCAL_POSITION_NED, GLOBAL_POS"
    ),
    ParamSpec(
        "SR_EXT_HZ", 10.0, 0.0, 1000.0, unit="Hz", doc="default rate of ATTITUDE_TARGET, SERVO_OUTPUT_RAW"
    ),
    ParamSpec("GCS_PID_MASK", 0.0, 0.0, 7.0, INT32, "bitmask", "PID_TUNING axes: 1 roll, 2 pitch, 4 yaw"),
    ParamSpec("SR_STAT_HZ", 1.0, 0.0, 50.0, unit="Hz", doc="default rate of SYS_STATUS, EXTENDED_SYS_STATE"),
    ParamSpec("SR_RC_CHAN_HZ", 4.0, 0.0, 50.0, unit="Hz", doc="default rate of RC_CHANNELS"),
    ParamSpec(
        "RC_OVERRIDE_TIME",
        3.0,
        -1.0,
        120.0,
        unit="s",
        doc="RC override timeout; 0 = no overrides, -1 = never",
    ),
    ParamSpec(
        "SYSID_MYGCS", 255.0, 1.0, 255.0, INT32, "1", "RC_CHANNELS_OVERRIDE is accepted from this system"
    ),
    ParamSpec(
        "SIM_RC_DEF_PWM", 1000.0, 800.0, 2200.0, INT32, "us", "radio value of channels 5-18 (sticks: 1500)"
    ),
    ParamSpec("SIM_RC_RSSI", 254.0, 0.0, 255.0, INT32, "1", "RC_CHANNELS rssi: 0..254, 255 = unknown"),
    ParamSpec(
        "SR_SIM_HZ",
        0.0,
        0.0,
        1000.0,
        unit="Hz",
        doc="default rate of the simulation truth DEBUG_VECT SIM_GUST, NAMED_VALUE_FLOAT SIM_MASS (0 off)",
    ),
    ParamSpec("SIM_GUST_TAU", 0.3, 0.001, 100.0, unit="s", doc="gust Gauss-Markov time constant"),
    ParamSpec("SIM_GUST_RHO", 0.0, 0.0, 1000.0, unit="rad/s^2/sqrt(s)", doc="gust intensity, 0 = off"),
    ParamSpec("SIM_GUST_RP_K", 1.0, 0.0, 100.0, unit="1", doc="gust scale on phi'' and theta''"),
    ParamSpec("SIM_GUST_YAW_K", 1.0, 0.0, 100.0, unit="1", doc="gust scale on psi''"),
    ParamSpec("SIM_GUST_Z_K", 0.0, 0.0, 100.0, unit="(m/s^2)/(rad/s^2)", doc="gust scale on z''"),
    ParamSpec(
        "SIM_GPS_DISABLE",
        0.0,
        0.0,
        1.0,
        INT32,
        "1",
        "1: no GPS fix; armed, GUIDED, LOITER, RTL and BRAKE are refused (in one already: LAND)",
    ),
    ParamSpec("SIM_NOISE_ATT", 0.0, 0.0, 1.0, unit="rad", doc="attitude sensor noise std"),
    ParamSpec("SIM_NOISE_RATE", 0.0, 0.0, 10.0, unit="rad/s", doc="rate sensor noise std"),
    ParamSpec("SIM_NOISE_POS", 0.0, 0.0, 10.0, unit="m", doc="position sensor noise std"),
    ParamSpec("SIM_TLM_LAT", 0.0, 0.0, 100.0, INT32, "periods", "telemetry latency in control periods"),
    ParamSpec(
        "SIM_ACT_THR_N", 0.0, 0.0, 1e9, unit="N", doc="read-only: u1 at actuator thrust 1.0", read_only=True
    ),
    ParamSpec(
        "SIM_ACT_RLL_N", 0.0, 0.0, 1e9, unit="N", doc="read-only: u2 at actuator roll 1.0", read_only=True
    ),
    ParamSpec(
        "SIM_ACT_PIT_N", 0.0, 0.0, 1e9, unit="N", doc="read-only: u3 at actuator pitch 1.0", read_only=True
    ),
    ParamSpec(
        "SIM_ACT_YAW_NM", 0.0, 0.0, 1e9, unit="N m", doc="read-only: u4 at actuator yaw 1.0", read_only=True
    ),
)


@dataclass(frozen=True)
class SetResult:
    """Outcome of a set: accepted or not, the value now held, and a reason when refused."""

    ok: bool
    value: float
    reason: str = ""


class ParamStore:
    """Parameter values by name, in the fixed order of PARAM_SPECS (that order gives the MAVLink index)."""

    def __init__(self, path: Path | None = None) -> None:
        self.specs = PARAM_SPECS
        self._index = {s.name: i for i, s in enumerate(self.specs)}
        self._values = [s.default for s in self.specs]
        self._saved = list(
            self._values
        )  # what `save` writes: loaded or set over MAVLink, not session overrides
        self.path = path
        self.version = 0  # bumped on every change so readers can cache derived values

    def __len__(self) -> int:
        return len(self.specs)

    def __iter__(self) -> Iterator[tuple[int, ParamSpec, float]]:
        for i, s in enumerate(self.specs):
            yield i, s, self._values[i]

    def __getitem__(self, name: str) -> float:
        return self._values[self._index[name]]

    def index_of(self, name: str) -> int | None:
        return self._index.get(name)

    def spec(self, index: int) -> ParamSpec:
        return self.specs[index]

    def set(self, name: str, value: float) -> SetResult:
        """Validate and set (MAVLink path). Refusals keep the old value."""
        i = self._index.get(name)
        if i is None:
            return SetResult(False, math.nan, f"unknown parameter {name}")
        s = self.specs[i]
        old = self._values[i]
        if s.read_only:
            return SetResult(False, old, f"{name} is read-only")
        reason = _check(s, value)
        if reason:
            return SetResult(False, old, reason)
        self._values[i] = self._saved[i] = float(round(value)) if s.ptype == INT32 else float(value)
        self.version += 1
        return SetResult(True, self._values[i])

    def force(self, name: str, value: float) -> None:
        """Set for this session only, without checks (the vehicle's own scales, scenario overrides).

        A forced value is not persisted: the file keeps what was loaded or set over MAVLink.
        """
        self._values[self._index[name]] = float(value)
        self.version += 1

    def load(self) -> None:
        """Read `path` if it exists. Lines are `NAME VALUE`; `#` starts a comment."""
        if self.path is None or not self.path.exists():
            return
        try:
            text = self.path.read_text(encoding="utf-8")
        except (OSError, UnicodeDecodeError) as exc:
            raise ParamFileError(f"{self.path}: cannot read parameter file: {exc}") from exc
        for lineno, raw in enumerate(text.splitlines(), 1):
            line = raw.split("#", 1)[0].strip()
            if not line:
                continue
            parts = line.replace(",", " ").split()
            where = f"{self.path}:{lineno}"
            if len(parts) != 2:
                raise ParamFileError(
                    f"{where}: expected 'NAME VALUE', got {raw!r} (delete the file to reset)"
                )
            name, txt = parts
            i = self._index.get(name)
            if i is None:
                raise ParamFileError(f"{where}: unknown parameter {name!r} (delete the file to reset)")
            try:
                value = float(txt)
            except ValueError:
                raise ParamFileError(f"{where}: {name} value {txt!r} is not a number") from None
            s = self.specs[i]
            if s.read_only:
                continue
            reason = _check(s, value)
            if reason:
                raise ParamFileError(f"{where}: {reason}")
            self._values[i] = self._saved[i] = value
        self.version += 1

    def save(self) -> None:
        """Write all writable params atomically (tmp + rename), so a crash never leaves half a file:
        through a symbolic link to the file it names, keeping that file's permissions. A file whose
        permissions allow no writing (also for root) is not replaced: PermissionError."""
        if self.path is None:
            return
        try:
            target = self.path.resolve()
        except RuntimeError:  # Python 3.11's resolve() on a loop of links: the system's own error
            raise OSError(errno.ELOOP, os.strerror(errno.ELOOP), str(self.path)) from None
        mode = stat.S_IMODE(target.stat().st_mode) if target.exists() else None
        if mode is not None and not mode & 0o222:
            raise PermissionError(errno.EACCES, "the parameter file is read-only", str(target))
        lines = ["# a2cpid-sitl parameters: NAME VALUE"]
        lines += [f"{s.name} {v!r}" for s, v in zip(self.specs, self._saved, strict=True) if not s.read_only]
        tmp = target.with_name(target.name + ".tmp")
        tmp.write_text("\n".join(lines) + "\n", encoding="utf-8")
        if mode is not None:
            os.chmod(tmp, mode)
        os.replace(tmp, target)


def _check(s: ParamSpec, value: float) -> str:
    if not math.isfinite(value):
        return f"{s.name} must be finite"
    if not s.lo <= value <= s.hi:
        return f"{s.name}={value:g} outside [{s.lo:g}, {s.hi:g}] {s.unit}".rstrip()
    if s.ptype == INT32 and value != round(value):
        return f"{s.name} must be a whole number"
    return ""
