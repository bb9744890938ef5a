"""Figures that draw two controllers together draw them on the same seed (the same gusts and masses)."""

from __future__ import annotations

from a2cpid_mav.experiments.figures import _pair


def _run(controller: str, seed: int) -> dict[str, object]:
    return {"scenario": "gusts", "controller": controller, "seed": seed}


def test_the_lowest_seed_both_flew_is_drawn() -> None:
    # a2cpid's seed 1 failed (its SITL was killed): PID's seed 1 must not be drawn against A2CPID's 2.
    results = [_run("pid", 1), _run("a2cpid", 2), _run("pid", 2), _run("a2cpid", 3)]
    a2c, pid = _pair(results, "gusts", "a2cpid", "pid")
    assert a2c is not None and pid is not None and a2c["seed"] == pid["seed"] == 2


def test_no_seed_in_common_draws_the_first_alone() -> None:
    a2c, pid = _pair([_run("pid", 1), _run("a2cpid", 2)], "gusts", "a2cpid", "pid")
    assert a2c is not None and a2c["seed"] == 2 and pid is None
    assert _pair([_run("pid", 1)], "gusts", "a2cpid", "pid") == (None, None)
