"""Costmap mode against occupancy mode: what each algorithm and preset does with the costs.

``python -m biastar_ms_ros.bench --only costmaps`` writes the section into
``docs/results.md``; ``python benchmarks/bench_costmap.py targets`` prints the same tables
with issue 22's targets checked.

Maps: the shared ROS maps (``../shared/maps/ros``, robot radius 0.2 m) and a seeded
warehouse at 3 cm (:func:`warehouse_map`: 1674 x 1006 cells, racks, aisles and pallets).
Each map is planned in both modes on the same seeded start/goal pairs
(:func:`~biastar_ms_ros.planning.grid.sample_free_pairs`; at least 2 m apart on the ROS
maps, 10 m on the warehouse): ``occupancy`` (the map inflated by the radius) and
``costmap`` (its Nav2-style costmap, :func:`~biastar_ms_ros.planning.costmap.inflate_to_costmap`:
inscribed 0.2 m, inflation 0.55 m, scaling 3, ``lethal_cost`` 99, ``cost_weight`` 2).

Per plan (full pipeline, minimum snap): the raw path's cost (its length in occupancy mode,
its weighted cost in costmap mode) over A*'s on the same pair and mode (A* is optimal for
either), the expansions over A*'s, the clearance along the smoothed path (distance from
its samples to the nearest obstacle cell centre of the map itself, metres: median and
minimum per plan) and the plan time.  The landmark set-up is paid by a first plan that is
not counted (its time is reported apart).  Tables give medians over the pairs (and the
worst cost ratio).
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Sequence

import numpy as np
from scipy import ndimage

from ..planning.costmap import inflate_to_costmap
from ..io import load_map_server_yaml
from ..planning.grid import GridMap
from ..planning.inflation import inflate
from .sampling import sample_free_pairs
from ..planning.planner import (BOUNDED_OCCUPANCY_PRESET, BOUNDED_PRESET, COSTMAP_DEFAULT,
                                Planner, PlannerConfig)
from .common import BenchContext, Section, fmt, md_table, median

KEY = "costmaps"
TITLE = "Costmaps: the costs against the paths, per algorithm and mode"

RADIUS_M = 0.2
#: Configurations (``PlannerConfig.algorithm``) in both modes; ``auto`` only in costmap
#: mode (in occupancy mode it is ``optimized``).
CONFIGS = ("astar", "optimized", "balanced", "bounded", "auto")
#: Issue 22's targets.
T1_COST_MEDIAN, T1_COST_WORST, T1_EXPANSIONS, T1_CLEARANCE = 1.05, 1.15, 0.25, 0.95
PAIRS, QUICK_PAIRS = 20, 3


def warehouse_map(width: int = 1674, height: int = 1006, resolution: float = 0.03,
                  seed: int = 0) -> GridMap:
    """A seeded warehouse (``width`` x ``height`` cells at ``resolution`` m): a border wall,
    rows of racks (0.9 m deep, 4-8 m long) with 2.4 m aisles and cross aisles, and pallets
    (0.8-1.2 m boxes) dropped into about a third of the aisle bays."""
    rng = np.random.default_rng(seed)
    data = np.zeros((height, width), np.int8)
    data[0, :] = data[-1, :] = data[:, 0] = data[:, -1] = 100
    cell = lambda m: max(1, int(round(m / resolution)))  # noqa: E731
    depth, aisle, margin = cell(0.9), cell(2.4), cell(1.5)
    r = margin
    while r + depth < height - margin:
        c = margin
        while c < width - margin:
            length = cell(rng.uniform(4.0, 8.0))
            data[r:r + depth, c:min(c + length, width - margin)] = 100
            c += length + cell(rng.uniform(1.5, 3.0))  # a cross aisle
        r += depth + aisle
    for _ in range(int(width * height * resolution ** 2 / 25)):  # one pallet per 25 m^2
        s = cell(rng.uniform(0.8, 1.2))
        pr, pc = int(rng.integers(1, height - s - 1)), int(rng.integers(1, width - s - 1))
        if rng.random() < 0.35:
            data[pr:pr + s, pc:pc + s] = 100
    return GridMap(width=width, height=height, resolution=resolution, data=data)


@dataclass
class MapRun:
    """Records of one map: ``records[mode][config]`` = one dict per pair (``None`` where
    the plan failed), ``setup_ms[mode][config]`` = the uncounted first plan's landmark
    set-up (ms)."""

    name: str
    size: tuple[int, int]
    resolution: float
    n_pairs: int
    records: dict[str, dict[str, list[dict[str, float] | None]]] = field(default_factory=dict)
    setup_ms: dict[str, dict[str, float]] = field(default_factory=dict)
    figure_case: dict[str, Any] = field(default_factory=dict)


def changed_costmap(costmap: GridMap, i: int, seed: int, keep: list) -> GridMap:
    """``costmap`` with a lethal block of 0.6 m (at least 2 cells) at the ``i``-th seeded place
    clear of the cells ``(row, col)`` in ``keep`` (e.g. the start and goal of the next plan),
    as a new map: the block of a previous call is not in it. A live costmap's update, for the
    latency benchmarks (``benchmarks/bench_costmap.py``, ``benchmarks/bench_node_latency.py``)."""
    rng = np.random.default_rng((seed, i))
    side = max(2, int(round(0.6 / costmap.resolution)))
    data = np.array(costmap.data)
    for _ in range(100):
        r = int(rng.integers(1, costmap.height - side - 1))
        c = int(rng.integers(1, costmap.width - side - 1))
        if all(not (r - side <= kr < r + 2 * side and c - side <= kc < c + 2 * side)
               for kr, kc in keep):
            data[r:r + side, c:c + side] = 100
            break
    return GridMap(width=costmap.width, height=costmap.height, resolution=costmap.resolution,
                   origin_x=costmap.origin_x, origin_y=costmap.origin_y, data=data,
                   frame_id=costmap.frame_id)


def clearance_along(dist_m: np.ndarray, grid: GridMap, pts: np.ndarray) -> np.ndarray:
    """Distance (m) to the nearest obstacle cell centre at each point (0 outside the map)."""
    cells, inside = grid.world_to_cells(pts)
    return np.where(inside, dist_m[cells[:, 0], cells[:, 1]], 0.0)


def run_map(name: str, grid: GridMap, n_pairs: int, seed: int, min_distance_m: float,
            keep_paths: bool = False) -> MapRun:
    """Plan ``n_pairs`` seeded pairs on ``grid`` in both modes with every configuration;
    ``keep_paths``: keep the costmap and the costmap-mode smoothed paths (for the figure)."""
    pairs = sample_free_pairs(inflate(grid, RADIUS_M), n_pairs, seed,
                              min_distance_m=min_distance_m)
    dist_m = ndimage.distance_transform_edt(~(grid.data >= 65)) * grid.resolution
    costmap = inflate_to_costmap(grid, RADIUS_M)
    out = MapRun(name, (grid.width, grid.height), grid.resolution, len(pairs))
    for mode, g in (("occupancy", grid), ("costmap", costmap)):
        out.records[mode], out.setup_ms[mode] = {}, {}
        for algorithm in CONFIGS:
            if mode == "occupancy" and algorithm == "auto":
                continue
            planner = Planner(PlannerConfig(map_kind=mode, robot_radius_m=RADIUS_M,
                                            algorithm=algorithm))
            planner.prepare(g)
            recs: list[dict[str, float] | None] = []
            if pairs:  # the landmark set-up, not counted below
                first = planner.plan(g, pairs[0][0], pairs[0][1])
                out.setup_ms[mode][algorithm] = float(first.times_ms.get("landmarks", 0.0))
            for i, (start, goal) in enumerate(pairs):
                res = planner.plan(g, start, goal)
                if not res.ok:
                    recs.append(None)
                    continue
                clr = clearance_along(dist_m, grid, res.smoothed[:, :2])
                recs.append(dict(cost=float(res.metrics["raw_cost"]),
                                 expanded=float(res.metrics["expanded"]),
                                 clr_median=float(np.median(clr)), clr_min=float(clr.min()),
                                 total_ms=float(res.times_ms["total"]),
                                 search_ms=float(res.times_ms.get("search", math.nan))))
                if keep_paths and mode == "costmap":
                    out.figure_case["costmap"] = costmap
                    out.figure_case.setdefault("pairs", {})[i] = (start, goal)
                    out.figure_case.setdefault(i, {})[algorithm] = res.smoothed[:, :2].copy()
            out.records[mode][algorithm] = recs
    return out


def summarise(run: MapRun, mode: str, algorithm: str) -> dict[str, float]:
    """Medians over the pairs both this configuration and A* planned: cost / A*'s (and the
    worst), expansions / A*'s, clearance median and minimum (m), plan and search time (ms)."""
    recs = run.records[mode].get(algorithm, [])
    ref = run.records[mode]["astar"]
    both = [(r, a) for r, a in zip(recs, ref) if r is not None and a is not None]
    ratio = [r["cost"] / a["cost"] for r, a in both if a["cost"] > 0]
    return dict(ok=sum(r is not None for r in recs), n=len(recs),
                cost=median(ratio), cost_worst=max(ratio) if ratio else math.nan,
                expansions=median(r["expanded"] / a["expanded"] for r, a in both
                                  if a["expanded"] > 0),
                clr_median=median(r["clr_median"] for r, _a in both),
                clr_min=median(r["clr_min"] for r, _a in both),
                total_ms=median(r["total_ms"] for r, _a in both),
                search_ms=median(r["search_ms"] for r, _a in both))


def targets(run: MapRun) -> list[tuple[str, bool, str]]:
    """Issue 22's targets 1 and 2 on one map: (target, met, numbers)."""
    b = summarise(run, "costmap", "bounded")
    a = summarise(run, "costmap", "astar")
    d_cost = summarise(run, "costmap", "auto")
    d_occ = summarise(run, "occupancy", "optimized")
    clr = b["clr_median"] / a["clr_median"] if a["clr_median"] > 0 else math.nan
    return [
        ("1 bounded: cost / A* median <= 1.05", b["cost"] <= T1_COST_MEDIAN, fmt(b["cost"], 4)),
        ("1 bounded: cost / A* worst <= 1.15", b["cost_worst"] <= T1_COST_WORST,
         fmt(b["cost_worst"], 4)),
        ("1 bounded: expansions / A* median <= 0.25", b["expansions"] <= T1_EXPANSIONS,
         fmt(b["expansions"], 3)),
        ("1 bounded: median clearance >= 0.95 x A*'s (costmap mode)", clr >= T1_CLEARANCE,
         f"{fmt(b['clr_median'], 3)} m / {fmt(a['clr_median'], 3)} m = {fmt(clr, 3)}"),
        ("2 default: costmap-mode median clearance > occupancy mode's",
         d_cost["clr_median"] > d_occ["clr_median"],
         f"{fmt(d_cost['clr_median'], 3)} m vs {fmt(d_occ['clr_median'], 3)} m"),
    ]


def default_maps(maps_dir: Path | None, quick: bool) -> list[tuple[str, GridMap, float]]:
    """(name, map, minimum pair distance m): the shared ROS maps (big enough to hold pairs),
    then the warehouse (a smaller one in quick mode)."""
    out = []
    folder = None if maps_dir is None else Path(maps_dir) / "ros"
    if folder is not None and folder.is_dir():
        for yaml in sorted(folder.glob("*.yaml")):
            grid = load_map_server_yaml(yaml)
            if (inflate(grid, RADIUS_M).labels > 0).sum() >= 1000:
                out.append((yaml.stem, grid, 2.0))
            if quick:
                break
    if quick:
        out.append(("warehouse 400 x 300 at 3 cm", warehouse_map(400, 300), 4.0))
    else:
        out.append(("warehouse 1674 x 1006 at 3 cm", warehouse_map(), 10.0))
    return out


def run_all(maps_dir: Path | None, quick: bool = False, n_pairs: int | None = None,
            seed: int = 0, progress: bool = False) -> list[MapRun]:
    """Every map of :func:`default_maps`; the figure pair is kept on the last (warehouse)."""
    maps = default_maps(maps_dir, quick)
    n = n_pairs or (QUICK_PAIRS if quick else PAIRS)
    runs = []
    for i, (name, grid, mind) in enumerate(maps):
        t = time.perf_counter()
        runs.append(run_map(name, grid, n, seed, mind, keep_paths=i == len(maps) - 1))
        if progress:
            print(f"  {name}: {time.perf_counter() - t:.0f} s", flush=True)
    return runs


def map_table(run: MapRun) -> str:
    """Markdown: one row per configuration and mode."""
    rows = []
    for mode in ("occupancy", "costmap"):
        for algorithm in CONFIGS:
            if algorithm not in run.records[mode]:
                continue
            s = summarise(run, mode, algorithm)
            setup = run.setup_ms[mode].get(algorithm, 0.0)
            rows.append([f"`{algorithm}`", mode, f"{s['ok']}/{s['n']}", fmt(s["cost"], 4),
                         fmt(s["cost_worst"], 4), fmt(s["expansions"], 3),
                         fmt(s["clr_median"], 3), fmt(s["clr_min"], 3), fmt(s["search_ms"], 1),
                         fmt(s["total_ms"], 1), fmt(setup, 0) if setup else ""])
    return md_table(["configuration", "mode", "ok", "cost / A* (median)", "cost / A* (worst)",
                     "expansions / A*", "clearance median m", "clearance min m", "search ms",
                     "plan ms", "landmark set-up ms"], rows, ["l", "l"] + ["r"] * 9)


def targets_table(runs: Sequence[MapRun]) -> str:
    rows = []
    for run in runs:
        for what, met, numbers in targets(run):
            rows.append([run.name, what, numbers, "yes" if met else "**no**"])
    return md_table(["map", "target", "measured", "met"], rows, ["l", "l", "r", "r"])


def figure(run: MapRun, path: Path) -> Path | None:
    """One pair on the costmap (darker = costlier, black = lethal / inscribed) with the
    smoothed paths of A*, the default (``auto``), ``bounded`` and the paper's ``optimized``:
    the pair where ``optimized`` pays the most over A*'s cost (where the costs matter)."""
    kept = run.figure_case
    if "costmap" not in kept:
        return None
    recs, ref = run.records["costmap"]["optimized"], run.records["costmap"]["astar"]
    ratios = {i: r["cost"] / a["cost"] for i, (r, a) in enumerate(zip(recs, ref))
              if r is not None and a is not None and i in kept and a["cost"] > 0}
    if not ratios:
        return None
    pick = max(ratios, key=ratios.get)
    case = dict(kept[pick], costmap=kept["costmap"], pair=kept["pairs"][pick])
    from ..plotting import _pyplot

    plt = _pyplot()
    cm: GridMap = case["costmap"]
    img = np.asarray(cm.data, float)
    img[img < 0] = 50
    fig, ax = plt.subplots(figsize=(9, 9 * cm.height / cm.width + 0.8))
    x0, y0 = cm.origin_x, cm.origin_y
    ext = (x0, x0 + cm.width * cm.resolution, y0, y0 + cm.height * cm.resolution)
    ax.imshow(img, origin="lower", cmap="Greys", vmin=0, vmax=100, extent=ext,
              interpolation="nearest")
    styles = {"astar": ("A* (cost-optimal)", "tab:blue", "-"),
              "auto": ("default (auto: weighted A*, w = 1.5)", "tab:green", "--"),
              "bounded": ("bounded (costmap: w = 1.05, 8 landmarks, octile, theta)", "tab:red",
                          ":"),
              "optimized": ("the paper's optimized", "tab:orange", "-.")}
    for key, (label, color, ls) in styles.items():
        if key in case:
            p = case[key]
            ax.plot(p[:, 0], p[:, 1], ls, color=color, lw=1.8, label=label)
    (sx, sy, _), (gx, gy, _) = case["pair"]
    ax.plot([sx], [sy], "o", color="k")
    ax.plot([gx], [gy], "*", color="k", ms=12)
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_title(f"{run.name}: costmap mode, smoothed paths (the paper's optimized: "
                 f"{ratios[pick]:.2f} x A*'s cost)", fontsize=10)
    ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.08), ncol=2, fontsize=8,
              frameon=False)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return path


def body(runs: Sequence[MapRun], fig: Path | None = None, ctx: BenchContext | None = None,
         elapsed_s: float = 0.0) -> str:
    parts = [
        "Both modes on the same seeded pairs per map (full pipeline, minimum snap). "
        "`cost / A*` = the raw path's cost over A*'s on the same pair and mode (its length "
        "in occupancy mode, its weighted cost `L (m[u] + m[v]) / 2` in costmap mode; A* is "
        "optimal in both), `expansions / A*` likewise; clearance = distance from the "
        "smoothed path's samples to the nearest obstacle cell centre of the map itself "
        "(median along the path, and its minimum), medians over the pairs. Costmaps: "
        "`inflate_to_costmap` (inscribed 0.2 m, inflation 0.55 m, scaling 3), "
        "`lethal_cost` 99, `cost_weight` 2. `auto` (the default) is the paper's "
        "`optimized` in occupancy mode and weighted A* "
        f"(w = {COSTMAP_DEFAULT['weight']}, no set-up) in costmap mode; `bounded` is "
        f"weighted A* (w = {BOUNDED_PRESET['weight']}) over {BOUNDED_PRESET['landmarks']} "
        "landmarks (octile base h) with the `theta` critical nodes in costmap mode (raw cost "
        "<= w x optimal) and jump point search over "
        f"{BOUNDED_OCCUPANCY_PRESET['landmarks']} landmarks with `theta` in occupancy mode "
        "(raw path optimal; the bounds and their oracle tests: `planning/planner.py`, "
        "`test/planning/search/test_bounded.py`, `test_jps.py`). The landmark set-up is paid by an "
        "uncounted first plan (last column). Times were taken on a loaded 2-core machine "
        f"(several jobs at once): compare them within a table only. Run time {elapsed_s:.0f} s.",
        "",
        "Why two cost-aware configurations: the default must not depend on a per-map "
        "set-up, because Nav2 republishes its global costmap every second and landmarks "
        "are exact distances of one costmap (K Dijkstra passes over the map, see the set-up "
        "column); weighted A* without landmarks respects the costs (clearance) at a small "
        "share of A*'s expansions on the larger maps, but on a small map full of inflation "
        "(tb3_sandbox) the Euclidean h is far below the weighted distance and it expands "
        "most of what A* does. `bounded` buys the expansions target with the landmarks, "
        "which know the costs. A republished costmap keeps them: identical content keeps "
        "its preparation, and a small change shares the tables of the previous map when no "
        "cost went down, else those of the cell-wise minimum of both maps, set up once "
        "(still admissible and consistent, so the w bound holds: proof in "
        "`planning/search/landmarks.py`, oracle test "
        "`test/planning/search/test_landmark_borrow.py`).",
        "",
        "### Targets (issue 22: 1 = the cost-aware configuration, 2 = the default)",
        "",
        targets_table(runs),
    ]
    for run in runs:
        parts += ["", f"### {run.name} ({run.size[0]} x {run.size[1]} cells at "
                      f"{run.resolution:g} m, {run.n_pairs} pairs)", "", map_table(run)]
    if fig is not None:
        alt = "one pair on the warehouse costmap: A*, the default and bounded"
        parts += ["", ctx.link(fig, alt) if ctx is not None else f"![{alt}]({fig})"]
    return "\n".join(parts)


def run(ctx: BenchContext) -> list[Section]:
    """The ``costmaps`` section of ``docs/results.md`` (hook of :mod:`.__main__`)."""
    t = time.perf_counter()
    runs = run_all(ctx.maps_dir, quick=ctx.quick, seed=ctx.seed)
    elapsed = time.perf_counter() - t
    ctx.data[KEY] = runs
    fig = figure(runs[-1], ctx.figure("costmap_paths.png"))
    return [Section(KEY, TITLE, body(runs, fig, ctx, elapsed), [fig] if fig else [])]


__all__ = ["CONFIGS", "KEY", "MapRun", "TITLE", "body", "figure", "run", "run_all",
           "run_map", "summarise", "targets", "warehouse_map"]
