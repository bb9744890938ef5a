"""Bundled SITL quadrotor: the paper plant and an ArduPilot-like flight controller over MAVLink."""

__all__: list[str] = []
