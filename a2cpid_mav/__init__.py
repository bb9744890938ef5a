"""a2cpid_mav: a MAVLink companion-computer autopilot tuner built on the A2CPID self-tuning PID."""

__version__ = "0.1.0"
