"""Property-based fuzzing of the whole planning core (``Planner.plan``), no ROS.

Hypothesis draws small occupancy grids (free, occupied, sub-threshold and unknown cells,
rotated origins), resolutions, protection radii, kinematic limits and start / goal points
(inside, outside, in walls), and runs EVERY algorithm with EVERY smoother. Properties:

* the status is the one an independent oracle predicts (own inflation by a Euclidean
  distance transform, own flood fill): ``*_outside_map``, ``*_occupied``, ``no_path`` or
  ``ok``; a failure carries a message and no path;
* an ``ok`` result: the raw path starts in the start cell, ends in the goal cell, obeys the
  movement rule on free cells (and is optimal for ``astar``); the critical nodes are raw
  nodes in order with line of sight between neighbours; the trajectory starts and ends at
  rest on the start / goal cell centres, its samples (at most 0.45 cells apart, because the
  sample period is chosen so) never enter a blocked cell -- for the Bezier baseline
  collisions are reported, not repaired, so there the ``collision_free`` flag and message
  must say what the samples show; speed and acceleration stay within the limits; minimum
  snap has continuous position, velocity, acceleration and jerk (checked on the
  polynomial at every knot and by finite differences on a fine resample); no NaN anywhere.

The draws also explore the failure paths: now and then a wall (a full row or column)
between start and goal, a tolerance that moves an occupied start / goal (the oracle finds the
nearest free cells of the right component by brute force; ties are the planner's choice, any
tied cell is accepted), a time limit of 1 ns (``timeout`` wherever the rules allow a plan), a
cancel flag set before the call (``cancelled``) or during it (``ok`` or ``cancelled``), and
invalid input (a NaN coordinate, a negative tolerance: ``invalid_input``).

Examples per test: a small, derandomised number in CI; more (random) with
``BIASTAR_FUZZ_EXAMPLES=2000 bash scripts/test.sh test/planning/test_properties.py``.
"""
from __future__ import annotations

import math
import os
import threading
from collections import deque
from unittest import mock

import numpy as np
import pytest
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays
from scipy import ndimage

from chord_oracle import oracle_world_chords_free

from biastar_ms_ros.planning import planner as planner_mod
from biastar_ms_ros.planning.grid import GridMap, SQRT2
from biastar_ms_ros.planning.inflation import inflate
from biastar_ms_ros.planning.planner import ALGORITHMS, SMOOTHERS, STATUSES, Planner, PlannerConfig
from biastar_ms_ros.planning.smoothing.bezier import bezier_evaluate, bezier_samples_by_spacing
from biastar_ms_ros.planning.smoothing import smooth_safe
from biastar_ms_ros.planning.polyline import densify_polyline
from biastar_ms_ros.planning.trajectory import Limits
from biastar_ms_ros.planning.visibility import line_of_sight
from biastar_ms_ros.planning.warmup import warm_up

FUZZ_EXAMPLES = int(os.environ.get("BIASTAR_FUZZ_EXAMPLES", "0") or 0)
_COMMON = dict(deadline=None, print_blob=True,
               suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
settings.register_profile("biastar-ci", max_examples=40, derandomize=True, **_COMMON)
settings.register_profile("biastar-fuzz", max_examples=max(FUZZ_EXAMPLES, 1), **_COMMON)
#: Applied per test (never loaded globally, so other test files keep their own settings).
FUZZ = settings(settings.get_profile("biastar-fuzz" if FUZZ_EXAMPLES else "biastar-ci"))

OCCUPIED_THRESHOLD = 65


@pytest.fixture(scope="module", autouse=True)
def _kernels_compiled():
    """Compile (or load) the kernels of every algorithm x smoother before the first example.

    The scenarios' 5 s limits are for planning. In a process whose numba cache is empty (the
    bounds-checked pass of scripts/test_boundscheck.sh compiles into a fresh cache), the
    first plan would compile its kernels inside that limit and end in ``timeout`` on the
    first example only, which hypothesis reports as flaky. The node warms the same kernels
    at start-up (planning/warmup.py); test_warmup checks that no plan compiles after it."""
    warm_up([PlannerConfig(algorithm=a, smoother=s) for a in ALGORITHMS for s in SMOOTHERS])
#: The spacing (cells) at which the planner samples curves for its collision checks
#: (``Planner`` passes half a cell to ``smooth_safe``); the chords between samples are
#: checked exactly (planning/segments.py; here by test/chord_oracle.py).
CHORD_CHECK_CELLS = 0.5
#: Relative tolerance of the kinematic limits (exact maxima for minimum snap / stop-and-turn,
#: dense-grid maxima for the Bezier timing).
LIMIT_TOL = {"minimum_snap": 1e-6, "corridor": 1e-6, "none": 1e-9, "bezier": 1e-3}


# ============================================================================ scenarios
@st.composite
def scenarios(draw):
    h = draw(st.integers(3, 20))
    w = draw(st.integers(3, 20))
    data = draw(arrays(np.int8, (h, w), elements=st.sampled_from(
        [0] * 12 + [30, 64, 65, 100, 100, -1])))
    wall = draw(st.sampled_from([None] * 5 + ["row", "col"]))
    if wall == "row":  # a full wall: start and goal on either side are apart (no_path)
        data[draw(st.integers(1, h - 2)), :] = 100
    elif wall == "col":
        data[:, draw(st.integers(1, w - 2))] = 100
    res = draw(st.sampled_from([0.05, 0.1, 0.25, 1.0]))
    grid = GridMap(width=w, height=h, resolution=res,
                   origin_x=draw(st.sampled_from([0.0, -1.3, 2.05])),
                   origin_y=draw(st.sampled_from([0.0, 0.7, -4.0])),
                   origin_yaw=draw(st.sampled_from([0.0, 0.0, 0.4, -math.pi / 2])), data=data)
    radius_cells = draw(st.sampled_from([0.0, 0.0, 0.5, 1.0, 1.5, 2.0]))

    def point():
        # Grid coordinates (row_f, col_f), now and then one cell beyond the map; never
        # within 0.05 cells of a cell edge so the oracle's cell is unambiguous.
        outside = draw(st.sampled_from([False] * 11 + [True]))
        r = draw(st.sampled_from([-1, h]) if outside else st.integers(0, h - 1))
        c = draw(st.integers(-1, w) if outside else st.integers(0, w - 1))
        fr = draw(st.sampled_from([0.5, 0.5, 0.05, 0.95, 0.3]))
        fc = draw(st.sampled_from([0.5, 0.5, 0.05, 0.95, 0.7]))
        return (r, c), (r + fr, c + fc)

    start_cell, start_rc = point()
    goal_cell, goal_rc = point()
    if draw(st.sampled_from([False] * 11 + [True])):
        goal_cell, goal_rc = start_cell, start_rc  # start == goal now and then
    xy = grid.grid_to_world(np.array([start_rc, goal_rc]))
    start = [float(xy[0, 0]), float(xy[0, 1]), draw(st.sampled_from([0.0, 1.0, -2.5]))]
    goal = [float(xy[1, 0]), float(xy[1, 1]), draw(st.sampled_from([0.0, 0.5, 3.0]))]
    # Tolerance in cells (0 most of the time), then the unusual requests.
    tolerance_cells = draw(st.sampled_from([0.0] * 4 + [0.9, 1.0, 1.5, 2.3, 4.0]))
    invalid = draw(st.sampled_from([None] * 14 + ["nan_start", "nan_goal", "negative_tol"]))
    if invalid == "nan_start":
        start[draw(st.integers(0, 2))] = math.nan
    elif invalid == "nan_goal":
        goal[draw(st.integers(0, 1))] = math.nan
    return dict(
        grid=grid, radius_m=radius_cells * res, unknown_is_obstacle=draw(st.booleans()),
        start=tuple(start), goal=tuple(goal), start_cell=start_cell, goal_cell=goal_cell,
        tolerance_m=-0.5 if invalid == "negative_tol" else tolerance_cells * res,
        invalid=invalid,
        time_limit_s=draw(st.sampled_from([5.0] * 11 + [1e-9])),
        cancel=draw(st.sampled_from([None] * 11 + ["before", "during"])),
        v_max=draw(st.sampled_from([0.3, 0.5, 1.0, 2.0])),
        a_max=draw(st.sampled_from([0.5, 1.0, 3.0])),
    )


# ============================================================================ oracle
def oracle_blocked(grid: GridMap, radius_m: float, unknown_is_obstacle: bool) -> np.ndarray:
    """Obstacles (>= threshold, unknown per policy) plus every cell whose centre is within
    the radius of an obstacle centre (exact Euclidean distance transform; the same 1e-6
    relative tolerance as grid.inflate, because OccupancyGrid resolutions are float32)."""
    occ = grid.data >= OCCUPIED_THRESHOLD
    if unknown_is_obstacle:
        occ |= grid.data < 0
    if not occ.any():
        return occ
    dist = ndimage.distance_transform_edt(~occ)
    return dist <= (radius_m / grid.resolution) * (1 + 1e-6) + 1e-9


def connected(blocked: np.ndarray, a, b) -> bool:
    """Flood fill (4-neighbours = 8-neighbours without corner cutting) from a to b."""
    h, w = blocked.shape
    seen = np.zeros_like(blocked)
    seen[a] = True
    todo = deque([a])
    while todo:
        r, c = todo.popleft()
        if (r, c) == b:
            return True
        for nr, nc in ((r + 1, c), (r - 1, c), (r, c + 1), (r, c - 1)):
            if 0 <= nr < h and 0 <= nc < w and not blocked[nr, nc] and not seen[nr, nc]:
                seen[nr, nc] = True
                todo.append((nr, nc))
    return False


def component(blocked: np.ndarray, a) -> set:
    """Free cells 4-connected to the free cell ``a`` (flood fill)."""
    h, w = blocked.shape
    seen, todo = {a}, deque([a])
    while todo:
        r, c = todo.popleft()
        for n in ((r + 1, c), (r - 1, c), (r, c + 1), (r, c - 1)):
            if 0 <= n[0] < h and 0 <= n[1] < w and not blocked[n] and n not in seen:
                seen.add(n)
                todo.append(n)
    return seen


def nearest_cells(blocked: np.ndarray, cell, tol_cells: float, allowed: set | None) -> list:
    """Brute force: the free cells (of ``allowed`` when given) whose centres are nearest to
    ``cell``'s and at most ``tol_cells`` away; several when tied, [] when none."""
    if tol_cells <= 0:
        return []
    free = [tuple(c) for c in np.argwhere(~blocked)]
    cands = [(float((r - cell[0]) ** 2 + (c - cell[1]) ** 2), (r, c)) for r, c in free
             if allowed is None or (r, c) in allowed]
    cands = [(d2, c) for d2, c in cands if d2 <= tol_cells ** 2 + 1e-9]
    if not cands:
        return []
    best = min(d2 for d2, _ in cands)
    return [c for d2, c in cands if d2 <= best + 1e-9]


def expected_outcomes(sc: dict, blocked: np.ndarray) -> list[tuple]:
    """Every ``(status, start_cell, goal_cell)`` the endpoint rules allow (cells None for a
    failure): outside, occupied (moved within the tolerance into the other end's component;
    both occupied: the start to its nearest free cell, the goal into that cell's component),
    reachable or not. Ties between equally near cells give several outcomes."""
    h, w = blocked.shape
    cells = {}
    for name in ("start", "goal"):
        r, c = sc[f"{name}_cell"]
        if not (0 <= r < h and 0 <= c < w):
            return [(f"{name}_outside_map", None, None)]
        cells[name] = (int(r), int(c))
    s, g = cells["start"], cells["goal"]
    tol = max(sc["tolerance_m"], 0.0) / sc["grid"].resolution
    starts = [s]
    if blocked[s]:
        allowed = None if blocked[g] else component(blocked, g)
        starts = nearest_cells(blocked, s, tol, allowed)
        if not starts:
            return [("start_occupied", None, None)]
    out = []
    for s2 in starts:
        comp = component(blocked, s2)
        goals = nearest_cells(blocked, g, tol, comp) if blocked[g] else [g]
        if not goals:
            out.append(("goal_occupied", None, None))
        for g2 in goals:
            out.append(("ok", s2, g2) if g2 in comp else ("no_path", None, None))
    return out


def dijkstra_length(blocked: np.ndarray, a, b) -> float:
    """Optimal 8-connected length (cells) without corner cutting."""
    import heapq

    h, w = blocked.shape
    best = {a: 0.0}
    heap = [(0.0, a)]
    while heap:
        d, (r, c) = heapq.heappop(heap)
        if (r, c) == b:
            return d
        if d > best[(r, c)]:
            continue
        for dr in (-1, 0, 1):
            for dc in (-1, 0, 1):
                nr, nc = r + dr, c + dc
                if (dr, dc) == (0, 0) or not (0 <= nr < h and 0 <= nc < w) or blocked[nr, nc]:
                    continue
                if dr and dc and (blocked[r, nc] or blocked[nr, c]):
                    continue
                nd = d + (SQRT2 if dr and dc else 1.0)
                if nd < best.get((nr, nc), math.inf) - 1e-12:
                    best[(nr, nc)] = nd
                    heapq.heappush(heap, (nd, (nr, nc)))
    return math.inf


# ============================================================================ checks
def assert_no_nan(result) -> None:
    arrays_ = [result.raw, result.critical, result.smoothed]
    tr = result.trajectory
    if tr is not None:
        arrays_ += [tr.t, tr.x, tr.y, tr.vx, tr.vy, tr.ax, tr.ay, tr.jx, tr.jy, tr.heading]
    for a in arrays_:
        assert np.isfinite(np.asarray(a, float)).all(), "NaN/inf in the result"
    for k, v in result.metrics.items():
        if isinstance(v, (float, int, np.floating)) and not isinstance(v, bool):
            assert not math.isnan(float(v)), k


def assert_raw_path(result, blocked, sc, algorithm, s, g) -> None:
    cells = result.raw_cells
    assert result.start_cell == s and result.goal_cell == g
    assert tuple(cells[0]) == s and tuple(cells[-1]) == g
    assert not blocked[cells[:, 0], cells[:, 1]].any(), "raw path on a blocked cell"
    d = np.diff(cells, axis=0)
    if len(d):
        assert (np.abs(d).max(axis=1) == 1).all(), "raw step is not to a neighbour"
    diag = (d[:, 0] != 0) & (d[:, 1] != 0)
    a = cells[:-1][diag]
    assert not blocked[a[:, 0] + d[diag, 0], a[:, 1]].any(), "corner cut"
    assert not blocked[a[:, 0], a[:, 1] + d[diag, 1]].any(), "corner cut"
    grid = sc["grid"]
    assert np.allclose(result.raw, grid.cells_to_world(cells))
    length = float(np.hypot(*d.T).sum()) if len(d) else 0.0
    optimum = dijkstra_length(blocked, s, g)
    assert length >= optimum - 1e-9
    if algorithm == "astar":
        assert length == pytest.approx(optimum, abs=1e-9)


def assert_critical(result, blocked) -> None:
    crit = result.critical_cells
    assert tuple(crit[0]) == tuple(result.raw_cells[0])
    assert tuple(crit[-1]) == tuple(result.raw_cells[-1])
    for a, b in zip(crit[:-1], crit[1:]):
        assert line_of_sight(blocked, tuple(a), tuple(b)), f"critical segment {a}->{b} blocked"


def assert_trajectory(result, sc, smoother, inflated, smooth) -> None:
    grid, tr = sc["grid"], result.trajectory
    pos = tr.positions()
    res = grid.resolution
    # The published path: sampled by arc length along the trajectory's curve (issue 16),
    # from its first to its last sample, poses at most one cell apart, every chord free.
    path = result.smoothed[:, :2]
    assert np.allclose(path[[0, -1]], pos[[0, -1]], atol=1e-12)
    if len(path) > 1:
        assert np.hypot(*np.diff(path, axis=0).T).max() <= res * (1 + 1e-9)
        if smooth.polynomial is not None:  # exact times (elsewhere interpolated in arc length)
            assert_path_on_trajectory(path, result.smoothed_times_s, tr, sc["v_max"]
                                      * (1 + LIMIT_TOL[smoother]) + 1e-9)
        if smoother == "none":  # stop-and-turn moves along the critical polyline itself
            assert on_polyline(path, result.critical).max() <= 1e-9 * max(1.0, res)
        else:  # a smooth curve: near the chords between its samples
            assert on_polyline(path, densify_polyline(pos, 0.05 * res)).max() <= 0.1 * res
        if smoother != "bezier" or result.metrics["collision_free"]:
            # Every chord exactly free (no blocked cell's closed square touched; the
            # independent rational oracle): a controller drawing it stays out of obstacles
            # (sampled every half cell, a chord grazed a corner by 34 um: the case below).
            chords = oracle_world_chords_free(inflated.blocked, grid, path)
            assert chords.all(), f"published chords {np.nonzero(~chords)[0]} touch a blocked cell"
    # At rest on the start and goal cell centres.
    assert np.allclose(pos[0], grid.cells_to_world([result.start_cell])[0], atol=1e-9)
    assert np.allclose(pos[-1], grid.cells_to_world([result.goal_cell])[0], atol=1e-9)
    assert np.allclose(pos[0], result.critical[0], atol=1e-9)
    assert np.allclose(pos[-1], result.critical[-1], atol=1e-9)
    assert np.allclose(tr.velocities()[[0, -1]], 0.0, atol=1e-6 * sc["v_max"])
    if smooth.polynomial is not None or smoother == "bezier":
        # minimum snap and the eased Bezier also start and stop with zero acceleration
        assert np.allclose(tr.accelerations()[[0, -1]], 0.0, atol=1e-6 * sc["a_max"])
    # Limits (the sample spacing <= 0.45 cells follows from the speed limit).
    tol = LIMIT_TOL[smoother]
    v_lim, a_lim = sc["v_max"] * (1 + tol) + 1e-9, sc["a_max"] * (1 + tol) + 1e-9
    assert tr.speeds().max() <= v_lim
    assert np.hypot(tr.ax, tr.ay).max() <= a_lim
    assert result.metrics["max_speed"] <= v_lim
    assert result.metrics["max_acceleration"] <= a_lim
    if len(pos) > 1:
        assert np.hypot(*np.diff(pos, axis=0).T).max() <= 0.5 * res
    # Collisions: every sample of the trajectory in a free cell of the inflated map.
    free = inflated.points_free(pos)
    flag = result.metrics["collision_free"]
    if smoother == "bezier":  # reported, not repaired: the flag must tell the truth
        if not free.all():
            assert flag is False, "Bezier samples collide but the result says collision free"
            assert "NOT collision-free" in result.message and "collide" in result.message
        if flag is False:  # a blocked sample, or a blocked chord of the checked or published
            dense = bezier_evaluate(smooth.control_points, np.linspace(0.0, 1.0, 20001))
            found = ~inflated.points_free(np.vstack((dense, pos)))
            checked = bezier_samples_by_spacing(smooth.control_points, CHORD_CHECK_CELLS * res)
            blocked_chords = (not oracle_world_chords_free(inflated.blocked, grid, checked).all()
                              or not oracle_world_chords_free(inflated.blocked, grid, path).all())
            assert found.any() or blocked_chords, "flag says collision but none found"
    else:
        assert flag is True and free.all(), "smoothed trajectory enters a blocked cell"
    # Continuity: position and velocity Lipschitz on the samples (|dp| <= v dt, |dv| <= a dt).
    dt = np.diff(tr.t)
    if len(dt):
        assert (np.hypot(*np.diff(pos, axis=0).T) <= v_lim * dt + 1e-9).all()
        assert (np.hypot(*np.diff(tr.velocities(), axis=0).T) <= a_lim * dt + 1e-9).all()
    if smoother == "minimum_snap" and smooth.polynomial is not None:
        assert_min_snap_continuity(smooth.polynomial)


def assert_path_on_trajectory(path: np.ndarray, times_s: np.ndarray, tr, v_lim: float) -> None:
    """Each published pose lies on the trajectory's curve at its time: between the samples
    k and k + 1 around its time t, it is within ``v_lim * (t - t_k)`` of sample k and within
    ``v_lim * (t_{k+1} - t)`` of sample k + 1 (the curve cannot travel farther at that speed).
    Unlike a distance to the chords between samples, this holds at a stop-and-turn corner,
    where the curve's corner lies between two samples, off their chord."""
    times_s = np.asarray(times_s, dtype=float)
    assert times_s.shape == (len(path),)
    assert (np.diff(times_s) >= -1e-12).all(), "path times go backwards"
    t, pos = np.asarray(tr.t, dtype=float), tr.positions()
    assert times_s[0] >= t[0] - 1e-9 and times_s[-1] <= t[-1] + 1e-9
    k = np.clip(np.searchsorted(t, times_s, side="right") - 1, 0, max(len(t) - 2, 0))
    k1 = np.minimum(k + 1, len(t) - 1)
    slack = 1e-9 + 1e-9 * np.abs(pos).max(initial=1.0)
    before = np.hypot(*(path - pos[k]).T) <= v_lim * np.maximum(times_s - t[k], 0.0) + slack
    after = np.hypot(*(pos[k1] - path).T) <= v_lim * np.maximum(t[k1] - times_s, 0.0) + slack
    assert before.all() and after.all(), "a published pose is off the trajectory's curve"


def on_polyline(points: np.ndarray, polyline: np.ndarray) -> np.ndarray:
    """Distance of each point (N, 2) to a polyline (K, 2), brute force."""
    if len(polyline) == 1:
        return np.hypot(*(points - polyline[0]).T)
    a, b = polyline[:-1], polyline[1:]
    ab = b - a
    den = np.maximum(np.einsum("kd,kd->k", ab, ab), 1e-300)
    out = np.empty(len(points))
    for i, p in enumerate(points):
        t = np.clip(np.einsum("kd,kd->k", p - a, ab) / den, 0.0, 1.0)
        out[i] = np.hypot(*(a + t[:, None] * ab - p).T).min()
    return out


def assert_min_snap_continuity(poly) -> None:
    """Derivatives 0..3 equal on both sides of every knot, 1..3 zero at the ends, and a
    fine resample has bounded differences of velocity, acceleration and jerk."""
    s = poly.num_segments
    for r in range(4):
        left = poly.evaluate_segment(np.arange(s - 1), np.ones(s - 1), r)
        right = poly.evaluate_segment(np.arange(1, s), np.zeros(s - 1), r)
        t = np.linspace(0.0, poly.duration_s, 4001)
        scale = np.hypot(*poly.evaluate(t, r).T).max() + 1e-12
        assert np.abs(left - right).max(initial=0.0) <= 1e-6 * scale, f"derivative {r} jumps"
        if r:
            ends = poly.evaluate(np.array([0.0, poly.duration_s]), r)
            assert np.abs(ends).max() <= 1e-6 * scale, f"derivative {r} not 0 at the ends"
    t = np.linspace(0.0, poly.duration_s, 8001)
    dt = t[1] - t[0]
    for r in (1, 2, 3):
        # Mean value theorem; the dt * (next derivative) slack covers the peak of the
        # derivative falling between two samples.
        peak = np.hypot(*poly.evaluate(t, r + 1).T).max() \
            + dt * np.hypot(*poly.evaluate(t, r + 2).T).max()
        bound = peak * dt
        steps = np.hypot(*np.diff(poly.evaluate(t, r), axis=0).T)
        assert steps.max() <= bound * (1 + 1e-3) + 1e-12, f"derivative {r} not continuous"


def allowed_statuses(statuses: set[str], sc: dict) -> set[str]:
    """The statuses a plan may end with, given the oracle's endpoint ``statuses`` (several
    where a tie moves an end to one of equally near cells) and the scenario's budget.

    The occupied-endpoint checks need the prepared map, and the map preparation counts
    against the plan's budget (it polls it while the build runs on a helper thread), so a
    spent budget may stop a plan before or after those checks: every endpoint failure the
    oracle predicts stays possible, and so does the budget's status, ``timeout`` (the 1 ns
    limit), ``cancelled`` (cancel set before the call) or ``cancelled`` / ``ok`` (set during
    it: ``ok`` only where the oracle allows it)."""
    failures = statuses - {"ok"}
    stops = set()  # a 1 ns limit AND a cancel flag: either (the budget says 'cancelled', a
    if sc["time_limit_s"] < 1e-6:  # stage's own deadline check may come first)
        stops.add("timeout")
    if sc["cancel"] == "before":
        stops.add("cancelled")
    if stops:
        return failures | stops
    if sc["cancel"] == "during":
        return set(statuses) | {"cancelled"}
    return set(statuses)


# ============================================================================ the property
def plan_and_capture(sc: dict, algorithm: str, smoother: str):
    cfg = PlannerConfig(algorithm=algorithm, smoother=smoother, robot_radius_m=sc["radius_m"],
                        unknown_is_obstacle=sc["unknown_is_obstacle"], max_velocity=sc["v_max"],
                        max_acceleration=sc["a_max"], time_limit_s=sc["time_limit_s"],
                        sample_period_s=0.45 * sc["grid"].resolution / sc["v_max"])
    captured = []
    real = planner_mod.smooth_safe

    def spy(*args, **kwargs):
        captured.append(real(*args, **kwargs))
        return captured[-1]

    cancel = None
    if sc["cancel"] == "before":
        cancel = threading.Event()
        cancel.set()
    elif sc["cancel"] == "during":  # true from the third poll on
        polls = []

        def cancel():
            polls.append(1)
            return len(polls) >= 3

    with mock.patch.object(planner_mod, "smooth_safe", spy):
        result = Planner(cfg).plan(sc["grid"], sc["start"], sc["goal"], cancel=cancel,
                                   tolerance_m=sc["tolerance_m"])
    return result, (captured[0] if captured else None)


@pytest.mark.parametrize("smoother", SMOOTHERS)
@pytest.mark.parametrize("algorithm", ALGORITHMS)
@FUZZ
@given(sc=scenarios())
def test_plan_is_a_documented_failure_or_a_safe_valid_path(sc, algorithm, smoother):
    assert_plan_property(sc, algorithm, smoother)


def _l_corridor_case(tie: bool = False, **overrides) -> dict:
    """A 6 x 6 map of 1 m cells, free only along row 0 and column 0 (an L); ``tie``: free
    only at (0, 0) and (0, 2)."""
    data = np.zeros((6, 6), np.int8)
    data[1:, 1:] = 100
    if tie:
        data[:] = 100
        data[0, [0, 2]] = 0
    grid = GridMap(width=6, height=6, resolution=1.0, origin_x=0.0, origin_y=0.0,
                   origin_yaw=0.0, data=data)
    sc = dict(grid=grid, radius_m=0.0, unknown_is_obstacle=True, tolerance_m=0.0,
              invalid=None, time_limit_s=5.0, cancel=None, v_max=0.5, a_max=1.0)
    sc.update(overrides)
    for name in ("start", "goal"):
        xy = grid.cells_to_world([sc[f"{name}_cell"]])[0]
        sc[name] = (float(xy[0]), float(xy[1]), 0.0)
    return sc


#: Cases the fuzzing found where the property's own oracles were wrong (issue 25 item 7):
#: a tie moves the occupied start (0, 1) to (0, 0) (the goal (2, 0) then moves within the
#: 2.3-cell tolerance: ``ok``) or to (0, 2) (too far: ``goal_occupied``), under a 1 ns limit
#: and a cancel set before the call; a stop-and-turn corner between two samples, 0.15 cells
#: off their chord (v 0.3 m/s, a 3 m/s^2).
REGRESSION_CASES = {
    "tie_1ns_limit": dict(start_cell=(0, 1), goal_cell=(2, 0), tolerance_m=2.3,
                          time_limit_s=1e-9, tie=True),
    "tie_cancel_before": dict(start_cell=(0, 1), goal_cell=(2, 0), tolerance_m=2.3,
                              cancel="before", tie=True),
    "tie_cancel_during": dict(start_cell=(0, 1), goal_cell=(2, 0), tolerance_m=2.3,
                              cancel="during", tie=True),
    "stop_and_turn_corner": dict(start_cell=(2, 0), goal_cell=(0, 1), v_max=0.3, a_max=3.0),
    # found by the 2000-example run: a 1 ns limit AND cancel before the call ('balanced'
    # said 'cancelled' in its landmark set-up where the oracle allowed only 'timeout')
    "1ns_limit_and_cancel_before": dict(start_cell=(0, 0), goal_cell=(0, 0),
                                        time_limit_s=1e-9, cancel="before"),
}


@pytest.mark.parametrize("smoother", SMOOTHERS)
@pytest.mark.parametrize("case", sorted(REGRESSION_CASES))
def test_property_oracles_on_the_cases_fuzzing_found(case, smoother):
    sc = _l_corridor_case(**REGRESSION_CASES[case])
    if "tie" in REGRESSION_CASES[case]:
        oracle = expected_outcomes(sc, oracle_blocked(sc["grid"], 0.0, True))
        assert {o[0] for o in oracle} == {"ok", "goal_occupied"}  # the tie is there
    assert_plan_property(sc, "astar", smoother)
    if case == "1ns_limit_and_cancel_before":
        assert_plan_property(sc, "balanced", smoother)


def _grazing_corner_case() -> dict:
    """A 500-example run's find: the Bezier baseline's path, sampled every half cell, passes
    34 um inside the corner of the one occupied cell (5, 5) between two samples (radius 0)."""
    data = np.zeros((10, 13), np.int8)
    data[5, 5] = 65
    grid = GridMap(width=13, height=10, resolution=0.05, origin_x=0.0, origin_y=0.0,
                   origin_yaw=0.0, data=data)
    return dict(grid=grid, radius_m=0.0, unknown_is_obstacle=False, start=(0.025, 0.475, 0.0),
                goal=(0.525, 0.075, 0.0), start_cell=(9, 0), goal_cell=(1, 10), tolerance_m=0.0,
                invalid=None, time_limit_s=5.0, cancel=None, v_max=0.3, a_max=0.5)


def test_property_on_a_chord_grazing_an_obstacle_corner():
    """The grazing case under the property (every published chord exactly free)."""
    sc = _grazing_corner_case()
    for smoother in SMOOTHERS:
        assert_plan_property(sc, "bidirectional", smoother)


@pytest.mark.parametrize("path_cells", [1.0, 2.0, 4.0])
@pytest.mark.parametrize("smoother", SMOOTHERS)
def test_published_chords_are_exactly_free_where_sampled_checks_pass(smoother, path_cells):
    """The grazing case's critical nodes smoothed with poses up to 1, 2, 4 cells apart: every
    published chord is exactly free (the oracle), and so is the check that found the graze:
    the same curve at the same spacing, its chords checked every half cell as before, has a
    chord through the obstacle's corner for the Bezier baseline at one cell (so a sampled
    check in smooth_safe fails this test)."""
    sc = _grazing_corner_case()
    grid = sc["grid"]
    res = grid.resolution
    inflated = inflate(grid, 0.0, OCCUPIED_THRESHOLD, False)
    result, _ = plan_and_capture(sc, "bidirectional", "none")  # its critical nodes
    lim = Limits(sc["v_max"], sc["a_max"])
    sm = smooth_safe(result.critical, lim, inflated.points_free, 0.5 * res, method=smoother,
                     path_spacing_m=path_cells * res, inflated=inflated)
    chords = oracle_world_chords_free(inflated.blocked, grid, sm.path)
    if sm.collision_free:
        assert chords.all(), np.nonzero(~chords)[0]
    else:  # (the Bezier baseline reports, never repairs)
        assert smoother == "bezier" and ("collide" in sm.message or "touch" in sm.message)
    if smoother == "bezier" and path_cells == 1.0:
        # the graze is real: the sampled check (every half cell) passes a blocked chord
        sampled = smooth_safe(result.critical, lim, inflated.points_free, 0.5 * res,
                              method=smoother, path_spacing_m=path_cells * res)  # no grid
        assert inflated.points_free(densify_polyline(sampled.path, 0.5 * res)).all()
        assert not oracle_world_chords_free(inflated.blocked, grid, sampled.path).all()


def _event(name: str) -> None:
    try:
        event(name)
    except Exception:  # noqa: BLE001 - outside a hypothesis test (the regression cases)
        pass


def assert_plan_property(sc: dict, algorithm: str, smoother: str) -> None:
    """The property of the module docstring for one scenario."""
    blocked = oracle_blocked(sc["grid"], sc["radius_m"], sc["unknown_is_obstacle"])
    inflated = inflate(sc["grid"], sc["radius_m"], OCCUPIED_THRESHOLD, sc["unknown_is_obstacle"])
    assert np.array_equal(inflated.blocked, blocked)
    result, smooth = plan_and_capture(sc, algorithm, smoother)
    assert result.status in STATUSES
    _event(result.status)
    outcomes = expected_outcomes(sc, blocked)
    statuses = {o[0] for o in outcomes}
    if sc["invalid"]:
        assert result.status == "invalid_input", result.message
    else:
        allowed = allowed_statuses(statuses, sc)
        assert result.status in allowed, (result.status, allowed, outcomes, result.message)
    assert_no_nan(result)
    if not result.ok:
        assert result.message
        assert len(result.smoothed) == 0 and result.trajectory is None
        if result.status not in ("timeout", "cancelled"):  # those may keep finished stages
            assert len(result.raw) == 0
        return
    assert ("ok", result.start_cell, result.goal_cell) in outcomes, (result.start_cell,
                                                                    result.goal_cell, outcomes)
    if result.start_cell != tuple(sc["start_cell"]) or result.goal_cell != tuple(sc["goal_cell"]):
        _event("endpoint moved within the tolerance")
    assert_raw_path(result, blocked, sc, algorithm, result.start_cell, result.goal_cell)
    assert_critical(result, blocked)
    assert smooth is not None
    assert_trajectory(result, sc, smoother, inflated, smooth)
    if smooth.fallback:  # a fallback is said, not hidden
        assert result.smoother_info["fallback"] == smooth.fallback
        assert smooth.fallback in result.message


# ============================================================================ smoother contract
@pytest.mark.parametrize("method", ["minimum_snap", "bezier", "none"])
def test_collision_free_flag_covers_every_returned_sample(method):
    """``SmoothResult.collision_free`` must hold for the samples handed out, not only for
    the smoother's own check samples: an obstacle the size of a speck, placed on one
    returned sample and between the check samples, must be found (regression: minimum
    snap returned that sample and said collision free; the node published it)."""
    pts = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 0.8]])
    lim, spacing, period = Limits(0.5, 1.0), 0.05, 0.07
    clear = smooth_safe(pts, lim, lambda xy: np.ones(len(xy), bool), spacing, method=method,
                        sample_period_s=period)
    if method == "minimum_snap":
        checked = clear.polynomial.sample_by_spacing(spacing)[0]
    elif method == "bezier":
        checked = bezier_samples_by_spacing(clear.control_points, spacing)
    else:
        checked = densify_polyline(pts, spacing)
    samples = clear.trajectory.positions()[1:-1]
    gap = np.min(np.linalg.norm(samples[:, None] - checked[None], axis=2), axis=1)
    speck, radius = samples[int(np.argmax(gap))], 0.5 * float(gap.max())
    assert radius > 1e-6

    def is_free(xy):
        return np.linalg.norm(np.asarray(xy, float).reshape(-1, 2) - speck, axis=1) > radius

    sm = smooth_safe(pts, lim, is_free, spacing, method=method, sample_period_s=period)
    # The flag is the truth about the returned samples, both ways.
    assert sm.collision_free == bool(is_free(sm.trajectory.positions()).all())
    if method in ("bezier", "none"):  # no repair: the speck lies on a returned sample
        assert not sm.collision_free
