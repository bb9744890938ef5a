"""A fixed-size ring of the most recent float samples: memory allocated once, flat for any run length."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

__all__ = ["RecentSamples"]


class RecentSamples:
    """The last ``capacity`` values appended (older ones are overwritten)."""

    def __init__(self, capacity: int) -> None:
        self._buffer = np.zeros(capacity)
        self._count = 0  # appended so far, ever

    def append(self, value: float) -> None:
        self._buffer[self._count % self._buffer.shape[0]] = value
        self._count += 1

    @property
    def total(self) -> int:
        """How many values were ever appended."""
        return self._count

    def __len__(self) -> int:
        return min(self._count, self._buffer.shape[0])

    def latest(self, n: int | None = None) -> NDArray[np.float64]:
        """The last ``n`` values kept (all kept if None), oldest first."""
        kept = len(self)
        n = kept if n is None else min(n, kept)
        end = self._count % self._buffer.shape[0]
        idx = (np.arange(end - n, end)) % self._buffer.shape[0]
        return self._buffer[idx].copy()
