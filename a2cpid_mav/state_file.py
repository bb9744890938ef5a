"""Learner state on disk: one self-checking file, written atomically.

Layout: the magic line ``A2CPID-STATE\\n``, an 8-byte big-endian header length, a JSON header, then
the raw little-endian arrays the header lists. The header carries the format version, the package and
numpy versions, the config fingerprint, the step count, the random generator state and the SHA-256 of
the payload. Loading checks all of it and either returns the complete state or raises
:class:`~a2cpid_mav.errors.StateFileError`; it never loads part of a file.

Writing goes to a temporary file in the same directory, is flushed and fsynced, then renamed over the
target, so a writer killed at any moment leaves either the previous file or the new one.
"""

from __future__ import annotations

import hashlib
import json
import struct
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from a2cpid_mav import __version__
from a2cpid_mav.config import AXIS_NAMES, Config, to_mapping
from a2cpid_mav.control.controller import A2CPIDController
from a2cpid_mav.errors import StateFileError
from a2cpid_mav.fileio import write_atomic

__all__ = [
    "FORMAT_VERSION",
    "LearnerState",
    "capture",
    "config_fingerprint",
    "load_state",
    "restore",
    "save_state",
]

MAGIC = b"A2CPID-STATE\n"
FORMAT_VERSION = 2
# Version 2 added adam_v_max (AMSGrad); a version 1 file is read with adam_v_max = adam_v.
_READABLE_VERSIONS = (1, FORMAT_VERSION)
_MAX_HEADER_BYTES = 1 << 20
_ARRAY_NAMES = (
    "params",
    "adam_m",
    "adam_v",
    "adam_v_max",
    "adam_steps",
    "skipped_updates",
    "zeroed_gains",
    "rejected_inputs",
    "last_dynamic_gains",
    "last_sigma",
)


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
    arrays: dict[str, NDArray[Any]] = {
        "params": learner.params.copy(),
        "adam_m": learner.adam_m.copy(),
        "adam_v": learner.adam_v.copy(),
        "adam_v_max": learner.adam_v_max.copy(),
        "adam_steps": learner.adam_steps.copy(),
        "skipped_updates": learner.skipped_updates.copy(),
        "zeroed_gains": learner.zeroed_gains.copy(),
        "rejected_inputs": controller.rejected_inputs.copy(),
        "last_dynamic_gains": np.array(controller.last_dynamic_gains, dtype=np.float64),
        "last_sigma": np.array(controller.last_sigma, dtype=np.float64),
    }
    return LearnerState(
        fingerprint=config_fingerprint(controller.config),
        steps=controller.steps,
        arrays=arrays,
        rng_state=dict(learner.rng.bit_generator.state),
        config=to_mapping(controller.config),
    )


def restore(controller: A2CPIDController, state: LearnerState, *, source: str = "state") -> None:
    """Load ``state`` into ``controller``; refuses a state made with an incompatible config."""
    expected = config_fingerprint(controller.config)
    if state.fingerprint != expected:
        raise StateFileError(
            f"{source}: made with an incompatible config (fingerprint {state.fingerprint}, this config "
            f"{expected}): axes, network sizes or signal scalings differ; use the config it was made with "
            "or start without --state"
        )
    learner = controller.learner
    a = state.arrays
    try:
        learner.load_arrays(a["params"], a["adam_m"], a["adam_v"], a["adam_steps"], a["adam_v_max"])
    except ValueError as err:
        raise StateFileError(f"{source}: {err}") from err
    learner.skipped_updates[...] = a["skipped_updates"]
    learner.zeroed_gains[...] = a["zeroed_gains"]
    controller.rejected_inputs[...] = a["rejected_inputs"]
    controller.last_dynamic_gains = a["last_dynamic_gains"].copy()
    controller.last_sigma = a["last_sigma"].copy()
    learner.rng.bit_generator.state = state.rng_state
    controller.steps = state.steps


def save_state(path: Path, state: LearnerState) -> None:
    """Write ``state`` to ``path`` atomically (temporary file, fsync, rename, fsync of the directory)."""
    payload = bytearray()
    table = {}
    for name in _ARRAY_NAMES:
        array = np.ascontiguousarray(state.arrays[name])
        dtype = array.dtype.newbyteorder("<")
        data = array.astype(dtype, copy=False).tobytes()
        table[name] = {
            "dtype": dtype.str,
            "shape": list(array.shape),
            "offset": len(payload),
            "nbytes": len(data),
        }
        payload += data
    header = {
        "format_version": FORMAT_VERSION,
        "package_version": state.package_version,
        "numpy_version": np.__version__,
        "fingerprint": state.fingerprint,
        "steps": state.steps,
        "axes": list(AXIS_NAMES),
        "arrays": table,
        "payload_sha256": hashlib.sha256(payload).hexdigest(),
        "rng_state": state.rng_state,
        "config": state.config,
    }
    header_bytes = json.dumps(header, sort_keys=True).encode("utf-8")
    blob = MAGIC + struct.pack(">Q", len(header_bytes)) + header_bytes + bytes(payload)
    write_atomic(Path(path), blob)


def load_state(path: Path) -> LearnerState:
    """Read and verify a state file; any fault is a StateFileError naming the file and the fault."""
    path = Path(path)
    try:
        blob = path.read_bytes()
    except OSError as err:
        raise StateFileError(f"{path}: cannot read state file: {err.strerror or err}") from err
    if not blob.startswith(MAGIC):
        raise StateFileError(f"{path}: not an a2cpid_mav state file (bad magic)")
    start = len(MAGIC) + 8
    if len(blob) < start:
        raise StateFileError(f"{path}: truncated state file (no header)")
    (header_len,) = struct.unpack(">Q", blob[len(MAGIC) : start])
    if header_len > _MAX_HEADER_BYTES or start + header_len > len(blob):
        raise StateFileError(f"{path}: truncated or corrupt state file (header length {header_len})")
    try:
        header = json.loads(blob[start : start + header_len].decode("utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as err:
        raise StateFileError(f"{path}: corrupt state file header: {err}") from err
    version = header.get("format_version") if isinstance(header, dict) else None
    if version not in _READABLE_VERSIONS:
        readable = " and ".join(str(v) for v in _READABLE_VERSIONS)
        raise StateFileError(f"{path}: state format version {version!r}, this build reads {readable}")
    payload = blob[start + header_len :]
    if hashlib.sha256(payload).hexdigest() != header.get("payload_sha256"):
        raise StateFileError(f"{path}: corrupt or truncated state file (payload checksum mismatch)")
    try:
        names = [n for n in _ARRAY_NAMES if version > 1 or n != "adam_v_max"]
        arrays = {name: _array(payload, header["arrays"][name]) for name in names}
        if version == 1:
            arrays["adam_v_max"] = arrays["adam_v"].copy()
        return LearnerState(
            fingerprint=str(header["fingerprint"]),
            steps=int(header["steps"]),
            arrays=arrays,
            rng_state=dict(header["rng_state"]),
            config=dict(header["config"]),
            package_version=str(header["package_version"]),
        )
    except (KeyError, TypeError, ValueError) as err:
        raise StateFileError(f"{path}: corrupt state file header (missing or bad entry {err})") from err


def _array(payload: bytes, entry: dict[str, Any]) -> NDArray[Any]:
    offset, nbytes = int(entry["offset"]), int(entry["nbytes"])
    if offset < 0 or offset + nbytes > len(payload):
        raise ValueError("array outside the payload")
    array = np.frombuffer(payload[offset : offset + nbytes], dtype=np.dtype(entry["dtype"]))
    return array.reshape(entry["shape"]).astype(array.dtype.newbyteorder("="))
