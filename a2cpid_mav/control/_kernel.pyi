"""The A2CPID learner's per-step arithmetic in C (``_kernel.c``); called only by ``learner.py``.

Every array argument is a C-contiguous buffer of the size the layout gives (float64; ``ok`` bool;
the Adam counters int64); a wrong format or size is a TypeError or ValueError naming the argument.
"""

import numpy as np
from numpy.typing import NDArray

_Floats = NDArray[np.float64]
_Counters = NDArray[np.int64]

def tuner_forward(
    layout: _Counters,
    constants: _Floats,
    params: _Floats,
    tuner_input: _Floats,
    trace: _Floats,
    gains: _Floats,
    /,
) -> None: ...
def gradients(
    layout: _Counters,
    constants: _Floats,
    params: _Floats,
    mask: _Floats,
    reference_loss: bool,
    trace: _Floats,
    gain_slope: _Floats,
    identifier_input: _Floats,
    next_identifier_input: _Floats,
    measured: _Floats,
    reference: _Floats,
    previous_estimate_error: _Floats,
    noise: _Floats,
    grads: _Floats,
    stats: _Floats,
    /,
) -> None: ...
def adam(
    layout: _Counters,
    constants: _Floats,
    params: _Floats,
    adam_m: _Floats,
    adam_v: _Floats,
    adam_v_max: _Floats,
    adam_steps: _Counters,
    skipped_updates: _Counters,
    beta1: float,
    beta2: float,
    epsilon: float,
    amsgrad: bool,
    grads: _Floats,
    ok: NDArray[np.bool_],
    scratch: _Floats,
    /,
) -> None: ...
def sizes() -> dict[str, int]: ...
