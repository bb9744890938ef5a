"""``gains push --tuned FILE`` against the SITL over UDP: review, refusals, echo-confirmed sets, backup."""

from __future__ import annotations

from pathlib import Path

import pytest

from a2cpid_mav.cli import main
from a2cpid_mav.gains.backup import BackupParam, read_backup
from a2cpid_mav.gains.session import TUNE_RESULT
from a2cpid_mav.tune_mode.restore import write_param_file

from .daemon_harness import GroundStation, read_param, sitl_flight

pytestmark = pytest.mark.slow

REAL32 = 9
TUNED = {"ATC_RAT_RLL_P": 0.18, "ATC_RAT_RLL_I": 0.14, "ATC_RAT_PIT_P": 0.2, "ATC_RAT_PIT_D": 0.004}


def _tuned_file(path: Path, values: dict[str, float], *, sysid: int = 1, reason: str = TUNE_RESULT) -> Path:
    params = [BackupParam(n, v, REAL32) for n, v in values.items()]
    return write_param_file(path, params, sysid=sysid, compid=1, url="udpin:x", reason=reason)


def test_push_tuned_reviews_refuses_then_sets_backs_up_and_reverts(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    good = _tuned_file(tmp_path / "tuned-gains-sys1.yaml", TUNED)
    with sitl_flight(tmp_path, "--lockstep") as flight:
        url = flight.sitl.companion_url
        gcs = GroundStation(flight.gcs_port)
        backups = tmp_path / "backups"

        def push(tuned: Path, *extra: str) -> int:
            argv = ["gains", "push", "--connect", url, "--tuned", str(tuned), "--backup-dir", str(backups)]
            return main([*argv, *extra])

        def gains() -> dict[str, float]:
            return {n: read_param(gcs, n) for n in TUNED}

        try:
            gcs.hello()
            originals = gains()
            # Every change is within the profile's maximum step (50 %): PIT_P +48 %. A dry run sends nothing.
            assert push(good, "--dry-run") == 0
            out = capsys.readouterr().out
            assert "ATC_RAT_PIT_P" in out and "+48.1%" in out and "tune result" in out and "dry run" in out
            assert gains() == originals

            # Refusals, nothing changed: a step over --max-change, a value outside the profile's bounds,
            # a file that is not a tune result, another system's file.
            assert push(good, "--yes", "--max-change", "40") == 7
            assert "above the maximum step 40 %" in capsys.readouterr().out
            bad = _tuned_file(tmp_path / "bad.yaml", {**TUNED, "ATC_RAT_PIT_D": 0.5})
            assert push(bad, "--yes") == 7
            assert "outside the profile bounds [0, 0.2]" in capsys.readouterr().out
            backup_kind = _tuned_file(tmp_path / "backup.yaml", TUNED, reason="push")
            assert push(backup_kind, "--yes") == 7
            assert "not a tune-mode result" in capsys.readouterr().err
            other = _tuned_file(tmp_path / "other.yaml", TUNED, sysid=2)
            assert push(other, "--yes") == 7
            assert gains() == originals and list(backups.iterdir()) == []  # made up front, left empty

            assert push(good, "--yes") == 0
            out = capsys.readouterr().out
            assert "4 param(s) set, each confirmed by its echo" in out
            assert gains() == pytest.approx(TUNED)
            (path,) = sorted(backups.glob("gains-backup-sys1-push-*.yaml"))
            saved = read_backup(path)
            assert {p.name: p.value for p in saved.params} == pytest.approx(originals)
            revert = [
                "gains",
                "revert",
                "--connect",
                url,
                "--backup",
                str(path),
                "--backup-dir",
                str(backups),
            ]
            assert main([*revert, "--yes"]) == 0
            assert gains() == originals
        finally:
            gcs.close()
