"""Push steps against an in-memory vehicle: order, backup before the first set, rollback, refusals."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import pytest

from a2cpid_mav.errors import GainsRefusedError, PushFailedError, RollbackFailedError
from a2cpid_mav.gains.backup import Backup, BackupParam, read_backup
from a2cpid_mav.gains.conversion import Gains
from a2cpid_mav.gains.plan import ParamChange, review_table
from a2cpid_mav.gains.profile import load_profile
from a2cpid_mav.gains.report import GainSet
from a2cpid_mav.gains.session import (
    TUNE_RESULT,
    PushOptions,
    VehicleInfo,
    execute,
    plan_push,
    plan_revert,
    plan_tuned,
)
from a2cpid_mav.gains.transaction import apply_changes

from .fakes import FakeLink

ORIGINAL = {
    "ATC_ANG_RLL_P": 4.5, "ATC_ANG_PIT_P": 4.5, "ATC_ANG_YAW_P": 4.5,
    "ATC_RAT_RLL_P": 0.135, "ATC_RAT_PIT_P": 0.135, "ATC_RAT_YAW_P": 0.18,
    "ATC_RAT_RLL_I": 0.135, "ATC_RAT_PIT_I": 0.135, "ATC_RAT_YAW_I": 0.018,
    "SIM_ACT_RLL_N": 3.0, "SIM_ACT_PIT_N": 3.0, "SIM_ACT_YAW_NM": 0.15,
}  # fmt: skip
RATES = GainSet("rates", {"roll": Gains(5.0, 0.0, 0.05), "pitch": Gains(4.0, 0.0, 0.05)}, {}, "test")


def _changes(*names: str) -> list[ParamChange]:
    return [ParamChange(n, 4.5, 5.0, 9, "test") for n in names]


def _vehicle(armed: list[bool] | None = None) -> VehicleInfo:
    state = armed if armed is not None else [False]
    return VehicleInfo(1, 1, 3, "mem:", lambda: state[0])


def _run(
    link: FakeLink,
    tmp_path: Path,
    gain_set: GainSet = RATES,
    vehicle: VehicleInfo | None = None,
    **kw: object,
) -> int:
    options = PushOptions(backup_path=lambda reason: tmp_path / f"{reason}.yaml", **kw)  # type: ignore[arg-type]
    vehicle = vehicle if vehicle is not None else _vehicle()
    plan = plan_push(link, vehicle, gain_set, load_profile("ardupilot"), options, lambda _: None)
    return execute(
        link,
        vehicle,
        plan,
        options,
        reason="push",
        profile_name="ardupilot",
        confirm=lambda _: True,
        out=print,
    )


def test_push_sets_and_backs_up_first(tmp_path: Path) -> None:
    link = FakeLink(dict(ORIGINAL))
    link.on_set = lambda name, value: None if (tmp_path / "push.yaml").exists() else pytest.fail("no backup")
    assert _run(link, tmp_path, yes=True) == 0
    assert link.values["ATC_ANG_RLL_P"] == 5.0 and link.values["ATC_ANG_PIT_P"] == 4.0
    backup = read_backup(tmp_path / "push.yaml")
    assert {p.name: p.value for p in backup.params} == {"ATC_ANG_RLL_P": 4.5, "ATC_ANG_PIT_P": 4.5}


def test_torque_push_reads_the_full_scale_from_the_vehicle(tmp_path: Path) -> None:
    link = FakeLink(dict(ORIGINAL))
    gains = GainSet("torque", {"roll": Gains(0.27, 0.06, 0.06)}, {"roll": 99.0}, "test")
    assert _run(link, tmp_path, gains, yes=True, max_change_pct=100.0) == 0
    assert link.values["ATC_RAT_RLL_P"] == pytest.approx(0.02)  # 0.06 / 3.0, not / 99
    assert link.values["ATC_ANG_RLL_P"] == pytest.approx(4.5)
    assert link.values["ATC_RAT_RLL_I"] == pytest.approx(0.06 / (4.5 * 3.0))


def test_the_review_of_a_push_tells_the_learned_part_from_the_static_gains(tmp_path: Path) -> None:
    # Learned increments of +0.0003, +0.0001 on static Kp 0.5, Kd 0.2: the vehicle's 4.5, 0.135, 0.135 are
    # far from what the static gains alone give (2.5, 0.2 / 3, 0): the changes are mostly not learned.
    static = {"roll": Gains(0.5, 0.0, 0.2)}
    gains = GainSet("torque", {"roll": Gains(0.5003, 0.0, 0.2001)}, {}, "test", static)
    options = PushOptions(max_change_pct=1000.0)
    plan = plan_push(FakeLink(dict(ORIGINAL)), _vehicle(), gains, load_profile("ardupilot"), options, print)
    by_name = {c.param: c for c in plan.changes}
    assert by_name["ATC_ANG_RLL_P"].static == pytest.approx(2.5)
    assert by_name["ATC_RAT_RLL_P"].static == pytest.approx(0.2 / 3.0)
    assert by_name["ATC_ANG_RLL_P"].learned_pct == pytest.approx(
        100 * (0.5003 / 0.2001 - 2.5) / 4.5, abs=1e-4
    )
    assert all(c.mostly_static for c in plan.to_apply) and len(plan.to_apply) == 3
    assert "note: 3 of 3 changes come mostly from the static gains" in review_table(plan)


def test_dry_run_and_refusals_send_nothing(tmp_path: Path) -> None:
    link = FakeLink(dict(ORIGINAL))
    assert _run(link, tmp_path, dry_run=True) == 0
    big = GainSet("rates", {"roll": Gains(9.0, 0.0, 0.0)}, {}, "test")
    with pytest.raises(GainsRefusedError, match="maximum step"):
        _run(link, tmp_path, big, yes=True)
    nan = GainSet("rates", {"roll": Gains(float("nan"), 0.0, 0.0)}, {}, "test")
    with pytest.raises(GainsRefusedError, match="non-finite"):
        _run(link, tmp_path, nan, yes=True)
    assert link.sets == [] and link.values == ORIGINAL and not (tmp_path / "push.yaml").exists()


def test_no_confirmation_refuses(tmp_path: Path) -> None:
    link = FakeLink(dict(ORIGINAL))
    options = PushOptions(backup_path=lambda reason: tmp_path / "b.yaml")
    plan = plan_push(link, _vehicle(), RATES, load_profile("ardupilot"), options, print)
    with pytest.raises(GainsRefusedError, match="not confirmed"):
        execute(
            link,
            _vehicle(),
            plan,
            options,
            reason="push",
            profile_name="x",
            confirm=lambda _: False,
            out=print,
        )
    assert link.sets == []


def test_failure_restores_everything_touched_including_the_unconfirmed_one() -> None:
    link = FakeLink({"A": 4.5, "B": 4.5, "C": 4.5}, fail_sets={"B"})
    with pytest.raises(PushFailedError) as err:
        apply_changes(link, _changes("A", "B", "C"))
    assert link.values == {"A": 4.5, "B": 4.5, "C": 4.5}
    assert "C" not in [name for name, _ in link.sets]
    assert "restored and verified: B, A" in str(err.value)


def test_refusal_by_the_vehicle_rolls_back() -> None:
    link = FakeLink({"A": 4.5, "B": 4.5}, refuse={"B"})
    with pytest.raises(PushFailedError, match="refused"):
        apply_changes(link, _changes("A", "B"))
    assert link.values == {"A": 4.5, "B": 4.5}


def test_rollback_that_cannot_be_confirmed_is_reported() -> None:
    link = FakeLink({"A": 4.5, "B": 4.5}, dead_after=1)
    with pytest.raises(RollbackFailedError, match="NOT confirmed restored"):
        apply_changes(link, _changes("A", "B"), backup_path="b.yaml")


def test_arming_during_the_push_aborts_and_restores() -> None:
    link = FakeLink({"A": 4.5, "B": 4.5})
    armed = [False]
    link.on_set = lambda name, value: armed.__setitem__(0, True)
    with pytest.raises(PushFailedError, match="armed"):
        apply_changes(link, _changes("A", "B"), guard=lambda: "armed" if armed[0] else None)
    assert link.values == {"A": 4.5, "B": 4.5}


def test_confirmation_needs_a_terminal(monkeypatch: pytest.MonkeyPatch) -> None:
    import io

    from a2cpid_mav.gains import cli

    monkeypatch.setattr("sys.stdin", io.StringIO("y\n"))  # not a tty: refuse even if 'y' is piped
    assert cli._confirm("apply? ") is False

    class Tty(io.StringIO):
        def isatty(self) -> bool:
            return True

    monkeypatch.setattr("sys.stdin", Tty("y\n"))
    assert cli._confirm("apply? ") is True
    monkeypatch.setattr("sys.stdin", Tty("\n"))
    assert cli._confirm("apply? ") is False


def test_arming_between_sets_aborts_the_push_and_restores_the_first(tmp_path: Path) -> None:
    link = FakeLink(dict(ORIGINAL))
    armed = [False]
    link.on_set = lambda name, value: armed.__setitem__(0, True)  # armed from the first set on
    with pytest.raises(PushFailedError, match="armed meanwhile") as err:
        _run(link, tmp_path, vehicle=_vehicle(armed), yes=True)
    assert err.value.exit_code == 8
    first = link.sets[0][0]
    assert [name for name, _ in link.sets] == [first, first]  # the second param is never set
    assert link.sets[1] == (first, 4.5) and link.values == ORIGINAL


def test_after_the_prompt_only_a_heartbeat_received_since_counts(tmp_path: Path) -> None:
    link = FakeLink(dict(ORIGINAL))
    # The newest heartbeat read is from before the prompt (disarmed); one received since says armed.
    vehicle = VehicleInfo(1, 1, 3, "mem:", armed=lambda: False, armed_now=lambda: True)
    with pytest.raises(GainsRefusedError, match="armed while the confirmation was awaited"):
        _run(link, tmp_path, vehicle=vehicle, yes=False)
    assert link.sets == [] and not (tmp_path / "push.yaml").exists()


def test_a_restore_is_verified_by_a_fresh_read_not_by_its_echo() -> None:
    # A is stuck at the new value: its restore is echoed as applied, a read still gives 5.0.
    link = FakeLink({"A": 5.0, "B": 4.5}, fail_sets={"B"}, stuck={"A"})
    with pytest.raises(RollbackFailedError, match=r"NOT confirmed restored: A: read back 5\.0") as err:
        apply_changes(link, _changes("A", "B"), backup_path="b.yaml")
    assert "restored and verified: B;" in str(err.value) and ("A", 4.5) in link.sets


class ProcessKilled(BaseException):
    """Stands for a SIGKILL: nothing of the push runs after it (no rollback, no rewrite)."""


def _file(values: dict[str, float], param_type: int = 9, reason: str = "push") -> Backup:
    params = tuple(BackupParam(n, v, param_type) for n, v in values.items())
    return Backup(params, 1, 1, 3, "x", "ardupilot", reason, "2025-01-01T00:00:00Z")


def test_a_push_s_backup_is_unfinished_until_the_vehicle_holds_one_whole_set_of_values(
    tmp_path: Path,
) -> None:
    def killed_at_pitch(name: str, _value: float) -> None:
        if name == "ATC_ANG_PIT_P":
            raise ProcessKilled

    link = FakeLink(dict(ORIGINAL))
    link.on_set = killed_at_pitch
    with pytest.raises(ProcessKilled):
        _run(link, tmp_path, yes=True)
    assert read_backup(tmp_path / "push.yaml").finished is False  # what a killed push leaves behind
    (tmp_path / "push.yaml").unlink()

    assert _run(FakeLink(dict(ORIGINAL)), tmp_path, yes=True) == 0
    assert read_backup(tmp_path / "push.yaml").finished is True
    (tmp_path / "push.yaml").unlink()

    with pytest.raises(PushFailedError):  # rolled back, verified: the vehicle has the originals
        _run(FakeLink(dict(ORIGINAL), refuse={"ATC_ANG_PIT_P"}), tmp_path, yes=True)
    assert read_backup(tmp_path / "push.yaml").finished is True
    (tmp_path / "push.yaml").unlink()

    with pytest.raises(RollbackFailedError):  # not confirmed: the vehicle may hold some new values
        _run(FakeLink(dict(ORIGINAL), dead_after=1), tmp_path, yes=True)
    assert read_backup(tmp_path / "push.yaml").finished is False


@pytest.mark.parametrize("reason", ["revert", "tuned"])
def test_revert_and_tuned_send_and_back_up_the_vehicle_s_type_and_tell_a_different_one(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], reason: str
) -> None:
    options = PushOptions(yes=True, backup_path=lambda reason: tmp_path / f"{reason}.yaml")
    link = FakeLink(dict(ORIGINAL))  # reports every param as type 9 (MAV_PARAM_TYPE_REAL32)
    if reason == "revert":
        plan = plan_revert(link, _vehicle(), _file({"ATC_ANG_RLL_P": 4.0}, 6), options)
    else:
        tuned = _file({"ATC_RAT_RLL_P": 0.15}, 6, TUNE_RESULT)
        plan = plan_tuned(link, _vehicle(), tuned, load_profile("ardupilot"), options)
    execute(
        link,
        _vehicle(),
        plan,
        options,
        reason=reason,
        profile_name="ardupilot",
        confirm=lambda _: True,
        out=print,
    )
    assert link.set_types == [9]
    assert [p.type for p in read_backup(tmp_path / f"{reason}.yaml").params] == [9]
    assert "says type 6, the vehicle reports 9: sent and backed up as type 9" in capsys.readouterr().out


def test_an_unconfirmed_restore_names_the_revert_command_with_the_vehicle_s_url(tmp_path: Path) -> None:
    vehicle = dataclasses.replace(_vehicle(), url="udpin:127.0.0.1:14540")
    with pytest.raises(RollbackFailedError) as err:
        _run(FakeLink(dict(ORIGINAL), dead_after=1), tmp_path, vehicle=vehicle, yes=True)
    expected = f"a2cpid-mav gains revert --connect udpin:127.0.0.1:14540 --backup {tmp_path / 'push.yaml'}"
    assert expected in str(err.value)


def test_gains_that_map_to_no_param_of_the_profile_say_so(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    only_z = GainSet("rates", {"z": Gains(1.0, 0.1, 0.5)}, {}, "only-z.yaml")
    assert _run(FakeLink(dict(ORIGINAL)), tmp_path, only_z, yes=True) == 0
    out = capsys.readouterr().out
    assert "nothing in the gains given maps to a parameter of profile 'ardupilot'" in out
    assert "already has these values" not in out
