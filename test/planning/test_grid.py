"""Map model: classification, world <-> cell transforms, the movement rule and the
reachability it gives (inflation, clearance and labels have their own test files)."""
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

from biastar_ms_ros.planning.grid import GridMap, MAX_ABS_ORIGIN_M, MAX_RESOLUTION_M, MIN_RESOLUTION_M, path_is_valid, step_allowed
from biastar_ms_ros.planning.inflation import inflate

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


def test_occupied_is_the_threshold_rule_on_every_value():
    data = np.tile(np.arange(-1, 101, dtype=np.int8), (3, 1))
    g = make_grid(data)
    for threshold in (-5, 0, 1, 50, 65, 99, 100, 101, 300):
        for unknown in (True, False):
            expected = (data >= threshold) | (unknown & (data < 0))
            assert np.array_equal(g.occupied(threshold, unknown), expected), (threshold, unknown)


@pytest.mark.parametrize("yaw", [0.0, 0.3, -2.0])
def test_world_to_cell_is_world_to_cells_of_one_point(yaw):
    """The scalar path (the planner's endpoint check) decides every point as the array one,
    on the borders too (points a rounding away from a cell edge), and None for inf / NaN."""
    rng = np.random.default_rng(3)
    grid = GridMap(width=37, height=23, resolution=0.05, origin_x=-1.3, origin_y=0.7,
                   origin_yaw=yaw)
    rc = np.vstack((rng.uniform(-2, 40, (400, 2)),  # inside and outside
                    rng.integers(-1, 40, (300, 2)) + rng.choice([0.0, 1e-12, -1e-12, 1e-9],
                                                                (300, 2))))  # cell edges
    pts = grid.grid_to_world(rc)
    cells, inside = grid.world_to_cells(pts)
    for (x, y), cell, ok in zip(pts, cells, inside):
        assert grid.world_to_cell(x, y) == (tuple(int(v) for v in cell) if ok else None)
    for bad in ((np.inf, 0.0), (0.0, -np.inf), (np.nan, 1.0), (1e308, 1e308)):
        assert grid.world_to_cell(*bad) is None


@pytest.mark.parametrize("yaw", [0.0, 0.3, -2.0, math.pi])
def test_compiled_cells_to_world_equals_grid_to_world_of_the_centres(yaw):
    """cells_to_world (one compiled pass) gives grid_to_world(cells + 0.5), bit for bit:
    int and float cells, rotated maps, origins at the limits, 0, 1 and 3000 cells, cells
    outside the map and huge ones."""
    rng = np.random.default_rng(9)
    for ox, oy, res in ((-1.3, 0.7, 0.05), (MAX_ABS_ORIGIN_M, -MAX_ABS_ORIGIN_M, 0.031),
                        (0.0, 0.0, MIN_RESOLUTION_M), (12.5, -3.25, MAX_RESOLUTION_M)):
        grid = GridMap(width=37, height=23, resolution=res, origin_x=ox, origin_y=oy,
                       origin_yaw=yaw)
        for cells in (rng.integers(-5, 40, (3000, 2)), rng.integers(0, 23, (1, 2)),
                      np.zeros((0, 2), np.int64), rng.uniform(-1e9, 1e9, (50, 2)),
                      np.array([[0, 0], [22, 36], [2 ** 40, -2 ** 40]])):
            got = grid.cells_to_world(cells)
            want = grid.grid_to_world(np.asarray(cells, dtype=float).reshape(-1, 2) + 0.5)
            assert got.shape == want.shape and got.dtype == np.float64
            np.testing.assert_array_equal(got, want)
        assert grid.cell_to_world(3, 4) == tuple(float(v) for v in grid.grid_to_world(
            np.array([[3.5, 4.5]]))[0])
