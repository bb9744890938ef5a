"""A flight of the SITL by MAVSDK (the C++ library through its Python binding), run as a subprocess by
``test_mavsdk.py``: ``python mavsdk_flight.py PORT``, MAVSDK listening on udp PORT, where the SITL sends.

Each step prints one line ``RESULT {json}`` on stdout (MAVSDK's own log lines go there too); a step that
MAVSDK refuses prints its error instead of ending the flight, so the test sees every answer.
"""

from __future__ import annotations

import json
import sys
import time
from collections.abc import Callable
from typing import Any

from mavsdk import ComponentType, Configuration, Mavsdk
from mavsdk.plugins.action import Action
from mavsdk.plugins.info import Info
from mavsdk.plugins.offboard import Attitude, Offboard
from mavsdk.plugins.param import Param
from mavsdk.plugins.telemetry import Telemetry


def report(step: str, **values: Any) -> None:
    print("RESULT " + json.dumps({"step": step, **values}), flush=True)


def attempt(step: str, call: Callable[[], object]) -> None:
    """``call()``, reported as ok or with MAVSDK's refusal (its result name, e.g. FAILED)."""
    try:
        call()
    except Exception as err:  # MAVSDK raises one error class per plugin
        report(step, ok=False, error=str(err).split(";")[0])  # "FAILED; origin: stop(); ..."
    else:
        report(step, ok=True)


def until(condition: Callable[[], bool], timeout_s: float) -> bool:
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        if condition():
            return True
        time.sleep(0.05)
    return False


def fly_attitude(offboard: Offboard, setpoint: Attitude, seconds: float) -> None:
    """Send ``setpoint`` at 20 Hz (MAVSDK resends it too; an explicit stream is what a client does)."""
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        offboard.set_attitude(setpoint)
        time.sleep(0.05)


def _health_ok(telemetry: Telemetry) -> bool:
    health = telemetry.health()
    return bool(health.is_global_position_ok and health.is_home_position_ok and health.is_armable)


def _speed(telemetry: Telemetry) -> float:
    """Horizontal speed [m/s]."""
    v = telemetry.position_velocity_ned().velocity
    return float((v.north_m_s**2 + v.east_m_s**2) ** 0.5)


def main(port: int) -> None:
    with Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION)) as mavsdk:
        mavsdk.add_any_connection(f"udpin://127.0.0.1:{port}")
        system = mavsdk.first_autopilot(10.0)
        report("discovered", ok=system is not None)
        if system is None:
            return
        telemetry, action, offboard = Telemetry(system), Action(system), Offboard(system)
        param, info = Param(system), Info(system)

        version = info.get_version()
        report("version", major=version.flight_sw_major, minor=version.flight_sw_minor)
        report("attitude", roll_deg=telemetry.attitude_euler().roll_deg)

        report(
            "param",
            rate_p=param.get_param_float("ATC_RAT_RLL_P"),
            guid_options=param.get_param_int("GUID_OPTIONS"),
        )
        param.set_param_float("ATC_ANG_RLL_P", 4.0)
        report("param_set", angle_p=param.get_param_float("ATC_ANG_RLL_P"))
        every = param.get_all_params()
        report("all_params", floats=len(every.float_params), ints=len(every.int_params))

        healthy = until(lambda: _health_ok(telemetry), 5.0)  # what MAVSDK's examples wait for
        report("health", ok=healthy, armable=telemetry.health().is_armable)
        gps = telemetry.gps_info()
        report("gps", fix=int(gps.fix_type), satellites=gps.num_satellites)
        attempt("takeoff_disarmed", action.takeoff)
        attempt("arm", action.arm)
        report("armed", armed=until(telemetry.armed, 3.0))

        action.set_takeoff_altitude(3.0)
        attempt("takeoff", action.takeoff)  # MAVSDK switches to GUIDED first, as ArduPilot wants
        report(
            "climbed",
            above_2_5_m=until(lambda: -telemetry.position_velocity_ned().position.down_m > 2.5, 8.0),
        )
        report("in_air", in_air=telemetry.in_air())
        attempt("hold", action.hold)  # BRAKE

        offboard.set_attitude(Attitude(10.0, 0.0, 0.0, 0.5))  # a setpoint before the start, as required
        attempt("offboard_start", offboard.start)
        fly_attitude(offboard, Attitude(10.0, 0.0, 0.0, 0.5), 1.5)
        report("rolled", roll_deg=telemetry.attitude_euler().roll_deg, speed_m_s=_speed(telemetry))
        attempt("offboard_stop", offboard.stop)  # BRAKE: the vehicle stops and holds
        report("braked", stopped=until(lambda: _speed(telemetry) < 0.2, 8.0))

        attempt("land", action.land)
        report("landed_and_disarmed", disarmed=until(lambda: not telemetry.armed(), 15.0))


if __name__ == "__main__":
    main(int(sys.argv[1]))
