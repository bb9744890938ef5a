"""The ring of recent samples keeps exactly the last values, oldest first."""

from __future__ import annotations

import numpy as np

from a2cpid_mav.daemon.samples import RecentSamples


def test_keeps_the_last_values_in_order() -> None:
    ring = RecentSamples(4)
    assert len(ring) == 0 and ring.latest().size == 0
    for v in range(1, 4):
        ring.append(float(v))
    np.testing.assert_array_equal(ring.latest(), [1.0, 2.0, 3.0])
    for v in range(4, 11):
        ring.append(float(v))
    assert ring.total == 10 and len(ring) == 4
    np.testing.assert_array_equal(ring.latest(), [7.0, 8.0, 9.0, 10.0])
    np.testing.assert_array_equal(ring.latest(2), [9.0, 10.0])
    np.testing.assert_array_equal(ring.latest(99), [7.0, 8.0, 9.0, 10.0])
