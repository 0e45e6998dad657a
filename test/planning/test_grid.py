"""Map model: classification, world <-> cell transforms, inflation, reachability."""
from __future__ import annotations

import dataclasses
import math
import warnings
from collections import deque
from decimal import Decimal

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from biastar_ms_ros.planning.grid import (MAX_ABS_ORIGIN_M, MAX_RESOLUTION_M, MIN_RESOLUTION_M,
                                          GridMap, cell_path_length, inflate, path_is_valid,
                                          step_allowed)


def make_grid(data, resolution=1.0, origin=(0.0, 0.0, 0.0)) -> GridMap:
    data = np.asarray(data, dtype=np.int8)
    return GridMap(width=data.shape[1], height=data.shape[0], resolution=resolution,
                   origin_x=origin[0], origin_y=origin[1], origin_yaw=origin[2], data=data)


def test_classification_threshold_and_unknown_policy():
    g = make_grid([[0, 64, 65, 100, -1]])
    assert g.occupied(65, True).tolist() == [[False, False, True, True, True]]
    assert g.occupied(65, False).tolist() == [[False, False, True, True, False]]
    assert g.occupied(50, False).tolist() == [[False, True, True, True, False]]
    assert g.counts() == {"free": 2, "occupied": 2, "unknown": 1}


@pytest.mark.parametrize("kwargs, match", [
    (dict(width=2, height=2, resolution=0.0), "resolution"),
    (dict(width=2, height=2, resolution=-1.0), "resolution"),
    (dict(width=2, height=2, resolution=float("nan")), "resolution"),
    (dict(width=0, height=2, resolution=1.0), "size"),
    (dict(width=2, height=2, resolution=1.0, origin_x=float("inf")), "origin_x"),
    (dict(width=2, height=2, resolution=1.0, data=np.zeros(3, np.int8)), "width\\*height"),
    (dict(width=2, height=1, resolution=1.0, data=np.array([0, 101])), "-1..100"),
    (dict(width=2, height=2, resolution=1e300), "outside the supported range"),
    (dict(width=2, height=2, resolution=1e-320), "outside the supported range"),
    (dict(width=2, height=2, resolution=MAX_RESOLUTION_M * 1.01), "outside the supported"),
    (dict(width=2, height=2, resolution=MIN_RESOLUTION_M * 0.99), "outside the supported"),
    (dict(width=2, height=2, resolution=1.0, origin_x=1e308), "origin_x 1e\\+308 m is beyond"),
    (dict(width=2, height=2, resolution=1.0, origin_y=-MAX_ABS_ORIGIN_M * 1.01), "origin_y"),
])
def test_bad_maps_are_rejected_with_a_reason(kwargs, match):
    with pytest.raises(ValueError, match=match):
        GridMap(**kwargs)


def test_supported_extremes_are_accepted():
    for res in (MIN_RESOLUTION_M, MAX_RESOLUTION_M):
        assert GridMap(width=2, height=2, resolution=res).resolution == res
    g = GridMap(width=2, height=2, resolution=1.0, origin_x=-MAX_ABS_ORIGIN_M,
                origin_y=MAX_ABS_ORIGIN_M)
    assert g.world_to_cell(-MAX_ABS_ORIGIN_M + 1.5, MAX_ABS_ORIGIN_M + 0.5) == (0, 1)


def test_map_is_immutable_and_owns_its_cells():
    cells = np.zeros((2, 3), dtype=np.int64)
    g = GridMap(width=3, height=2, resolution=1.0, data=cells)
    assert g.data.dtype == np.int8 and not g.data.flags.writeable
    cells[0, 0] = 100  # the caller's array is not the map's
    assert g.data[0, 0] == 0
    with pytest.raises(ValueError, match="read-only"):
        g.data[0, 0] = 100
    with pytest.raises(ValueError, match="read-only"):
        np.copyto(g.data, 100)
    for name, value in (("data", np.ones((2, 3), np.int8)), ("width", 4), ("origin_x", 1.0)):
        with pytest.raises(dataclasses.FrozenInstanceError):
            setattr(g, name, value)
    edited = dataclasses.replace(g, data=np.full((2, 3), 100, np.int8))
    assert (edited.data == 100).all() and (g.data == 0).all() and edited is not g
    assert edited != g and g == g  # identity equality (arrays do not compare as one bool)


def test_world_to_cell_honours_origin_and_resolution():
    g = make_grid(np.zeros((4, 5)), resolution=0.5, origin=(-1.0, 2.0, 0.0))
    assert g.world_to_cell(-1.0 + 0.01, 2.0 + 0.01) == (0, 0)
    assert g.world_to_cell(-1.0 + 4 * 0.5 + 0.1, 2.0 + 3 * 0.5 + 0.1) == (3, 4)
    assert g.cell_to_world(3, 4) == pytest.approx((-1.0 + 4.5 * 0.5, 2.0 + 3.5 * 0.5))
    # Outside points are reported, never wrapped or clipped.
    assert g.world_to_cell(-1.01, 2.1) is None
    assert g.world_to_cell(-1.0 + 2.5, 2.1) is None  # x == width edge
    assert g.world_to_cell(0.0, 4.0) is None         # y == height edge
    assert g.world_to_cell(float("nan"), 2.1) is None


def test_rotated_origin_round_trip():
    yaw = 1.0
    g = make_grid(np.zeros((10, 10)), resolution=0.1, origin=(2.0, 3.0, yaw))
    # The centre of cell (row 0, col 0) lies half a cell along both rotated grid axes.
    x, y = g.cell_to_world(0, 0)
    ex = 2.0 + 0.05 * math.cos(yaw) - 0.05 * math.sin(yaw)
    ey = 3.0 + 0.05 * math.sin(yaw) + 0.05 * math.cos(yaw)
    assert (x, y) == pytest.approx((ex, ey))
    # Moving along +col goes along the rotated x axis.
    x1, y1 = g.cell_to_world(0, 1)
    assert (x1 - x, y1 - y) == pytest.approx((0.1 * math.cos(yaw), 0.1 * math.sin(yaw)))
    cells = np.array([[r, c] for r in range(10) for c in range(10)])
    back, inside = g.world_to_cells(g.cells_to_world(cells))
    assert inside.all() and (back == cells).all()
    # The unrotated position of the far corner is outside this rotated map.
    assert g.world_to_cell(2.0 + 0.95, 3.0 + 0.05) is None


def brute_inflate(occ: np.ndarray, radius_cells: float) -> np.ndarray:
    out = np.zeros_like(occ)
    obs = np.argwhere(occ)
    for r in range(occ.shape[0]):
        for c in range(occ.shape[1]):
            if len(obs) and (((obs - [r, c]) ** 2).sum(1) <= radius_cells ** 2 + 1e-9).any():
                out[r, c] = True
    return out


@pytest.mark.parametrize("radius_m", [0.0, 0.05, 0.1, 0.15, 0.2, 0.35, 0.8])
def test_inflation_is_the_euclidean_disk(radius_m):
    rng = np.random.default_rng(7)
    data = np.where(rng.random((25, 30)) < 0.04, 100, 0)
    data[3, 4] = -1
    g = make_grid(data, resolution=0.05)
    ig = inflate(g, radius_m)
    assert (ig.blocked == brute_inflate(g.occupied(), radius_m / 0.05)).all()
    # The distance field agrees with the blocked mask.
    assert ((ig.distance_m <= radius_m + 1e-12) == ig.blocked).all()


def test_unknown_policy_controls_inflation():
    data = np.zeros((5, 5), np.int8)
    data[2, 2] = -1
    assert inflate(make_grid(data), 1.0).blocked.sum() == 5
    assert inflate(make_grid(data), 1.0, unknown_is_obstacle=False).blocked.sum() == 0


def test_invalid_radius():
    g = make_grid(np.zeros((2, 2)))
    for bad in (-0.1, float("nan"), float("inf")):
        with pytest.raises(ValueError, match="radius"):
            inflate(g, bad)


def test_no_obstacle_map_has_infinite_clearance():
    ig = inflate(make_grid(np.zeros((3, 3))), 0.5)
    assert not ig.blocked.any() and np.isinf(ig.distance_m).all()
    assert ig.labels.max() == 1


def test_step_rule_forbids_corner_cutting():
    blocked = np.zeros((3, 3), bool)
    blocked[0, 1] = True
    assert not step_allowed(blocked, (0, 0), (1, 1))   # side (0,1) blocked
    assert step_allowed(blocked, (1, 0), (2, 1))
    assert not step_allowed(blocked, (0, 0), (2, 2))   # not a neighbour
    assert not step_allowed(blocked, (0, 0), (0, 1))   # into an obstacle
    assert not step_allowed(blocked, (0, 0), (-1, 0))  # outside
    assert path_is_valid(blocked, np.array([[0, 0], [1, 0], [2, 1], [2, 2]]))
    assert not path_is_valid(blocked, np.array([[0, 0], [1, 1]]))
    assert cell_path_length(np.array([[0, 0], [1, 0], [2, 1]])) == pytest.approx(1 + math.sqrt(2))


def legal_move(blocked: np.ndarray, a, b) -> bool:
    """The movement rule written out for the tests (independent of grid.step_allowed): the
    8 neighbours, both cells free and inside, a diagonal needs both side cells free."""
    h, w = blocked.shape
    inside_free = [0 <= r < h and 0 <= c < w and not blocked[r, c] for r, c in (a, b)]
    (r0, c0), (r1, c1) = a, b
    if (r0, c0) == (r1, c1) or abs(r1 - r0) > 1 or abs(c1 - c0) > 1 or not all(inside_free):
        return False
    if r0 != r1 and c0 != c1:
        return not blocked[r0, c1] and not blocked[r1, c0]
    return True


def test_step_allowed_is_the_written_out_rule_on_every_pair():
    rng = np.random.default_rng(5)
    for _ in range(20):
        blocked = rng.random((5, 6)) < 0.35
        cells = [(r, c) for r in range(-1, 6) for c in range(-1, 7)]
        for a in cells:
            for b in cells:
                if abs(a[0] - b[0]) <= 2 and abs(a[1] - b[1]) <= 2:
                    assert step_allowed(blocked, a, b) == legal_move(blocked, a, b), (a, b)


def bfs_component(blocked: np.ndarray, start) -> set:
    seen = {start}
    q = deque([start])
    while q:
        r, c = q.popleft()
        for dr in (-1, 0, 1):
            for dc in (-1, 0, 1):
                n = (r + dr, c + dc)
                if n not in seen and legal_move(blocked, (r, c), n):
                    seen.add(n)
                    q.append(n)
    return seen


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 10_000), density=st.floats(0.1, 0.5))
def test_labels_match_8_connected_no_corner_cut_reachability(seed, density):
    rng = np.random.default_rng(seed)
    data = np.where(rng.random((12, 14)) < density, 100, 0)
    data[0, 0] = 0  # at least one free cell, so every draw checks something
    ig = inflate(make_grid(data), 0.0)
    free = np.argwhere(~ig.blocked)
    assert len(free) >= 1
    a = tuple(int(v) for v in free[rng.integers(len(free))])
    comp = bfs_component(ig.blocked, a)
    for cell in map(tuple, free):
        assert ig.reachable(a, cell) == (cell in comp)


def test_points_free_and_nearest_free():
    data = np.zeros((10, 10), np.int8)
    data[:, 5] = 100
    g = make_grid(data, resolution=0.1)
    ig = inflate(g, 0.1)  # columns 4..6 blocked
    assert ig.points_free(np.array([[0.05, 0.05], [0.55, 0.05], [-0.1, 0.0]])).tolist() == \
        [True, False, False]
    assert ig.nearest_free((5, 5), 0.1) is None
    assert ig.nearest_free((5, 5), 0.2) in {(5, 3), (5, 7)}
    right = ig.labels[5, 8]
    assert ig.nearest_free((5, 5), 0.2, label=right) == (5, 7)
    assert ig.nearest_free((5, 4), 0.15, label=right) is None


# ============================================================ half-open cells, decimal borders
def _dec(v) -> Decimal:
    return Decimal(repr(float(v)))


@pytest.mark.parametrize("resolution", [0.05, 0.1, 0.03, 0.025, 0.2, 0.07, 1.0])
@pytest.mark.parametrize("origin", [0.0, -10.0, -12.35, 3.7, -0.15])
def test_half_open_rule_at_every_decimal_border(resolution, origin):
    """The border between cells k-1 and k, at the decimal ``origin + k * resolution`` (what a
    user types, computed in exact decimal arithmetic and then read as a float), belongs to
    cell k; the far edge (k = size) is outside. With plain float division 1113 of 3591 far
    edges of such maps landed inside the map (0.15 / 0.05 = 2.9999999999999996)."""
    n = 120
    g = GridMap(width=n, height=n, resolution=resolution, origin_x=origin, origin_y=origin)
    borders = np.array([float(_dec(origin) + k * _dec(resolution)) for k in range(n + 1)])
    interior = np.full(n + 1, origin + 0.5 * resolution)  # the other coordinate: a cell centre
    for axis in (0, 1):  # x borders (columns), then y borders (rows)
        xy = np.column_stack([borders, interior] if axis == 0 else [interior, borders])
        cells, inside = g.world_to_cells(xy)
        assert inside[:n].all() and not inside[n]
        assert (cells[:n, 1 - axis] == np.arange(n)).all()
    # Just inside the far edges and just below each interior border (1e-9 m) stays below.
    below = borders[1:] - 1e-9
    cells, inside = g.world_to_cells(np.column_stack([below, interior[1:]]))
    assert inside.all() and (cells[:, 1] == np.arange(n)).all()


def test_three_cell_map_far_edge_is_outside():
    # The example of the issue: 3 cells at 0.05 m, x = 0.15 is the far edge.
    g = GridMap(width=3, height=1, resolution=0.05)
    assert g.world_to_cell(0.15, 0.01) is None
    assert g.world_to_cell(0.1, 0.01) == (0, 2)
    assert g.world_to_cell(0.15 - 1e-9, 0.01) == (0, 2)


def test_huge_and_non_finite_points_are_outside_without_warnings():
    g = GridMap(width=4, height=4, resolution=MIN_RESOLUTION_M, origin_x=-MAX_ABS_ORIGIN_M)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        for x, y in ((1e308, 0.0), (-1e308, 1e308), (math.inf, 0.0), (math.nan, 0.0)):
            assert g.world_to_cell(x, y) is None


# ============================================================ compiled collision check, clearance
@pytest.mark.parametrize("resolution, origin", [(0.05, (-12.35, -10.0, 0.0)), (0.1, (2.0, 3.0, 1.0)),
                                                (0.03, (0.0, 0.0, -2.5)), (1.0, (0.0, 0.0, 0.0))])
def test_points_free_is_world_to_cells_and_blocked(resolution, origin):
    # The compiled check against the definition: the cell world_to_cells gives, inside and free;
    # decimal borders, points just off them, far outside and non-finite points included.
    rng = np.random.default_rng(2)
    data = np.where(rng.random((40, 30)) < 0.3, 100, 0).astype(np.int8)
    g = make_grid(data, resolution, origin)
    ig = inflate(g, 0.0)
    k = np.arange(-2, 33)
    borders = g.grid_to_world(np.stack([np.repeat(np.arange(-2, 43), len(k)),
                                        np.tile(k, 45)], axis=1))
    pts = np.vstack([borders, borders + 1e-9, borders - 1e-9,
                     g.grid_to_world(rng.uniform(-3, 43, (3000, 2))),
                     [[np.nan, 0.0], [0.0, np.inf], [-np.inf, np.nan], [1e308, -1e308]]])
    cells, inside = g.world_to_cells(pts)
    expected = inside & ~ig.blocked[cells[:, 0], cells[:, 1]]
    assert ig.points_free(pts).tolist() == expected.tolist()
    assert expected.any() and (~expected).any()
    assert ig.points_free(np.zeros((0, 2))).shape == (0,)
    with pytest.raises(ValueError):
        ig.points_free(np.zeros((3, 3)))


@pytest.mark.parametrize("seed", range(6))
def test_local_clearance_equals_the_full_distance_transform(seed, monkeypatch):
    from scipy import ndimage

    from biastar_ms_ros.planning import grid as grid_mod

    # small tiles and margins, so windows grow and tiles meet on these small maps
    monkeypatch.setattr(grid_mod, "_CLEARANCE_TILE", 5)
    monkeypatch.setattr(grid_mod, "_CLEARANCE_MARGIN", 1)
    rng = np.random.default_rng(seed)
    h, w = int(rng.integers(1, 50)), int(rng.integers(1, 50))
    density = [0.0005, 0.01, 0.1, 0.5, 1.0, 0.002][seed]
    occ = rng.random((h, w)) < density
    if seed == 5:
        occ[:] = False
        occ[h - 1, w - 1] = True  # one far obstacle: windows grow up to the whole map
    cells = np.argwhere(np.ones((h, w), dtype=bool))
    got = grid_mod.local_clearance_cells(occ, cells).reshape(h, w)
    if not occ.any():
        assert np.isinf(got).all()
    else:
        assert np.array_equal(got, ndimage.distance_transform_edt(~occ))
    some = cells[rng.integers(len(cells), size=7)]  # a few scattered cells
    assert np.array_equal(grid_mod.local_clearance_cells(occ, some), got[some[:, 0], some[:, 1]])


def test_clearance_m_is_local_and_matches_distance_m():
    rng = np.random.default_rng(4)
    data = np.where(rng.random((60, 80)) < 0.02, 100, 0).astype(np.int8)
    g = make_grid(data, 0.05, (-1.0, 2.0, 0.3))
    pts = g.grid_to_world(rng.uniform(-2, 82, (500, 2)))
    local = inflate(g, 0.1)
    got = local.clearance_m(pts)
    assert local._distance_m is None  # the full field was not computed
    full = inflate(g, 0.1).distance_m  # the full-map transform, as before
    cells, inside = g.world_to_cells(pts)
    assert np.array_equal(got, np.where(inside, full[cells[:, 0], cells[:, 1]], 0.0))
    assert inside.any() and (~inside).any()


@pytest.mark.parametrize("seed", range(4))
def test_disk_dilation_equals_scipy_binary_dilation(seed):
    from scipy import ndimage

    from biastar_ms_ros.planning import grid as grid_mod

    rng = np.random.default_rng(seed)
    for radius in (1.0, 1.5, 2.0, 2.9999999, 3.0, 4.0, 4.2, 7.5, 10.0, 40.0):
        h, w = int(rng.integers(1, 70)), int(rng.integers(1, 70))
        occ = rng.random((h, w)) < [0.001, 0.02, 0.2, 0.6][seed]
        expected = ndimage.binary_dilation(occ, structure=grid_mod._disk(radius))
        assert np.array_equal(grid_mod.disk_dilation(occ, radius), expected), (radius, h, w)


@pytest.mark.parametrize("density", [0.0, 0.2, 0.4, 0.5, 0.6, 1.0])
def test_free_labels_equal_scipy_label(density):
    from scipy import ndimage

    from biastar_ms_ros.planning.grid import free_labels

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


def test_occupied_is_the_threshold_rule_on_every_value():
    data = np.tile(np.arange(-1, 101, dtype=np.int8), (3, 1))
    g = make_grid(data)
    for threshold in (-5, 0, 1, 50, 65, 99, 100, 101, 300):
        for unknown in (True, False):
            expected = (data >= threshold) | (unknown & (data < 0))
            assert np.array_equal(g.occupied(threshold, unknown), expected), (threshold, unknown)


@pytest.mark.parametrize("seed", range(5))
def test_min_clearance_is_the_minimum_of_the_full_distance_transform(seed):
    rng = np.random.default_rng(seed)
    h, w = int(rng.integers(1, 60)), int(rng.integers(1, 60))
    density = [0.0, 0.001, 0.01, 0.1, 0.5][seed]
    data = np.where(rng.random((h, w)) < density, 100, 0).astype(np.int8)
    g = make_grid(data, 0.05, (-1.0, 2.0, 0.3))
    full = inflate(g, 0.0).distance_m  # the full-map transform
    for n in (1, 3, 40, 400):
        rc = rng.uniform(0, 1, (n, 2)) * [h, w]
        pts = g.grid_to_world(rc)
        cells, inside = g.world_to_cells(pts)
        expected = np.where(inside, full[cells[:, 0], cells[:, 1]], 0.0).min()
        got = inflate(g, 0.0).min_clearance_m(pts)
        assert got == expected or (math.isinf(got) and math.isinf(expected)), (n, got, expected)
    outside = g.grid_to_world(np.array([[-1.0, -1.0], [0.5, 0.5]]))
    assert inflate(g, 0.0).min_clearance_m(outside) == 0.0
    assert inflate(g, 0.0).min_clearance_m(np.zeros((0, 2))) == math.inf
