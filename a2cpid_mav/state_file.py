"""Learner state on disk: one self-checking file, written atomically.

Layout (format 3): the magic line ``A2CPID-STATE\\n``, an 8-byte big-endian header length, a JSON
header, the raw little-endian arrays the header lists (the payload), then a 32-byte SHA-256 of
everything before it (magic, length, header and payload), so a changed byte anywhere is detected. The
header carries the format version, the package and numpy versions, the config fingerprint, the step
count, the random generator state and where each array lies in the payload. Loading checks all of it
(the checksum, then every field's type, shape and range) and either returns the complete state or
raises :class:`~a2cpid_mav.errors.StateFileError` naming the file and the fault; :func:`restore`
checks the state against the controller before changing anything, so a refused file loads nothing.

Files of formats 1 and 2 (written before the checksum covered the header: their SHA-256 covers the
payload only) are still read, with the same field checks; the next save rewrites them as format 3.

Writing goes to a temporary file in the same directory, is flushed and fsynced, then renamed over the
target, so a writer killed at any moment leaves either the previous file or the new one.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import struct
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from a2cpid_mav import __version__
from a2cpid_mav.config import AXIS_NAMES, Config, to_mapping
from a2cpid_mav.control.controller import A2CPIDController
from a2cpid_mav.errors import StateFileError
from a2cpid_mav.fileio import check_writable, write_atomic

__all__ = [
    "FORMAT_VERSION",
    "LearnerState",
    "capture",
    "check_fingerprint",
    "check_state_path",
    "config_fingerprint",
    "load_state",
    "restore",
    "save_state",
]

MAGIC = b"A2CPID-STATE\n"
FORMAT_VERSION = 3
# Version 2 added adam_v_max (AMSGrad); a version 1 file is read with adam_v_max = adam_v. Version 3
# moved the checksum from the header (payload only) to a trailer covering the whole file.
_LEGACY_VERSIONS = (1, 2)
_READABLE_VERSIONS = (*_LEGACY_VERSIONS, FORMAT_VERSION)
_MAX_HEADER_BYTES = 1 << 20
_DIGEST_BYTES = hashlib.sha256().digest_size
_PREFIX_BYTES = len(MAGIC) + 8
# Every array and the one dtype it is stored with: float64 learned values, int64 counters.
_ARRAY_DTYPES = {
    "params": "<f8",
    "adam_m": "<f8",
    "adam_v": "<f8",
    "adam_v_max": "<f8",
    "adam_steps": "<i8",
    "skipped_updates": "<i8",
    "zeroed_gains": "<i8",
    "rejected_inputs": "<i8",
    "last_dynamic_gains": "<f8",
    "last_sigma": "<f8",
}
_ARRAY_NAMES = tuple(_ARRAY_DTYPES)
# The per-axis arrays' shapes after the axis: the same for any config (the weights' depend on it).
_AXIS_SHAPES = {
    "adam_steps": (),
    "skipped_updates": (),
    "zeroed_gains": (),
    "rejected_inputs": (),
    "last_dynamic_gains": (3,),
    "last_sigma": (),
}
_WEIGHT_ARRAYS = ("params", "adam_m", "adam_v", "adam_v_max")  # one row of weights (or moments) per axis
_NON_NEGATIVE = ("adam_v", "adam_v_max")  # second moments: a negative one makes Adam's step NaN
_MAY_BE_NAN = ("last_sigma",)  # NaN until the identifier's first learning step
_MAX_STATE_BYTES = 64 << 20  # far above any state (4 axes of 271 weights: about 40 kB)
_RNG_ERRORS = (KeyError, TypeError, ValueError, OverflowError)  # what a bad bit-generator state raises


@dataclass(frozen=True)
class LearnerState:
    """Everything needed to resume learning exactly where it stopped, plus what `gains dump` shows."""

    fingerprint: str
    steps: int
    arrays: dict[str, NDArray[Any]]
    rng_state: dict[str, Any]
    config: dict[str, Any]  # the full config the state was made with, as plain data
    package_version: str = __version__


def config_fingerprint(config: Config) -> str:
    """Hash of what gives the weights their meaning: axes, network shapes and signal scalings.

    Learning rates, rewards and limits may change between runs; a different shape or scaling makes
    saved weights meaningless, so such a state file is refused.
    """
    axes = config.axes.in_order()
    structure = {
        "axes": list(AXIS_NAMES),
        "tuner_hidden": config.learner.tuner_hidden,
        "identifier_hidden": config.learner.identifier_hidden,
        "state_scale": [a.state_scale for a in axes],
        "command_scale": [a.command_scale for a in axes],
        "sigma_domain": [a.sigma_domain for a in axes],
        "dynamic_domain": [a.dynamic_domain.as_tuple() for a in axes],
    }
    return hashlib.sha256(json.dumps(structure, sort_keys=True).encode()).hexdigest()[:16]


def capture(controller: A2CPIDController) -> LearnerState:
    """Snapshot of the controller's learned state (copies, safe to write while control goes on).

    A learning step still queued runs first, so the snapshot holds every transition seen."""
    controller.learn_pending()
    learner = controller.learner
    return LearnerState(
        fingerprint=config_fingerprint(controller.config),
        steps=controller.steps,
        arrays={name: target.copy() for name, target in _targets(controller).items()},
        rng_state=dict(learner.rng.bit_generator.state),
        config=to_mapping(controller.config),
    )


def _targets(controller: A2CPIDController) -> dict[str, NDArray[Any]]:
    """The controller's current array for each saved name (what a restored array must match)."""
    learner = controller.learner
    return {
        "params": learner.params,
        "adam_m": learner.adam_m,
        "adam_v": learner.adam_v,
        "adam_v_max": learner.adam_v_max,
        "adam_steps": learner.adam_steps,
        "skipped_updates": learner.skipped_updates,
        "zeroed_gains": learner.zeroed_gains,
        "rejected_inputs": controller.rejected_inputs,
        "last_dynamic_gains": np.asarray(controller.last_dynamic_gains, dtype=np.float64),
        "last_sigma": np.asarray(controller.last_sigma, dtype=np.float64),
    }


def restore(controller: A2CPIDController, state: LearnerState, *, source: str = "state") -> None:
    """Load ``state`` into ``controller``, all or nothing.

    Everything is checked first (config fingerprint, every array's shape and dtype, the step count, the
    random generator state on a scratch generator); a StateFileError then leaves the controller as it
    was.
    """
    rng_state = _check_restorable(controller, state, source)
    learner = controller.learner
    a = state.arrays
    learner.load_arrays(a["params"], a["adam_m"], a["adam_v"], a["adam_steps"], a["adam_v_max"])
    learner.skipped_updates[...] = a["skipped_updates"]
    learner.zeroed_gains[...] = a["zeroed_gains"]
    controller.rejected_inputs[...] = a["rejected_inputs"]
    controller.last_dynamic_gains = a["last_dynamic_gains"].copy()
    controller.last_sigma = a["last_sigma"].copy()
    learner.rng.bit_generator.state = rng_state
    controller.steps = state.steps


def check_fingerprint(config: Config, state: LearnerState, source: str = "state") -> None:
    """Refuse (StateFileError) a state made with a config whose axes, network sizes or signal scalings
    differ from ``config``'s."""
    expected = config_fingerprint(config)
    if state.fingerprint == expected:
        return
    control = state.config.get("control")
    saved_mode = control.get("mode") if isinstance(control, dict) else None
    if isinstance(saved_mode, str) and saved_mode != config.control.mode:
        # Each mode has its own command units and scalings: the usual cause, named as such.
        raise StateFileError(
            f"{source}: made in {saved_mode} mode, and this run is in {config.control.mode} mode; "
            f"run with --mode {saved_mode} (control.mode), or start without --state"
        )
    raise StateFileError(
        f"{source}: made with an incompatible config (fingerprint {state.fingerprint}, this config "
        f"{expected}): axes, network sizes or signal scalings differ; use the config it was made with "
        "or start without --state"
    )


def _check_restorable(controller: A2CPIDController, state: LearnerState, source: str) -> dict[str, Any]:
    """Refuse (StateFileError) a state that does not fit ``controller``; return its generator state
    as checked on a scratch bit generator of the controller's kind."""
    check_fingerprint(controller.config, state, source)
    for name, target in _targets(controller).items():
        array = state.arrays.get(name)
        if not isinstance(array, np.ndarray):
            raise StateFileError(f"{source}: {name}: missing or not an array")
        if array.shape != target.shape or array.dtype != target.dtype:
            raise StateFileError(
                f"{source}: {name}: {array.dtype} array of shape {list(array.shape)}, this controller "
                f"has {target.dtype} of shape {list(target.shape)}"
            )
    if isinstance(state.steps, bool) or not isinstance(state.steps, int) or state.steps < 0:
        raise StateFileError(f"{source}: steps: {state.steps!r} is not a step count")
    scratch = type(controller.learner.rng.bit_generator)()
    try:
        scratch.state = state.rng_state
    except _RNG_ERRORS as err:
        raise StateFileError(
            f"{source}: rng_state: not a valid {type(scratch).__name__} state: {err!r}"
        ) from None
    return dict(scratch.state)


def save_state(path: Path, state: LearnerState) -> None:
    """Write ``state`` to ``path`` atomically (temporary file, fsync, rename, fsync of the directory).

    A file system error (directory not creatable, no permission, disk full) is a StateFileError naming
    the path and the reason; one before the rename leaves the previous file, if any, as it was."""
    path = Path(path)
    try:
        write_atomic(path, _encode(state))
    except OSError as err:
        raise _write_error(path, err) from err


def check_state_path(path: Path) -> None:
    """Make sure :func:`save_state` can write ``path``: call before flying, so that a state that could
    never be saved is refused at start-up rather than lost at every save.

    Creates the directory if needed and creates and removes a temporary file in it; a StateFileError
    names the path and the reason (e.g. a parent that is a file, no permission, read-only file system).
    """
    path = Path(path)
    try:
        check_writable(path)
    except OSError as err:
        raise _write_error(path, err) from err


def _write_error(path: Path, err: OSError) -> StateFileError:
    return StateFileError(f"{path}: cannot write the state file: {_os_reason(err)}")


def _os_reason(err: OSError) -> str:
    """The OS reason for ``err``, naming the file it concerns (a parent directory, a temporary file)."""
    if isinstance(err, FileExistsError) and err.filename is not None:
        return f"{err.filename} exists and is not a directory"
    reason = err.strerror or str(err)
    return f"{err.filename}: {reason}" if err.filename is not None else reason


def _encode(state: LearnerState) -> bytes:
    """The bytes of a format 3 file holding ``state`` (see the module docstring for the layout)."""
    payload, table = _pack(state.arrays)
    header = {
        "format_version": FORMAT_VERSION,
        "package_version": state.package_version,
        "numpy_version": np.__version__,
        "fingerprint": state.fingerprint,
        "steps": state.steps,
        "axes": list(AXIS_NAMES),
        "arrays": table,
        "rng_state": state.rng_state,
        "config": state.config,
    }
    return _seal(header, payload)


def _pack(
    arrays: dict[str, NDArray[Any]], names: tuple[str, ...] = _ARRAY_NAMES
) -> tuple[bytes, dict[str, dict[str, Any]]]:
    """The payload (the arrays ``names``, little-endian, one after the other) and the header's table."""
    payload = bytearray()
    table = {}
    for name in names:
        array = np.ascontiguousarray(arrays[name])
        dtype = array.dtype.newbyteorder("<")
        data = array.astype(dtype, copy=False).tobytes()
        table[name] = {
            "dtype": dtype.str,
            "shape": list(array.shape),
            "offset": len(payload),
            "nbytes": len(data),
        }
        payload += data
    return bytes(payload), table


def _seal(header: dict[str, Any], payload: bytes) -> bytes:
    """Magic, header length, ``header`` as JSON, ``payload``, and the SHA-256 of all of that."""
    header_bytes = json.dumps(header, sort_keys=True).encode("utf-8")
    body = MAGIC + struct.pack(">Q", len(header_bytes)) + header_bytes + payload
    return body + hashlib.sha256(body).digest()


def load_state(path: Path) -> LearnerState:
    """Read and verify a state file; any fault is a StateFileError naming the file and the fault."""
    path = Path(path)
    try:
        if path.exists() and not path.is_file():  # a FIFO would block the read for ever
            raise StateFileError(f"{path}: not a regular file (a directory, a FIFO, a device): no state file")
        with path.open("rb") as file:
            size = os.fstat(file.fileno()).st_size
            if size > _MAX_STATE_BYTES:  # not read: a companion board has little memory
                raise StateFileError(f"{path}: {size} bytes, far too large for a state file")
            blob = file.read()
    except OSError as err:
        raise StateFileError(f"{path}: cannot read state file: {err.strerror or err}") from err
    header, header_end = _header(path, blob)
    version = header.get("format_version")
    if type(version) is not int or version not in _READABLE_VERSIONS:
        readable = ", ".join(str(v) for v in _READABLE_VERSIONS)
        raise StateFileError(f"{path}: state format version {version!r}, this build reads {readable}")
    if version in _LEGACY_VERSIONS:
        payload = _legacy_payload(path, blob, header, header_end)
    else:
        payload = _checked_payload(path, blob, header_end)
    return _parse(path, header, payload, version)


def _header(path: Path, blob: bytes) -> tuple[dict[str, Any], int]:
    """The JSON header (a mapping) and the offset where it ends; checks magic and length."""
    if not blob:
        raise StateFileError(f"{path}: empty state file (0 bytes)")
    if not blob.startswith(MAGIC):
        raise StateFileError(f"{path}: not an a2cpid_mav state file (bad magic)")
    if len(blob) < _PREFIX_BYTES:
        raise StateFileError(f"{path}: truncated state file (no header)")
    (header_len,) = struct.unpack(">Q", blob[len(MAGIC) : _PREFIX_BYTES])
    end = _PREFIX_BYTES + header_len
    if header_len > _MAX_HEADER_BYTES or end > len(blob):
        raise StateFileError(f"{path}: truncated or corrupt state file (header length {header_len})")
    try:
        header = json.loads(blob[_PREFIX_BYTES:end].decode("utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as err:
        raise StateFileError(f"{path}: corrupt state file header: {err}") from err
    if not isinstance(header, dict):
        raise StateFileError(f"{path}: corrupt state file header (not a JSON object)")
    return header, end


def _checked_payload(path: Path, blob: bytes, header_end: int) -> bytes:
    """Format 3: the payload, once the trailing SHA-256 of the whole file matches."""
    if len(blob) < header_end + _DIGEST_BYTES:
        raise StateFileError(f"{path}: truncated state file (no checksum)")
    body, digest = blob[:-_DIGEST_BYTES], blob[-_DIGEST_BYTES:]
    if hashlib.sha256(body).digest() != digest:
        raise StateFileError(f"{path}: corrupt or truncated state file (checksum mismatch)")
    return body[header_end:]


def _legacy_payload(path: Path, blob: bytes, header: dict[str, Any], header_end: int) -> bytes:
    """Formats 1 and 2: the payload, once its SHA-256 matches the header's (the header is not covered)."""
    payload = blob[header_end:]
    if hashlib.sha256(payload).hexdigest() != header.get("payload_sha256"):
        raise StateFileError(f"{path}: corrupt or truncated state file (payload checksum mismatch)")
    return payload


def _parse(path: Path, header: dict[str, Any], payload: bytes, version: int) -> LearnerState:
    """The state the header and payload describe; every field checked, a fault names the field."""
    with _field(path, "arrays"):
        table = _mapping(header["arrays"])
    arrays: dict[str, NDArray[Any]] = {}
    for name in _ARRAY_NAMES:
        if version == 1 and name == "adam_v_max":
            arrays[name] = arrays["adam_v"].copy()  # before AMSGrad: the maximum starts at adam_v
            continue
        with _field(path, f"arrays.{name}"):
            arrays[name] = _array(payload, _mapping(table[name]), _ARRAY_DTYPES[name])
    _check_arrays(path, arrays)
    with _field(path, "steps"):
        steps = _count(header["steps"])
    with _field(path, "rng_state"):
        rng_state = _mapping(header["rng_state"])
    with _field(path, "config"):
        config = _mapping(header["config"])
    with _field(path, "fingerprint"):
        fingerprint = _text(header["fingerprint"])
    with _field(path, "package_version"):
        package_version = _text(header["package_version"])
    return LearnerState(
        fingerprint=fingerprint,
        steps=steps,
        arrays=arrays,
        rng_state=rng_state,
        config=config,
        package_version=package_version,
    )


def _check_arrays(path: Path, arrays: dict[str, NDArray[Any]]) -> None:
    """Shapes that hold together (one row per axis; the weights and their moments alike) and values a
    learner can have: finite (the identifier's spread may still be NaN), second moments and counters
    not negative. A StateFileError names the file and the array."""
    axes = len(AXIS_NAMES)
    for name, shape in _AXIS_SHAPES.items():
        if arrays[name].shape != (axes, *shape):
            raise StateFileError(
                f"{path}: arrays.{name}: shape {list(arrays[name].shape)}, expected {[axes, *shape]}"
            )
    weights = arrays["params"].shape
    for name in _WEIGHT_ARRAYS:
        shape = arrays[name].shape
        if len(shape) != 2 or shape[0] != axes or shape != weights:
            raise StateFileError(
                f"{path}: arrays.{name}: shape {list(shape)}, expected [{axes}, weights] like arrays.params"
            )
    for name, array in arrays.items():
        if array.dtype.kind == "f" and name not in _MAY_BE_NAN and not np.isfinite(array).all():
            raise StateFileError(f"{path}: arrays.{name}: holds NaN or infinite values")
        if (array.dtype.kind == "i" or name in _NON_NEGATIVE) and (array < 0).any():
            raise StateFileError(f"{path}: arrays.{name}: holds negative values")
    if np.isinf(arrays["last_sigma"]).any() or (arrays["last_sigma"] < 0).any():
        raise StateFileError(f"{path}: arrays.last_sigma: holds negative or infinite values")


@contextmanager
def _field(path: Path, name: str) -> Iterator[None]:
    """Turn a KeyError, TypeError or ValueError while reading header field ``name`` into a
    StateFileError naming the file and the field."""
    try:
        yield
    except KeyError as err:
        raise StateFileError(f"{path}: corrupt state file header ({name}: missing {err})") from None
    except (TypeError, ValueError) as err:
        raise StateFileError(f"{path}: corrupt state file header ({name}: {err})") from None


def _array(payload: bytes, entry: dict[str, Any], dtype: str) -> NDArray[Any]:
    """One array of the payload, as its table entry describes it (dtype as expected, sizes agreeing)."""
    if entry["dtype"] != dtype:
        raise ValueError(f"dtype {entry['dtype']!r}, expected {dtype!r}")
    shape = entry["shape"]
    if not isinstance(shape, list):
        raise TypeError(f"shape {shape!r} is not a list")
    shape = [_count(n) for n in shape]
    offset, nbytes = _count(entry["offset"]), _count(entry["nbytes"])
    if nbytes != math.prod(shape) * np.dtype(dtype).itemsize:
        raise ValueError(f"{nbytes} bytes do not hold shape {shape}")
    if offset + nbytes > len(payload):
        raise ValueError("array outside the payload")
    array = np.frombuffer(payload[offset : offset + nbytes], dtype=np.dtype(dtype))
    return array.reshape(shape).astype(array.dtype.newbyteorder("="))


def _count(value: object) -> int:
    """``value`` if it is a non-negative JSON integer (not a bool, float or string)."""
    if isinstance(value, bool) or not isinstance(value, int):
        raise TypeError(f"{value!r} is not an integer")
    if value < 0:
        raise ValueError(f"{value} is negative")
    return value


def _mapping(value: object) -> dict[str, Any]:
    if not isinstance(value, dict):
        raise TypeError(f"{type(value).__name__} where an object belongs")
    return value


def _text(value: object) -> str:
    if not isinstance(value, str):
        raise TypeError(f"{value!r} is not a string")
    return value
