"""Speed section: time per stage and per expansion against the peers, by map size.

Two tables, both measured in this run next to nano-astar (C++ A*, a peer of
``requirements-bench.txt``; the columns say "not installed" when it is missing):

* the search alone on the long Moving AI queries (top decile by optimal length, up to
  :data:`MOVINGAI_QUERIES` per map), best of 3 per query for every side: our A* and the
  paper's optimized BiA* against nano-astar with its octile heuristic (the peer as the
  peers section runs it) and with its Euclidean one (the paper's h, so the same expansions
  as our A*: the time per expansion compares like with like);
* the default pipeline (optimized BiA*, ``paper`` critical nodes, minimum snap; radius
  0.2 m, v = a = 0.5) per stage on long pairs (> 15 m) of the ROS maps, depot resampled to
  3 cm cells and a seeded 1500 x 1500 office map at 3 cm, with nano-astar's A* on the same
  inflated grid and cells; then the ``balanced`` preset's landmark set-up on the office map.
"""
from __future__ import annotations

import math
import time
from typing import Any

import numpy as np
from scipy import ndimage

from .. import io as map_io
from ..planning.grid import GridMap
from ..planning.inflation import inflate
from .sampling import sample_free_pairs
from ..planning.planner import Planner, PlannerConfig
from ..planning.search import SearchGrid, landmark_distances, search
from ..planning.warmup import warm_up
from .common import BenchContext, Section, md_table

KEY = "speed"
TITLE = "Speed: time per stage and per expansion against the peers"
#: Long Moving AI queries per map (top decile by optimal length, evenly spaced).
MOVINGAI_QUERIES = 12
#: Long pairs (> 15 m) per map of the pipeline table.
PIPELINE_PAIRS = 12


def office_map(n: int, resolution: float = 0.03, seed: int = 0) -> GridMap:
    """A seeded n x n office floor: 5 m rooms, 0.15 m walls with 1 m doors (one to the right
    and one down per room, so every room is reachable), random desks (0.6-1.6 m) inside."""
    rng = np.random.default_rng(seed)
    data = np.zeros((n, n), dtype=np.int8)
    room = int(round(5.0 / resolution))
    wall = max(1, int(round(0.15 / resolution)))
    door = int(round(1.0 / resolution))
    for r0 in range(0, n, room):
        data[r0:r0 + wall, :] = 100
    for c0 in range(0, n, room):
        data[:, c0:c0 + wall] = 100
    for r0 in range(0, n, room):
        for c0 in range(0, n, room):
            dr = r0 + wall + int(rng.integers(0, max(1, room - wall - door)))
            dc = c0 + wall + int(rng.integers(0, max(1, room - wall - door)))
            if c0 + room < n:  # door in the wall to the right
                data[dr:dr + door, c0 + room:c0 + room + wall] = 0
            if r0 + room < n:  # door in the wall below
                data[r0 + room:r0 + room + wall, dc:dc + door] = 0
            for _ in range(int(rng.integers(1, 4))):  # desks
                h, w = (int(x / resolution) for x in rng.uniform(0.6, 1.6, 2))
                rr = r0 + wall + int(rng.integers(door // 2, max(door // 2 + 1, room - h - door)))
                cc = c0 + wall + int(rng.integers(door // 2, max(door // 2 + 1, room - w - door)))
                data[rr:rr + h, cc:cc + w] = 100
    data[:wall, :] = data[-wall:, :] = 100
    data[:, :wall] = data[:, -wall:] = 100
    return GridMap(width=n, height=n, resolution=resolution, data=data)


def resampled(grid: GridMap, resolution: float) -> GridMap:
    """``grid`` at another cell size (nearest neighbour), same origin."""
    data = ndimage.zoom(np.asarray(grid.data), grid.resolution / resolution, order=0)
    return GridMap(width=data.shape[1], height=data.shape[0], resolution=resolution,
                   origin_x=grid.origin_x, origin_y=grid.origin_y, origin_yaw=grid.origin_yaw,
                   data=data)


def _nano() -> Any:
    try:
        import nano_astar
        return nano_astar
    except ImportError:
        return None


def _best(fn, repeats: int = 3) -> tuple[float, Any]:
    best, out = math.inf, None
    for _ in range(repeats):
        t = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t)
    return best, out


def _med(v: list[float]) -> float:
    return float(np.median(v)) if v else math.nan


def search_table(ctx: BenchContext, nano: Any) -> str:
    folder = ctx.maps_dir / "movingai" if ctx.maps_dir is not None else None
    if folder is None or not folder.is_dir():
        return "No Moving AI maps: search table skipped.\n"
    names = ["arena"] if ctx.quick else ["arena", "ht_chantry", "lak303d", "Berlin_0_256",
                                         "random512-10-0", "maze512-1-0"]
    rows = []
    for name in names:
        grid = map_io.load_movingai_map(folder / f"{name}.map")
        scen = map_io.load_movingai_scen(folder / f"{name}.map.scen")
        blocked = np.asarray(grid.data) != 0
        sg = SearchGrid.from_blocked(blocked)
        u8 = np.ascontiguousarray(blocked.astype(np.uint8))
        long = sorted(scen, key=lambda s: s.optimal)[-max(1, len(scen) // 10):]
        n = 3 if ctx.quick else MOVINGAI_QUERIES
        picks = [long[i] for i in sorted({int(x) for x in np.linspace(0, len(long) - 1, n)})]
        acc: dict[str, list[float]] = {k: [] for k in ("astar", "opt", "oct", "euc", "exp_a",
                                                       "exp_o")}
        for s in picks:
            ta, ra = _best(lambda: search(sg, s.start_cell, s.goal_cell, algorithm="astar"))
            to, ro = _best(lambda: search(sg, s.start_cell, s.goal_cell))
            acc["astar"].append(ta)
            acc["opt"].append(to)
            acc["exp_a"].append(ra.expanded)
            acc["exp_o"].append(ro.expanded)
            if nano is not None:
                for key, h in (("oct", "octile"), ("euc", "euclidean")):
                    t, p = _best(lambda: nano.astar(u8, s.start_cell, s.goal_cell, heuristic=h,
                                                    diagonal=True))
                    if p is not None and abs(p[1] - ra.length_cells) < 1e-6 * max(1.0, p[1]):
                        acc[key].append(t)
        ms = {k: _med(v) * 1e3 for k, v in acc.items() if k.startswith(("a", "o", "e")) and
              not k.startswith("exp")}
        ns_a = sum(acc["astar"]) / max(1.0, sum(acc["exp_a"])) * 1e9
        ns_o = sum(acc["opt"]) / max(1.0, sum(acc["exp_o"])) * 1e9
        ratio_oct = ms["astar"] / ms["oct"] if acc["oct"] else math.nan
        ratio_euc = ms["astar"] / ms["euc"] if acc["euc"] else math.nan
        rows.append([name, f"{grid.width} x {grid.height}", len(picks), ms["astar"],
                     int(_med(acc["exp_a"])), round(ns_a), ms["opt"], int(_med(acc["exp_o"])),
                     round(ns_o),
                     ms["oct"] if acc["oct"] else "not installed",
                     ms["euc"] if acc["euc"] else "not installed", ratio_oct, ratio_euc])
    return md_table(["map", "cells", "queries", "A* ms", "A* expanded", "A* ns/exp",
                     "optimized ms", "optimized expanded", "optimized ns/exp",
                     "nano-astar octile ms", "nano-astar euclidean ms", "A* / octile",
                     "A* / euclidean"], rows)


def pipeline_table(ctx: BenchContext, nano: Any) -> tuple[str, GridMap | None]:
    maps: list[tuple[str, GridMap]] = []
    ros = ctx.maps_dir / "ros" if ctx.maps_dir is not None else None
    if ros is not None and ros.is_dir():
        maps.append(("tb3_sandbox", map_io.load_map_server_yaml(ros / "tb3_sandbox.yaml")))
        if not ctx.quick:
            depot = map_io.load_map_server_yaml(ros / "depot.yaml")
            maps += [("depot", depot), ("depot at 3 cm", resampled(depot, 0.03))]
    office = None if ctx.quick else office_map(1500)
    if office is not None:
        maps.append(("office 1500 x 1500 at 3 cm", office))
    cfg = PlannerConfig(robot_radius_m=0.2, max_velocity=0.5, max_acceleration=0.5)
    rows = []
    for name, grid in maps:
        planner = Planner(cfg)
        inflated = planner.prepare(grid)
        u8 = np.ascontiguousarray(inflated.blocked.astype(np.uint8))
        pairs = sample_free_pairs(inflated, 2 if ctx.quick else PIPELINE_PAIRS, ctx.seed,
                                  1.0 if ctx.quick else 15.0)
        acc: dict[str, list[float]] = {k: [] for k in ("search", "critical", "smooth", "total",
                                                       "nano", "sc", "tot")}
        for start, goal in pairs:
            r = planner.plan(grid, start, goal)
            if not r.ok:
                continue
            for k in ("search", "critical", "smooth", "total"):
                acc[k].append(r.times_ms.get(k, 0.0))
            if nano is not None:
                t, p = _best(lambda: nano.astar(u8, r.start_cell, r.goal_cell,
                                                heuristic="octile", diagonal=True), 1)
                if p is not None:
                    acc["nano"].append(t * 1e3)
                    acc["sc"].append((r.times_ms["search"] + r.times_ms["critical"]) / (t * 1e3))
                    acc["tot"].append(r.times_ms["total"] / (t * 1e3))
        if not acc["total"]:  # no (long enough) pair on this map: said in the text
            continue
        p90 = float(np.percentile(acc["total"], 90))
        rows.append([name, f"{grid.width} x {grid.height}", len(acc["total"]),
                     _med(acc["search"]), _med(acc["critical"]), _med(acc["smooth"]),
                     _med(acc["total"]), p90,
                     _med(acc["nano"]) if acc["nano"] else "not installed",
                     _med(acc["sc"]), _med(acc["tot"])])
    table = md_table(["map", "cells", "pairs", "search ms", "critical ms", "smooth ms",
                      "total ms", "total p90 ms", "nano-astar A* ms",
                      "(search + critical) / nano-astar", "total / nano-astar"], rows)
    return table, office


def landmark_setup_times(blocked: np.ndarray, repeats: int, landmarks: int = 4) -> list[float]:
    """Seconds of ``landmark_distances(sg, landmarks)`` (the balanced preset's per-map
    set-up) on a fresh SearchGrid of ``blocked``, ``repeats`` times."""
    times = []
    for _ in range(repeats):
        sg = SearchGrid.from_blocked(blocked)
        t = time.perf_counter()
        landmark_distances(sg, landmarks)
        times.append(time.perf_counter() - t)
    return times


def landmark_line(office: GridMap | None) -> str:
    if office is None:
        return ""
    inflated = inflate(office, 0.2)
    times = landmark_setup_times(inflated.blocked, 2)
    return (f"`balanced` preset, landmark set-up on the 1500 x 1500 office map (4 landmarks, "
            f"5 compiled Dijkstras over {int((~inflated.blocked).sum())} free cells): "
            f"best of 2 **{min(times):.2f} s**.\n")


def run(ctx: BenchContext) -> list[Section]:
    warm = warm_up()
    nano = _nano()
    peer = (f"nano-astar {getattr(nano, '__version__', '?')}" if nano is not None
            else "nano-astar not installed")
    lines = [f"All kernels warmed up first ({warm:.2f} s: compiled or loaded from numba's "
             f"cache, see docs/performance.md); {peer}. Times in ms, medians over the queries; "
             "each Moving AI query is the best of 3 runs on each side. The machine was shared "
             "with other jobs: compare the ratios.", "",
             "### Search, long Moving AI queries", "", search_table(ctx, nano),
             "### Whole pipeline per stage, long pairs (> 15 m; 1 m in quick mode)", "",
             "tb3_sandbox has no free pair more than 15 m apart in its largest region, so it is"
             " left out of the full run. The targets of issue 12: (search + critical) / nano-astar <= 0.2, total / "
             "nano-astar <= 0.5, total p90 <= 50 ms.", ""]
    table, office = pipeline_table(ctx, nano)
    lines += [table, landmark_line(office)]
    return [Section(KEY, TITLE, "\n".join(lines))]
