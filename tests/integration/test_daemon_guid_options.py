"""GUID_OPTIONS, whose bit 3 (raw thrust) the daemon sets in rates mode, is back to the vehicle's own
value once the daemon has stopped: read by a ground station on the SITL over real UDP, and in the
parameter file the SITL keeps (its eeprom)."""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import pytest

from a2cpid_mav.daemon import RunOptions

from .daemon_harness import Flight, GroundStation, flight_config, read_param, set_param, sitl_flight

pytestmark = pytest.mark.slow

ORIGINAL = 1.0  # another bit already set: the exact value comes back, not merely bit 3 cleared


def _saved_value(params_file: Path, name: str) -> float:
    for line in params_file.read_text(encoding="utf-8").splitlines():
        parts = line.split()
        if len(parts) == 2 and parts[0] == name:
            return float(parts[1])
    raise AssertionError(f"{name} not in {params_file}")


@contextmanager
def _vehicle_with_a_ground_station(tmp_path: Path) -> Iterator[tuple[Flight, GroundStation, Path]]:
    """The SITL with GUID_OPTIONS at ORIGINAL in its parameter file, a ground station on its second
    output: (flight, ground station, parameter file)."""
    params_file = tmp_path / "eeprom.params"
    params_file.write_text(f"GUID_OPTIONS {ORIGINAL}\n", encoding="utf-8")
    with sitl_flight(tmp_path) as flight:
        gcs = GroundStation(flight.gcs_port)
        try:
            gcs.hello()
            yield flight, gcs, params_file
        finally:
            gcs.close()


def _fly_100_steps(flight: Flight) -> None:
    flight.start(flight_config("rates"), RunOptions())
    flight.wait_for_steps(100)


def test_guid_options_is_restored_after_the_daemon_stops(tmp_path: Path) -> None:
    with _vehicle_with_a_ground_station(tmp_path) as (flight, gcs, params_file):
        assert read_param(gcs, "GUID_OPTIONS") == ORIGINAL
        _fly_100_steps(flight)
        assert read_param(gcs, "GUID_OPTIONS") == ORIGINAL + 8, "raw thrust while it flies"
        summary = flight.stop()
        texts = [e.text for e in summary.events]
        assert not any("not restored" in text or "not reset" in text for text in texts), texts
        assert read_param(gcs, "GUID_OPTIONS") == ORIGINAL
    assert _saved_value(params_file, "GUID_OPTIONS") == ORIGINAL


def test_a_ground_stations_change_of_guid_options_in_flight_stays_after_the_stop(tmp_path: Path) -> None:
    # Only the raw-thrust bit the daemon set is cleared on the way out: bit 1 (set by the ground station
    # while it flew) stays, where writing back the value read at start-up would have lost it.
    with _vehicle_with_a_ground_station(tmp_path) as (flight, gcs, params_file):
        _fly_100_steps(flight)
        set_param(gcs, "GUID_OPTIONS", ORIGINAL + 8 + 2)
        flight.stop()
        assert read_param(gcs, "GUID_OPTIONS") == ORIGINAL + 2
    assert _saved_value(params_file, "GUID_OPTIONS") == ORIGINAL + 2
