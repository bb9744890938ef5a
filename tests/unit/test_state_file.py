"""Learner state on disk: round trip, resume, corrupt / truncated / incompatible files, atomic writes,
write errors, legacy formats."""

from __future__ import annotations

import dataclasses
import hashlib
import json
import multiprocessing
import os
import signal
import struct
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from a2cpid_mav import state_file
from a2cpid_mav.config import Config
from a2cpid_mav.control.controller import A2CPIDController
from a2cpid_mav.errors import StateFileError
from a2cpid_mav.state_file import LearnerState, capture, check_state_path, load_state, restore, save_state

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
    stray = tmp_path / ".learner.a2s.abc12_xy.tmp"  # as mkstemp named them; ours are 8 hex digits
    stray.write_bytes(b"half a file")
    other = tmp_path / ".other.a2s.abc12_xy.tmp"
    other.write_bytes(b"another file's")
    longer = tmp_path / ".learner.a2s.b.0123abcd.tmp"  # learner.a2s.b's, being written by its own writer
    longer.write_bytes(b"learner.a2s.b's")
    save_state(path, capture(A2CPIDController(Config())))
    assert not stray.exists() and other.exists() and longer.exists()
    assert sorted(p.name for p in tmp_path.glob(".*.tmp")) == sorted([other.name, longer.name])
    load_state(path)


def _header_end(data: bytes) -> int:
    (length,) = struct.unpack(">Q", data[len(state_file.MAGIC) : len(state_file.MAGIC) + 8])
    return len(state_file.MAGIC) + 8 + int(length)


def test_a_byte_flipped_in_the_header_is_refused(tmp_path: Path) -> None:
    """The checksum covers magic, header length and header too: a one-digit change of the step count
    (10 -> 90, same length, still valid JSON) and flipped bytes all over the header are refused."""
    path = _saved(tmp_path)
    good = path.read_bytes()
    digit = good.index(b'"steps": 10') + len(b'"steps": ')
    for i in [
        digit,
        *range(len(state_file.MAGIC) + 8),
        *range(len(state_file.MAGIC) + 8, _header_end(good), 11),
    ]:
        data = bytearray(good)
        data[i] = ord("9") if i == digit else data[i] ^ 0x40
        path.write_bytes(bytes(data))
        with pytest.raises(StateFileError, match=str(path)):
            load_state(path)


def _forged(path: Path, edit: Any) -> Path:
    """A file whose header ``edit`` changed and that still carries a correct checksum."""
    data = path.read_bytes()
    end = _header_end(data)
    header = json.loads(data[len(state_file.MAGIC) + 8 : end])
    edit(header)
    path.write_bytes(state_file._seal(header, data[end : -hashlib.sha256().digest_size]))
    return path


def _set(keys: tuple[str, ...], value: object) -> Any:
    def edit(header: dict[str, Any]) -> None:
        for key in keys[:-1]:
            header = header[key]
        header[keys[-1]] = value

    return edit


@pytest.mark.parametrize(
    ("edit", "field"),
    [
        (_set(("steps",), -5), "steps"),
        (_set(("steps",), "10"), "steps"),
        (_set(("steps",), 10.5), "steps"),
        (_set(("steps",), True), "steps"),
        (lambda h: h.pop("rng_state"), "rng_state"),
        (_set(("rng_state",), [1, 2]), "rng_state"),
        (_set(("config",), None), "config"),
        (_set(("fingerprint",), 7), "fingerprint"),
        (_set(("arrays",), []), "arrays"),
        (lambda h: h["arrays"].pop("params"), "arrays.params"),
        (_set(("arrays", "params", "dtype"), "<f4"), "arrays.params"),
        (_set(("arrays", "params", "dtype"), "|O"), "arrays.params"),
        (_set(("arrays", "adam_m", "shape"), [4, 270]), "arrays.adam_m"),
        (_set(("arrays", "adam_m", "shape"), [-4, -271]), "arrays.adam_m"),
        (_set(("arrays", "adam_m", "shape"), 1084), "arrays.adam_m"),
        (_set(("arrays", "last_sigma", "offset"), 10**9), "arrays.last_sigma"),
        (_set(("arrays", "last_sigma", "nbytes"), None), "arrays.last_sigma"),
        (_set(("format_version",), 3.0), "format version"),
    ],
)
def test_a_bad_header_field_is_refused_naming_the_file_and_field(
    tmp_path: Path, edit: Any, field: str
) -> None:
    path = _forged(_saved(tmp_path), edit)
    with pytest.raises(StateFileError, match=rf"^{path}: .*{field}"):
        load_state(path)


def _changed(state: LearnerState, **arrays: np.ndarray) -> LearnerState:
    return dataclasses.replace(state, arrays={**state.arrays, **arrays})


def _snapshot(controller: A2CPIDController) -> bytes:
    """Everything restore may change, as bytes (capture is not used: it runs a pending learning step)."""
    learner = controller.learner
    parts = [learner.params, learner.adam_m, learner.adam_v, learner.adam_v_max, learner.adam_steps]
    parts += [learner.skipped_updates, learner.zeroed_gains, controller.rejected_inputs]
    parts += [np.asarray(controller.last_dynamic_gains), np.asarray(controller.last_sigma)]
    rng = json.dumps(learner.rng.bit_generator.state, sort_keys=True).encode()
    return b"".join(np.ascontiguousarray(p).tobytes() for p in parts) + rng + str(controller.steps).encode()


@pytest.mark.parametrize(
    ("change", "field"),
    [
        (lambda s: _changed(s, skipped_updates=s.arrays["skipped_updates"].reshape(2, 2)), "skipped_updates"),
        (lambda s: _changed(s, last_sigma=s.arrays["last_sigma"][:3]), "last_sigma"),
        (lambda s: _changed(s, adam_steps=s.arrays["adam_steps"].astype(np.float64)), "adam_steps"),
        (lambda s: _changed(s, adam_v_max=s.arrays["adam_v_max"][:, :-1]), "adam_v_max"),
        (
            lambda s: dataclasses.replace(
                s, arrays={k: v for k, v in s.arrays.items() if k != "zeroed_gains"}
            ),
            "zeroed_gains",
        ),
        (lambda s: dataclasses.replace(s, steps=-5), "steps"),
        (
            lambda s: dataclasses.replace(s, rng_state={**s.rng_state, "bit_generator": "MT19937x"}),
            "rng_state",
        ),
        (
            lambda s: dataclasses.replace(
                s, rng_state={k: v for k, v in s.rng_state.items() if k != "state"}
            ),
            "rng_state",
        ),
        (
            lambda s: dataclasses.replace(s, rng_state={**s.rng_state, "state": {"state": -1, "inc": 1}}),
            "rng_state",
        ),
    ],
)
def test_a_state_that_does_not_fit_is_refused_and_changes_nothing(
    tmp_path: Path, change: Any, field: str
) -> None:
    path = _saved(tmp_path)
    state = change(load_state(path))
    controller = A2CPIDController(Config())
    _run(controller, 3)
    before = _snapshot(controller)
    with pytest.raises(StateFileError, match=rf"^{path}: {field}"):
        restore(controller, state, source=str(path))
    assert _snapshot(controller) == before


@pytest.mark.parametrize(
    ("name", "shape"),
    [("skipped_updates", [2, 2]), ("last_dynamic_gains", [12]), ("last_sigma", [2, 2]), ("adam_m", [1084])],
)
def test_a_reshaped_array_that_holds_the_same_bytes_is_refused_on_loading(
    tmp_path: Path, name: str, shape: list[int]
) -> None:
    # Every reader (run, gains dump, gains push --state) gets the refusal, not only restore.
    path = _forged(_saved(tmp_path), _set(("arrays", name, "shape"), shape))
    with pytest.raises(StateFileError) as refused:
        load_state(path)
    assert str(refused.value).startswith(f"{path}: arrays.{name}: shape {shape}, expected [4")


@pytest.mark.parametrize(
    ("name", "index", "value", "fault"),
    [
        ("params", (0, 5), np.nan, "NaN or infinite"),
        ("adam_m", (3, 0), np.inf, "NaN or infinite"),
        ("adam_v", (1, 7), -1e-9, "negative"),
        ("adam_v_max", (2, 0), -np.inf, "NaN or infinite"),
        ("adam_steps", (0,), -5, "negative"),
        ("rejected_inputs", (3,), -1, "negative"),
        ("last_dynamic_gains", (1, 2), np.nan, "NaN or infinite"),
        ("last_sigma", (0,), -0.5, "negative or infinite"),
        ("last_sigma", (0,), np.inf, "negative or infinite"),
    ],
)
def test_a_value_no_learner_has_is_refused_though_the_checksum_holds(
    tmp_path: Path, name: str, index: tuple[int, ...], value: float, fault: str
) -> None:
    # Resumed, each stopped learning for good (Adam's step NaN) or flew a gain it could never unlearn.
    path = _saved(tmp_path)
    state = load_state(path)
    array = state.arrays[name].copy()
    array[index] = value
    save_state(path, _changed(state, **{name: array}))
    with pytest.raises(StateFileError, match=rf"^{path}: arrays.{name}: holds {fault}"):
        load_state(path)


def test_the_spread_of_an_identifier_that_has_not_learned_yet_may_be_nan(tmp_path: Path) -> None:
    path = tmp_path / "fresh.a2s"
    save_state(path, capture(A2CPIDController(Config())))
    assert np.isnan(load_state(path).arrays["last_sigma"]).all()


def test_a_file_far_too_large_for_a_state_is_refused_without_being_read(tmp_path: Path) -> None:
    path = tmp_path / "huge.a2s"
    with path.open("wb") as f:
        f.write(state_file.MAGIC)
        f.truncate(state_file._MAX_STATE_BYTES + 1)  # sparse: nothing of it is on the disk
    with pytest.raises(StateFileError, match=rf"^{path}: 67108865 bytes, far too large for a state file"):
        load_state(path)


def _write_legacy(path: Path, state: LearnerState, version: int) -> None:
    """A file as formats 1 and 2 were written: the SHA-256 of the payload in the header, no trailer."""
    names = tuple(n for n in state_file._ARRAY_NAMES if version > 1 or n != "adam_v_max")
    payload, table = state_file._pack(state.arrays, names)
    header = {
        "format_version": version,
        "package_version": state.package_version,
        "numpy_version": np.__version__,
        "fingerprint": state.fingerprint,
        "steps": state.steps,
        "arrays": table,
        "payload_sha256": hashlib.sha256(payload).hexdigest(),
        "rng_state": state.rng_state,
        "config": state.config,
    }
    header_bytes = json.dumps(header, sort_keys=True).encode()
    path.write_bytes(state_file.MAGIC + struct.pack(">Q", len(header_bytes)) + header_bytes + payload)


@pytest.mark.parametrize("version", [1, 2])
def test_a_legacy_file_still_loads(tmp_path: Path, version: int) -> None:
    """Files written before the checksum covered the header (formats 1 and 2) still load, with the same
    field checks; format 1 (before AMSGrad, no adam_v_max) starts AMSGrad's running maximum from the
    saved second moment."""
    controller = A2CPIDController(Config())
    _run(controller, 10)
    path = tmp_path / "old.a2s"
    _write_legacy(path, capture(controller), version)
    loaded = load_state(path)
    assert loaded.steps == 10
    expected_v_max = controller.learner.adam_v if version == 1 else controller.learner.adam_v_max
    np.testing.assert_array_equal(loaded.arrays["adam_v_max"], expected_v_max)
    resumed = A2CPIDController(_amsgrad())
    restore(resumed, loaded)
    np.testing.assert_array_equal(resumed.learner.params, controller.learner.params)
    np.testing.assert_array_equal(resumed.learner.adam_v_max, expected_v_max)
    save_state(path, capture(resumed))  # the next save writes the current format
    assert load_state(path).steps == 10
    data = path.read_bytes()
    assert json.loads(data[len(state_file.MAGIC) + 8 : _header_end(data)])["format_version"] == 3


def test_a_current_file_relabelled_as_legacy_is_refused(tmp_path: Path) -> None:
    """A corrupted version number cannot lead to the weaker legacy check: a format 3 file has no
    payload_sha256 in its header."""
    path = _saved(tmp_path)
    data = path.read_bytes()
    for version in (b"1", b"2"):
        path.write_bytes(data.replace(b'"format_version": 3', b'"format_version": ' + version, 1))
        with pytest.raises(StateFileError, match="payload checksum"):
            load_state(path)


def test_a_write_error_is_a_state_file_error_naming_path_and_reason(tmp_path: Path) -> None:
    state = capture(A2CPIDController(Config()))
    (tmp_path / "a-file").write_text("")
    blocked = tmp_path / "a-file" / "learner.a2s"
    with pytest.raises(
        StateFileError, match=rf"^{blocked}: cannot write .*a-file exists and is not a directory"
    ):
        save_state(blocked, state)
    (tmp_path / "a-dir").mkdir()
    with pytest.raises(StateFileError, match=r"a-dir: cannot write the state file: .*directory"):
        save_state(tmp_path / "a-dir", state)
    assert not list((tmp_path).glob(".*.tmp")), "the temporary file is removed"


def test_check_state_path(tmp_path: Path) -> None:
    """The start-up check makes the directory, leaves nothing behind, and refuses what save_state would."""
    path = tmp_path / "new" / "dir" / "learner.a2s"
    check_state_path(path)
    assert path.parent.is_dir() and not list(path.parent.iterdir())
    (tmp_path / "a-file").write_text("")
    with pytest.raises(StateFileError, match="a-file exists and is not a directory"):
        check_state_path(tmp_path / "a-file" / "learner.a2s")
    with pytest.raises(StateFileError, match="cannot write the state file"):
        check_state_path(tmp_path / "new")
    save_state(path, capture(A2CPIDController(Config())))
    check_state_path(path)  # an existing file is fine: it is replaced, not opened
    load_state(path)


def test_a_failed_rename_leaves_the_previous_file_as_it_was(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    path = _saved(tmp_path)
    first = path.read_bytes()
    controller = A2CPIDController(Config())
    _run(controller, 20)

    def no_rename(src: object, dst: object) -> None:
        raise OSError(28, "No space left on device")

    # The new file only ever replaces the old one by the rename: a copy over it could be torn.
    monkeypatch.setattr("a2cpid_mav.fileio.os.replace", no_rename)
    with pytest.raises(StateFileError, match="No space left on device"):
        save_state(path, capture(controller))
    monkeypatch.undo()
    assert path.read_bytes() == first
    assert load_state(path).steps == 10
    assert not list(tmp_path.glob(".*.tmp")), "the temporary file is removed"


def test_a_save_keeps_the_files_permissions_and_a_new_file_gets_the_umasks(tmp_path: Path) -> None:
    # Before: every save made the file 0600 (mkstemp's), so a group that could read the state lost it.
    path = tmp_path / "learner.a2s"
    umask = os.umask(0o022)
    try:
        save_state(path, capture(A2CPIDController(Config())))
        assert path.stat().st_mode & 0o777 == 0o644
        path.chmod(0o640)
        save_state(path, capture(A2CPIDController(Config())))
        assert path.stat().st_mode & 0o777 == 0o640
    finally:
        os.umask(umask)
