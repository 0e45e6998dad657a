"""Costmap mode: how fast a new costmap is accepted, and what it does to the paths.

Part 1 (``accept``): a seeded 1674 x 1006 costmap (random obstacles inflated by
:func:`inflate_to_costmap`), republished N times with changing obstacles as Nav2 does;
each time it is converted from an ``OccupancyGrid`` message (what the node's map callback
does) and prepared by the planner (blocked mask, multipliers, labels, search grid).
Prints median / max milliseconds per accepted grid for ``costmap`` and ``occupancy``
mode. Target: <= 50 ms in costmap mode.

Part 2 (``compare``): on the shared ROS maps (``../shared/maps/ros``), the same seeded
start/goal pairs planned in ``occupancy`` mode (radius 0.2 m) and in ``costmap`` mode on
the map's Nav2-style costmap (inscribed radius 0.2 m, inflation radius 0.55 m, cost
scaling factor 3.0, lethal_cost 99, cost_weight 2.0): per mode the median over pairs of
the median and of the minimum clearance along the smoothed path (distance to the nearest
obstacle of the map_server map, metres), the smoothed length and the planning time.

Part 3 (``targets``): issue 22's targets 1 and 2, through
:mod:`biastar_ms_ros.bench.costmaps` (the ``costmaps`` section of docs/results.md): every
configuration (astar, optimized, balanced, bounded, auto) in both modes on the ROS maps
and a seeded 1674 x 1006 warehouse at 3 cm; cost / A*'s optimum, expansions / A*'s,
clearance, time; then the target table (exit status 1 when one is missed).

Part 4 (``tails``): issue 22's target 3 in occupancy mode, through
:mod:`biastar_ms_ros.bench.study` (A*, balanced, bounded on the long half of every shared
Moving AI map): critical (theta) length / A* + theta's, median and worst, and expansions /
A*'s, against 1 %, 5 % and 10 %.

Part 5 (``latency``, not in ``all``): issue 22's target 4 in-process (no node, no DDS): a
seeded 1500 x 1500 warehouse costmap at 3 cm, ``optimized``, ``GridBased`` (``auto`` +
``distance: coarse`` + ``theta``) and ``bounded`` (``--algorithm`` picks others: ``auto``,
``GridBased_euclidean``), ``--goals`` plans (the
first 3 not counted) on one map object, then with the costmap "republished" before every
goal (a new ``GridMap`` of the same content, as each Nav2 message is), then republished
with a small local change (a 0.6 m lethal block moving to a seeded place): median / p90 ms
of prepare + plan, and the statuses.

Part 6 (``heuristics``, not in ``all``): the search's heuristics on the costmap of
``benchmarks/bench_nav2.py`` (its 20 seeded 10+ m goals, the first 3 not counted) with
weighted A* (w = 1.5): the Euclidean h (``auto``), ``distance: coarse``, 8 landmarks and
both; thread CPU ms of ``search()`` (the second of two rounds), expansions, cost / auto's;
then cost / A*'s optimum over ``--pairs`` seeded goals on that costmap and on the 1500 x 1500
warehouse of part 5.

    python benchmarks/bench_costmap.py [accept|compare|targets|tails|latency|heuristics|all] [--pairs 30] [--repeat 20]
"""
from __future__ import annotations

import argparse
import os
import statistics
import sys
import time
from pathlib import Path

import numpy as np
from scipy import ndimage

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from biastar_ms_ros.planning.costmap import inflate_to_costmap  # noqa: E402
from biastar_ms_ros.planning.grid import GridMap  # noqa: E402
from biastar_ms_ros.planning.inflation import inflate  # noqa: E402
from biastar_ms_ros.bench.costmaps import changed_costmap  # noqa: E402
from biastar_ms_ros.bench.sampling import sample_free_pairs  # noqa: E402
from biastar_ms_ros.io import load_map_server_yaml  # noqa: E402
from biastar_ms_ros.planning.planner import Planner, PlannerConfig  # noqa: E402

MAPS = Path(os.environ.get("BIASTAR_SHARED_MAPS", REPO.parent / "shared" / "maps")) / "ros"
RADIUS_M = 0.2


def accept(repeat: int, seed: int) -> None:
    from biastar_ms_ros.ros import messages as conv

    rng = np.random.default_rng(seed)
    h, w = 1006, 1674
    base = np.zeros((h, w), np.int8)
    base[rng.random((h, w)) < 0.01] = 100
    grid0 = GridMap(width=w, height=h, resolution=0.05, data=base)
    costmap0 = inflate_to_costmap(grid0, RADIUS_M)
    msgs = []
    for i in range(repeat):  # a moving obstacle block, as a rolling costmap would change
        data = np.array(costmap0.data)
        r, c = (37 * i) % (h - 20), (53 * i) % (w - 20)
        data[r:r + 20, c:c + 20] = 100
        msgs.append(conv.grid_map_to_occupancy_grid(GridMap(
            width=w, height=h, resolution=0.05, data=data)))
    for kind in ("costmap", "occupancy"):
        planner = Planner(PlannerConfig(map_kind=kind, robot_radius_m=RADIUS_M))
        times = []
        for msg in msgs:
            t0 = time.perf_counter()
            grid = conv.occupancy_grid_to_grid_map(msg)
            planner.prepare(grid)
            times.append((time.perf_counter() - t0) * 1e3)
        warm = times[1:] or times
        print(f"accept {w} x {h} in {kind} mode (message -> GridMap -> prepared), "
              f"{len(warm)} grids after the first: min {min(warm):.1f} ms, median "
              f"{statistics.median(warm):.1f} ms, max {max(warm):.1f} ms (first {times[0]:.1f} ms)"
              + ("; target <= 50 ms: " + ("met" if statistics.median(warm) <= 50 else "NOT met")
                 if kind == "costmap" else ""))


def clearance_along(dist_m: np.ndarray, grid: GridMap, pts: np.ndarray) -> np.ndarray:
    cells, inside = grid.world_to_cells(pts)
    return np.where(inside, dist_m[cells[:, 0], cells[:, 1]], 0.0)


def compare(n_pairs: int, seed: int, algorithm: str) -> int:
    if not MAPS.is_dir():
        print(f"shared maps not found at {MAPS}")
        return 2
    header = (f"{'map':<12} {'mode':<10} {'ok':>5} {'median clr m':>13} {'min clr m':>10} "
              f"{'length m':>9} {'plan ms':>8} {'raw med clr':>12}")
    print(f"algorithm {algorithm}, {n_pairs} seeded pairs per map (seed {seed})")
    print(header)
    worse = []
    for yaml in sorted(MAPS.glob("*.yaml")):
        grid = load_map_server_yaml(yaml)
        inflated = inflate(grid, RADIUS_M)
        if (inflated.labels > 0).sum() < 100:
            continue
        pairs = sample_free_pairs(inflated, n_pairs, seed, min_distance_m=2.0)
        if not pairs:
            continue
        obstacles = grid.data >= 65
        dist_m = ndimage.distance_transform_edt(~obstacles) * grid.resolution
        costmap = inflate_to_costmap(grid, RADIUS_M)
        rows = {}
        for kind, g in (("occupancy", grid), ("costmap", costmap)):
            planner = Planner(PlannerConfig(map_kind=kind, robot_radius_m=RADIUS_M,
                                            algorithm=algorithm))
            planner.prepare(g)
            med, mins, lengths, ms, raw_med, ok, failed = [], [], [], [], [], 0, []
            for start, goal in pairs:
                res = planner.plan(g, start, goal)
                if not res.ok:
                    failed.append(res.status)
                    continue
                ok += 1
                clr = clearance_along(dist_m, grid, res.smoothed[:, :2])
                raw_med.append(float(np.median(clearance_along(dist_m, grid, res.raw))))
                med.append(float(np.median(clr)))
                mins.append(float(clr.min()))
                lengths.append(res.metrics["smoothed_length_m"])
                ms.append(res.times_ms["total"])
            rows[kind] = med
            if ok:
                print(f"{yaml.stem:<12} {kind:<10} {ok:>2}/{len(pairs):<2} "
                      f"{statistics.median(med):>13.3f} {statistics.median(mins):>10.3f} "
                      f"{statistics.median(lengths):>9.2f} {statistics.median(ms):>8.1f} "
                      f"{statistics.median(raw_med):>12.3f}"
                      + (f"  failed: {', '.join(failed)}" if failed else ""))
        if rows.get("costmap") and rows.get("occupancy") and \
                statistics.median(rows["costmap"]) <= statistics.median(rows["occupancy"]):
            worse.append(yaml.stem)
    print("(medians over the pairs; clearance = distance from the smoothed path's samples to "
          "the nearest obstacle cell centre of the map_server map)")
    print("costmap mode keeps a larger median clearance on every map" if not worse else
          f"costmap mode does NOT keep a larger median clearance on: {', '.join(worse)}")
    return 1 if worse else 0


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("part", nargs="?", default="all",
                    choices=("accept", "compare", "targets", "tails", "latency", "heuristics",
                             "all"))
    ap.add_argument("--goals", type=int, default=13, help="latency: plans per case")
    ap.add_argument("--pairs", type=int, default=30)
    ap.add_argument("--repeat", type=int, default=20)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--algorithm", action="append",
                    help="compare with this algorithm (repeatable; default: astar, optimized, "
                         "balanced, bounded, auto)")
    args = ap.parse_args(argv)
    code = 0
    if args.part in ("accept", "all"):
        accept(args.repeat, args.seed)
    if args.part in ("compare", "all"):
        for algorithm in args.algorithm or ["astar", "optimized", "balanced", "bounded", "auto"]:
            code |= compare(args.pairs, args.seed, algorithm)
    if args.part in ("targets", "all"):
        code |= print_targets(args.pairs, args.seed)
    if args.part in ("tails", "all"):
        code |= print_tails()
    if args.part == "latency":
        print_latency(args.goals, args.seed, args.algorithm)
    if args.part == "heuristics":
        print_heuristics(args.pairs, args.seed)
    return code


def print_latency(goals: int, seed: int, algorithms: list[str] | None = None) -> None:
    """Target 4 in-process: prepare + plan on a 1500 x 1500 costmap: one map object, the same
    content republished (a new ``GridMap`` before each goal, as each Nav2 message is), and
    republished with a small local change (a 0.6 m lethal block at a seeded place, the
    previous one gone).  ``GridBased`` is ``auto`` with the coarse-grid bound and the ``theta``
    critical nodes (the Nav2 id of config/nav2_planner_server.yaml); ``GridBased_euclidean``
    the same with the Euclidean h (before the coarse bound)."""
    from dataclasses import replace

    from biastar_ms_ros.bench.costmaps import warehouse_map

    grid = warehouse_map(1500, 1500, seed=seed)
    costmap = inflate_to_costmap(grid, RADIUS_M)
    pairs = sample_free_pairs(inflate(grid, RADIUS_M), goals, seed, min_distance_m=1.0)
    print(f"1500 x 1500 warehouse costmap at 3 cm, {len(pairs)} goals (first 3 not counted), "
          "ms of prepare + plan (in-process; prepare alone in brackets)")
    configs = {"optimized": dict(algorithm="optimized"),
               "GridBased": dict(algorithm="auto", distance="coarse", critical_method="theta"),
               "GridBased_euclidean": dict(algorithm="auto", critical_method="theta"),
               "auto": dict(algorithm="auto"), "bounded": dict(algorithm="bounded")}
    for name in algorithms or ["optimized", "GridBased", "bounded"]:
        for case in ("same map", "republished", "changed"):
            planner = Planner(PlannerConfig(map_kind="costmap", **configs[name]))
            ms, prep, statuses = [], [], {}
            for i, (start, goal) in enumerate(pairs):
                if case == "same map":
                    g = costmap
                elif case == "republished":
                    g = replace(costmap, data=np.array(costmap.data))
                else:
                    g = changed_costmap(costmap, i, seed, [costmap.world_to_cell(*p[:2])
                                                           for p in (start, goal)])
                t = time.perf_counter()
                planner.prepare(g)
                tp = time.perf_counter()
                res = planner.plan(g, start, goal)
                statuses[res.status] = statuses.get(res.status, 0) + 1
                if i >= 3:
                    ms.append((time.perf_counter() - t) * 1e3)
                    prep.append((tp - t) * 1e3)
            ms.sort()
            p90 = ms[int(0.9 * (len(ms) - 1))] if ms else float("nan")
            print(f"  {name:<9} {case:<11} median "
                  f"{statistics.median(ms) if ms else float('nan'):8.1f}  p90 {p90:8.1f}  "
                  f"(prepare median {statistics.median(prep) if prep else float('nan'):6.1f})  "
                  f"statuses {statuses}", flush=True)


#: Part 6's heuristics: search() keywords on top of weighted A* (w = 1.5).
HEURISTICS = {"euclidean (auto)": dict(), "coarse": dict(distance="coarse"),
              "8 landmarks": dict(landmarks=8), "coarse + 8 landmarks": dict(distance="coarse",
                                                                            landmarks=8)}


def _prepared(grid: GridMap, radius_m: float) -> tuple:
    """(search grid, inflated grid) of ``grid`` as the planner prepares it in costmap mode
    (lethal_cost 99, cost_weight 2)."""
    planner = Planner(PlannerConfig(map_kind="costmap", robot_radius_m=radius_m,
                                    cost_weight=2.0, lethal_cost=99))
    inflated = planner.prepare(grid)
    return planner._cache._current.sgrid, inflated


def print_heuristics(n_pairs: int, seed: int) -> None:
    """Part 6: the heuristics table, then cost / optimum on two warehouse costmaps."""
    from biastar_ms_ros.bench.costmaps import warehouse_map
    from biastar_ms_ros.planning import search as srch

    sys.path.insert(0, str(REPO / "benchmarks"))
    import bench_nav2  # noqa: E402  (its seeded costmap and goals)

    grid = bench_nav2.warehouse(0)
    sg, inflated = _prepared(grid, bench_nav2.RADIUS_M)
    goals = sample_free_pairs(inflated, 23, 0, 10.0)[3:]
    t = time.thread_time()
    srch.landmark_distances(sg, 8)
    print(f"bench_nav2 costmap {grid.width} x {grid.height}, {len(goals)} goals: "
          f"8 landmark tables set up in {(time.thread_time() - t) * 1e3:.0f} ms CPU")
    rows: dict[str, list[tuple[float, int, float]]] = {k: [] for k in HEURISTICS}
    for rnd in range(2):
        for start, goal in goals:
            s, g = grid.world_to_cell(*start[:2]), grid.world_to_cell(*goal[:2])
            for name, kw in HEURISTICS.items():
                t = time.thread_time()
                r = srch.search(sg, s, g, algorithm="astar", heuristic="weighted", weight=1.5,
                                labels=inflated.labels, **kw)
                if rnd:
                    rows[name].append(((time.thread_time() - t) * 1e3, r.expanded, r.cost))
    ref = np.array([c for _, _, c in rows["euclidean (auto)"]])
    for name, vals in rows.items():
        a = np.array(vals)
        print(f"  {name:<21} search CPU ms median {np.median(a[:, 0]):5.1f} p90 "
              f"{np.percentile(a[:, 0], 90):5.1f} max {a[:, 0].max():5.1f} | expansions median "
              f"{np.median(a[:, 1]):7.0f} max {a[:, 1].max():7.0f} | cost / auto's median "
              f"{np.median(a[:, 2] / ref):.4f} max {np.max(a[:, 2] / ref):.4f}")
    print("  per goal, CPU ms / expansions: " + " | ".join(HEURISTICS))
    for i in range(len(goals)):
        print(f"  {i + 3:3d} " + "  ".join(f"{rows[n][i][0]:5.1f} / {rows[n][i][1]:6d}"
                                           for n in HEURISTICS))
    cases = [("bench_nav2 costmap", grid, 10.0, bench_nav2.RADIUS_M),
             ("1500 x 1500 warehouse", inflate_to_costmap(warehouse_map(1500, 1500, seed=seed),
                                                          RADIUS_M), 1.0, RADIUS_M)]
    print(f"cost / A*'s optimum (weighted A* w = 1.5), {n_pairs} seeded goals per map:")
    for name, g, dmin, radius in cases:
        sg, inflated = (sg, inflated) if g is grid else _prepared(g, radius)
        ratios: dict[str, list[float]] = {"euclidean": [], "coarse": []}
        exp: dict[str, list[float]] = {"euclidean": [], "coarse": []}
        for start, goal in sample_free_pairs(inflated, n_pairs, seed + 1, dmin):
            s, t = g.world_to_cell(*start[:2]), g.world_to_cell(*goal[:2])
            opt = srch.search(sg, s, t, algorithm="astar", heuristic="euclidean")
            if not opt.ok:
                continue
            for d in ratios:
                r = srch.search(sg, s, t, algorithm="astar", heuristic="weighted", weight=1.5,
                                distance=d)
                ratios[d].append(r.cost / opt.cost)
                exp[d].append(r.expanded / opt.expanded)
        for d in ratios:
            print(f"  {name:<22} {d:<9} median {np.median(ratios[d]):.4f} worst "
                  f"{max(ratios[d]):.4f} | expansions / A*'s median {np.median(exp[d]):.3f} "
                  f"({len(ratios[d])} goals)")


def print_targets(n_pairs: int, seed: int) -> int:
    """Targets 1 and 2 (costmap mode): the tables of the costmaps section, then the checks."""
    from biastar_ms_ros.bench import costmaps

    t = time.perf_counter()
    runs = costmaps.run_all(MAPS.parent, n_pairs=n_pairs, seed=seed, progress=True)
    print(costmaps.body(runs, elapsed_s=time.perf_counter() - t))
    missed = [(r.name, what) for r in runs for what, met, _ in costmaps.targets(r) if not met]
    print("\nall targets met" if not missed else
          "\nmissed: " + "; ".join(f"{n}: {w}" for n, w in missed))
    return 1 if missed else 0


def print_tails() -> int:
    """Target 3 (occupancy mode): the study's tail table for A*, balanced and bounded."""
    from biastar_ms_ros.bench import study

    folder = MAPS.parent / "movingai"
    vl = [v for v in study.variants() if v.key in ("astar", "balanced", "bounded")]
    result = study.run_study(folder, variant_list=vl, progress=False)
    print(study.tails_table(result))
    missed = [f"{r['map']} {r['variant']}" for r in study.tails(result)
              if r["variant"] == "bounded" and not r["meets"]]
    print("target 3 met by bounded on every map" if not missed else
          "target 3 missed by: " + ", ".join(missed))
    return 1 if missed else 0


if __name__ == "__main__":
    raise SystemExit(main())
