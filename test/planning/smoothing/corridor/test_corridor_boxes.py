"""The corridor's boxes (planning/smoothing/corridor/boxes.py): free, overlapping, covering
the polyline, grown within the cap; bad input rejected before the kernel."""

from __future__ import annotations

import numpy as np
import pytest

from biastar_ms_ros.planning.polyline import densify_polyline
from biastar_ms_ros.planning.smoothing.corridor.boxes import corridor_boxes
from biastar_ms_ros.planning.smoothing.errors import CorridorError

from corridor_cases import in_box_rc


def test_boxes_are_free_overlap_and_cover_the_polyline():
    blocked = np.zeros((40, 40), bool)
    blocked[10:20, 12:30] = True
    blocked[30:36, 12:20] = True  # beside the diagonal, inside its bounding box
    pts = np.array([[5.5, 5.5], [5.5, 35.5], [35.5, 35.5], [22.5, 10.5], [35.5, 2.5]])
    boxes, joints, owner = corridor_boxes(blocked, pts, max_growth_cells=6)
    for r0, r1, c0, c1 in boxes:  # brute force: every cell of every box free
        assert not blocked[r0:r1 + 1, c0:c1 + 1].any()
    for a, b in zip(boxes[:-1], boxes[1:]):  # consecutive boxes share a cell
        assert max(a[0], b[0]) <= min(a[1], b[1]) and max(a[2], b[2]) <= min(a[3], b[3])
    # every point of the polyline is in the box of its stretch (start -> joint 0 -> ...)
    stretch = np.vstack((pts[:1], joints))
    for i, box in enumerate(boxes):
        dense = densify_polyline(stretch[i:i + 2], 0.05)
        assert in_box_rc(dense, box).all()
    assert np.allclose(joints[-1], pts[-1]) and list(owner) == sorted(owner)
    # the diagonal segment (35.5, 35.5) -> (22.5, 10.5) past the block needs several boxes
    assert np.count_nonzero(owner == 2) >= 2


def test_boxes_grow_within_the_cap():
    blocked = np.zeros((50, 50), bool)
    boxes, _, _ = corridor_boxes(blocked, np.array([[25.5, 25.5], [25.5, 30.5]]), max_growth_cells=3)
    assert boxes.tolist() == [[22, 28, 22, 33]]


@pytest.mark.parametrize("pts, why", [
    (np.array([[1.5, 1.5], [15.5, 1.5]]), "blocked cell"),  # crosses the wall
    (np.array([[1.5, 1.5], [99.5, 1.5]]), "outside"),
    (np.array([[1.5, 1.5], [np.nan, 1.5]]), "finite"),
    (np.array([[1.5, 1.5]]), "K >= 2"),
])
def test_bad_corridor_input_is_rejected_before_the_kernel(pts, why):
    blocked = np.zeros((20, 20), bool)
    blocked[10, :] = True
    with pytest.raises(CorridorError, match=why):
        corridor_boxes(blocked, pts)


def _merge_reference(boxes):
    """merge_boxes' rule in plain Python: drop a box while its two neighbours overlap."""
    def overlap(a, b):
        return max(a[0], b[0]) <= min(a[1], b[1]) and max(a[2], b[2]) <= min(a[3], b[3])

    out = []
    for b in boxes:
        while len(out) >= 2 and overlap(out[-2], b):
            out.pop()
        out.append(tuple(int(v) for v in b))
    return np.array(out, dtype=np.int64).reshape(-1, 4)


def test_compiled_merge_keeps_the_boxes_of_the_plain_rule():
    from biastar_ms_ros.planning.smoothing.corridor.pieces import merge_boxes

    rng = np.random.default_rng(9)
    for trial in range(30):
        n = int(rng.integers(0, 60))
        r0 = np.cumsum(rng.integers(-2, 3, n))
        c0 = np.cumsum(rng.integers(-2, 3, n))
        boxes = np.column_stack((r0, r0 + rng.integers(0, 4, n), c0, c0 + rng.integers(0, 4, n)))
        got = merge_boxes(boxes)
        want = _merge_reference(boxes)
        assert got.dtype == np.int64 and np.array_equal(got, want), trial
