"""What each experiment controller flies: static gains, dynamic domains and whether anything is learned."""

from __future__ import annotations

import pytest

from a2cpid_mav.config import Config
from a2cpid_mav.config.schema import load_yaml_mapping
from a2cpid_mav.experiments.runner import TUNED_PID_FILE, controller_config

TUNED = load_yaml_mapping(TUNED_PID_FILE)["axes"]


def test_pid_keeps_the_static_gains_and_learns_nothing() -> None:
    config = controller_config(Config(), "pid", seed=3)
    assert not config.learner.dynamic_gains and config.learner.seed == 3
    assert config.axes.roll.static == Config().axes.roll.static


@pytest.mark.parametrize("controller", ["tuned-pid", "tuned-a2cpid"])
def test_tuned_controllers_fly_the_tuned_static_gains(controller: str) -> None:
    config = controller_config(Config(), controller, seed=1)  # type: ignore[arg-type]
    assert config.learner.dynamic_gains is (controller == "tuned-a2cpid")
    for axis in ("roll", "pitch", "yaw"):
        static = getattr(config.axes, axis).static
        assert (static.kp, static.ki, static.kd) == pytest.approx(
            (TUNED[axis]["static"]["kp"], TUNED[axis]["static"]["ki"], TUNED[axis]["static"]["kd"])
        )
    assert config.axes.z == Config().axes.z


def test_tuned_a2cpid_scales_each_domain_with_its_gain() -> None:
    default = Config().axes
    config = controller_config(Config(), "tuned-a2cpid", seed=1)
    for axis in ("roll", "pitch", "yaw"):
        base, tuned = getattr(default, axis), getattr(config.axes, axis)
        # The reference design's K_dom = 0.5 K_s on P and D stays 0.5 K_s on the tuned gains.
        for gain in ("kp", "kd"):
            ratio = getattr(base.dynamic_domain, gain) / getattr(base.static, gain)
            assert getattr(tuned.dynamic_domain, gain) == pytest.approx(ratio * getattr(tuned.static, gain))
        assert tuned.dynamic_domain.kp == pytest.approx(0.5 * tuned.static.kp)
        # Around a static I gain of 0 the domain is kept (the reference design's 0.1).
        assert tuned.dynamic_domain.ki == base.dynamic_domain.ki == 0.1
