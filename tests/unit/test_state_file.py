"""Learner state on disk: round trip, resume, corrupt / truncated / incompatible files, atomic writes."""

from __future__ import annotations

import dataclasses
import multiprocessing
import os
import signal
import time
from pathlib import Path

import numpy as np
import pytest

from a2cpid_mav import state_file
from a2cpid_mav.config import Config
from a2cpid_mav.control.controller import A2CPIDController
from a2cpid_mav.errors import StateFileError
from a2cpid_mav.state_file import capture, load_state, restore, save_state

REF = np.array([0.1, -0.05, 0.1, 1.0])


def _run(controller: A2CPIDController, steps: int) -> list[np.ndarray]:
    trace = []
    y = np.zeros(4)
    for k in range(steps):
        step = controller.step(REF, y, 0.01, np.zeros(4))
        y = 0.9 * y + 0.02 * step.command + 0.001 * k % 3
        trace.append(step.dynamic_gains.copy())
    return trace


def _amsgrad() -> Config:
    config = Config()
    return dataclasses.replace(config, learner=dataclasses.replace(config.learner, adam_amsgrad=True))


@pytest.mark.parametrize("amsgrad", [False, True])
def test_round_trip_resumes_bit_identically(tmp_path: Path, amsgrad: bool) -> None:
    path = tmp_path / "learner.a2s"
    config = _amsgrad() if amsgrad else Config()
    first = A2CPIDController(config)
    _run(first, 30)
    save_state(path, capture(first))
    resumed = A2CPIDController(config)
    restore(resumed, load_state(path))
    assert resumed.steps == 30
    assert np.any(first.learner.adam_v_max) == amsgrad
    for name in ("params", "adam_m", "adam_v", "adam_v_max", "adam_steps"):
        np.testing.assert_array_equal(getattr(resumed.learner, name), getattr(first.learner, name))
    # The loop history (integrals, previous commands) is not learned state: a resumed flight starts a
    # fresh loop. From a fresh loop on both, the learned gain traces are bit-identical.
    first.reset_loop()
    trace_first, trace_resumed = _run(first, 30), _run(resumed, 30)
    assert np.array(trace_first).tobytes() == np.array(trace_resumed).tobytes()
    assert resumed.steps == 60


def _saved(tmp_path: Path) -> Path:
    controller = A2CPIDController(Config())
    _run(controller, 10)
    path = tmp_path / "learner.a2s"
    save_state(path, capture(controller))
    return path


@pytest.mark.parametrize("cut", [0, 5, 13, 20, 200, -1])
def test_truncated_file_is_refused(tmp_path: Path, cut: int) -> None:
    path = _saved(tmp_path)
    data = path.read_bytes()
    path.write_bytes(data[:cut] if cut >= 0 else data[:-1])
    with pytest.raises(StateFileError, match=str(path)):
        load_state(path)


@pytest.mark.parametrize("where", [0.3, 0.6, 0.95])
def test_flipped_byte_is_refused(tmp_path: Path, where: float) -> None:
    path = _saved(tmp_path)
    data = bytearray(path.read_bytes())
    data[int(len(data) * where)] ^= 0x40
    path.write_bytes(bytes(data))
    with pytest.raises(StateFileError):
        load_state(path)


def test_not_a_state_file_and_missing_file(tmp_path: Path) -> None:
    other = tmp_path / "notes.txt"
    other.write_text("hello")
    with pytest.raises(StateFileError, match="bad magic"):
        load_state(other)
    with pytest.raises(StateFileError, match="cannot read"):
        load_state(tmp_path / "absent.a2s")


def test_incompatible_config_is_refused_and_changes_nothing(tmp_path: Path) -> None:
    path = _saved(tmp_path)
    base = Config()
    wider = dataclasses.replace(base, learner=dataclasses.replace(base.learner, tuner_hidden=8))
    controller = A2CPIDController(wider)
    before = controller.learner.params.copy()
    with pytest.raises(StateFileError, match="incompatible config"):
        restore(controller, load_state(path), source=str(path))
    np.testing.assert_array_equal(controller.learner.params, before)
    # A learning-rate change is compatible: weights keep their meaning.
    faster = dataclasses.replace(
        base, axes=dataclasses.replace(base.axes, z=dataclasses.replace(base.axes.z, learning_rate=0.05))
    )
    restore(A2CPIDController(faster), load_state(path))


def _writer(path: str, go: multiprocessing.synchronize.Event) -> None:  # type: ignore[name-defined]
    controller = A2CPIDController(Config())
    go.set()
    k = 0
    while True:
        controller.steps = k
        save_state(Path(path), capture(controller))
        k += 1


def test_writer_killed_mid_save_leaves_a_loadable_file(tmp_path: Path) -> None:
    path = tmp_path / "learner.a2s"
    save_state(path, capture(A2CPIDController(Config())))
    ctx = multiprocessing.get_context("fork")
    rng = np.random.default_rng(1)
    for _ in range(8):
        go = ctx.Event()
        proc = ctx.Process(target=_writer, args=(str(path), go))
        proc.start()
        assert go.wait(10.0)
        time.sleep(float(rng.uniform(0.0, 0.05)))
        os.kill(proc.pid, signal.SIGKILL)
        proc.join()
        state = load_state(path)  # the previous or the new file, never a torn one
        assert state.steps >= 0
    leftovers = [p for p in tmp_path.iterdir() if p.name != path.name]
    assert all(p.name.endswith(".tmp") for p in leftovers)


def test_the_next_save_removes_a_killed_writers_temporary_file(tmp_path: Path) -> None:
    path = tmp_path / "learner.a2s"
    stray = tmp_path / ".learner.a2s.abc123.tmp"
    stray.write_bytes(b"half a file")
    other = tmp_path / ".other.a2s.abc123.tmp"
    other.write_bytes(b"another file's")
    save_state(path, capture(A2CPIDController(Config())))
    assert not stray.exists() and other.exists()
    load_state(path)


def test_a_version_1_file_is_read_with_the_second_moment_as_its_maximum(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Files written before AMSGrad (format 1, no adam_v_max) still load; AMSGrad then starts its
    running maximum from the saved second moment."""
    controller = A2CPIDController(Config())
    _run(controller, 10)
    path = tmp_path / "old.a2s"
    names = tuple(n for n in state_file._ARRAY_NAMES if n != "adam_v_max")
    with monkeypatch.context() as m:
        m.setattr(state_file, "FORMAT_VERSION", 1)
        m.setattr(state_file, "_ARRAY_NAMES", names)
        save_state(path, capture(controller))
    loaded = load_state(path)
    np.testing.assert_array_equal(loaded.arrays["adam_v_max"], controller.learner.adam_v)
    resumed = A2CPIDController(_amsgrad())
    restore(resumed, loaded)
    np.testing.assert_array_equal(resumed.learner.adam_v_max, controller.learner.adam_v)
