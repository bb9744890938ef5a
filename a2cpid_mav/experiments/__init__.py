"""Closed-loop experiments: scenarios, runner (lock-step SITL + daemon over MAVLink), metrics, reports."""
