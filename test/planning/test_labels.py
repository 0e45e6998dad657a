"""Labels (planning/labels.py): the compiled 4-connected labelling against scipy."""
from __future__ import annotations

import numpy as np
import pytest
from scipy import ndimage

from biastar_ms_ros.planning.labels import free_labels


@pytest.mark.parametrize("density", [0.0, 0.2, 0.4, 0.5, 0.6, 1.0])
def test_free_labels_equal_scipy_label(density):
    rng = np.random.default_rng(int(density * 10))
    for h, w in ((1, 1), (1, 40), (40, 1), (37, 53), (64, 64)):
        blocked = rng.random((h, w)) < density
        expected, _ = ndimage.label(~blocked)
        got = free_labels(blocked)
        assert got.dtype == np.int32 and np.array_equal(got, expected), (h, w)
    checker = (np.indices((30, 31)).sum(axis=0) % 2).astype(bool)  # most labels possible
    for b in (checker, ~checker):
        assert np.array_equal(free_labels(b), ndimage.label(~b)[0])
    spiral = np.ones((25, 25), dtype=bool)  # one long winding component, many unions
    spiral[1:-1:2, 1:-1] = False
    spiral[2:-1:4, -2] = spiral[4:-1:4, 1] = False
    assert np.array_equal(free_labels(spiral), ndimage.label(~spiral)[0])
    buf = np.full((64, 64), 7, dtype=np.int32)
    blocked = rng.random((64, 64)) < 0.5
    assert free_labels(blocked, out=buf) is buf
    assert np.array_equal(buf, ndimage.label(~blocked)[0])
