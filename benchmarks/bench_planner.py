"""Whole-pipeline planning time (search + critical nodes + smoothing) on real and large maps.

Default run (issue 4): for ``tb3_sandbox`` and ``depot`` (``../shared/maps/ros``) with a
0.2 m robot radius, plans 50 seeded random start/goal pairs (free, connected, >= 1 m apart)
with the planning class (no ROS) and prints, per map, algorithm and smoother, the median
and p90 of the total plan time and of each stage, plus median expansions.

``--targets`` (issue 12), against nano-astar's A* in the same run on the same inflated grid
(it is a peer, ``requirements-bench.txt``; skipped with a note when not installed):

2. the default pipeline (optimized BiA*, ``paper`` critical nodes, minimum snap; radius
   0.2 m, v = a = 0.5) on long pairs (> 15 m) of tb3_sandbox (none), depot, depot resampled to
   3 cm cells and a seeded 1500 x 1500 office map at 3 cm: median of (search + critical) /
   nano-astar (target <= 0.2), median of total / nano-astar (<= 0.5), p90 of total
   (<= 50 ms);
3. the ``balanced`` preset's landmark set-up (4 landmarks) on the 1500 x 1500 office map
   (target <= 0.5 s);
5. peak RSS of a fresh process that builds a planner on a 4000 x 4000 office map and
   plans across it (target <= 400 MiB).

``--depot`` (issue 23 target 2): the default pipeline on ``--pairs`` (default 20) depot
pairs > 15 m, at 5 cm and resampled to 3 cm, each pair the best of 3 plans and the best of 3
nano-astar octile A* runs on the same inflated grid and cells; prints the medians and the
median of the per-pair ratios total / nano-astar (target <= 1.0; also in thread time).

``--movingai`` (issue 23 target 2 on the Moving AI maps): the default pipeline (radius 0:
the .scen cells as they are, v = a = 0.5) on at most ``--max-queries`` (default 24) long
queries of every shared Moving AI map (top decile by optimal length, evenly spaced), each
the best of 3 plans and the best of 3 nano-astar octile A* runs on the same grid and cells;
prints the medians and the medians of the per-query ratios search stage / nano-astar and
total / nano-astar (target <= 1.0; also in thread time, which the machine's load inflates
less), with the load average.

    python benchmarks/bench_planner.py [--pairs 50] [--seed 0] [--algorithms optimized,astar]
    python benchmarks/bench_planner.py --targets [--pairs 20]
    python benchmarks/bench_planner.py --depot [--pairs 20]
    python benchmarks/bench_planner.py --movingai [--max-queries 24] [--maps-only arena,...]
    python benchmarks/bench_planner.py --movingai --parts 3 [--maps-only arena,...]

``--movingai --parts N``: the profile of issue 23 target 2 instead of the ratios: for N of
the long queries of each map (evenly spaced among the ``--max-queries``), the thread time
per plan of each part of the pipeline (search, critical nodes, the minimum snap solves and
their time refinement / limit scale, the sampling, the curve checks, the fallbacks, the
arc-length path, the metrics, the clearance scan) and of the whole plan, next to
nano-astar's; each part is timed by wrapping its function for this run (parts nest: a solve
includes its refinement, a fallback its own solves), best of ``--repeats`` plans.
"""
from __future__ import annotations

import argparse
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from biastar_ms_ros.bench.sampling import sample_free_pairs  # noqa: E402
from biastar_ms_ros.io import load_map_server_yaml  # noqa: E402
from biastar_ms_ros.planning.planner import QP_SOLVERS, Planner, PlannerConfig  # noqa: E402
from biastar_ms_ros.planning.warmup import warm_up  # noqa: E402
from biastar_ms_ros.bench.speed import office_map  # noqa: E402

MAPS = Path(os.environ.get("BIASTAR_SHARED_MAPS", REPO.parent / "shared" / "maps")) / "ros"


def pct(v: list[float], q: float) -> float:
    return float(np.percentile(v, q)) if v else float("nan")


def stage_table(args: argparse.Namespace) -> None:
    header = (f"{'map':12s} {'algorithm':10s} {'smoother':12s} {'ok':>5s} {'total ms':>9s} "
              f"{'p90':>7s} {'search':>7s} {'critical':>8s} {'smooth':>7s} {'expanded':>9s}")
    print(header)
    print("-" * len(header))
    for name in args.maps.split(","):
        grid = load_map_server_yaml(MAPS / f"{name}.yaml")
        for algorithm in args.algorithms.split(","):
            for smoother in args.smoothers.split(","):
                cfg = PlannerConfig(algorithm=algorithm, smoother=smoother, robot_radius_m=0.2,
                                    qp_solver=args.qp_solver)
                planner = Planner(cfg)
                pairs = sample_free_pairs(planner.prepare(grid), args.pairs, args.seed, 1.0)
                times = {k: [] for k in ("total", "search", "critical", "smooth")}
                expanded, ok = [], 0
                for start, goal in pairs:
                    r = planner.plan(grid, start, goal)
                    if not r.ok:
                        continue
                    ok += 1
                    for k in times:
                        times[k].append(r.times_ms.get(k, 0.0))
                    expanded.append(r.metrics["expanded"])
                med = {k: float(np.median(v)) if v else float("nan") for k, v in times.items()}
                print(f"{name:12s} {algorithm:10s} {smoother:12s} {ok:>2d}/{len(pairs):<2d} "
                      f"{med['total']:9.1f} {pct(times['total'], 90):7.1f} {med['search']:7.1f} "
                      f"{med['critical']:8.1f} {med['smooth']:7.1f} "
                      f"{np.median(expanded) if expanded else float('nan'):9.0f}")


def pipeline_targets(args: argparse.Namespace) -> None:
    """Target 2: default pipeline vs nano-astar's A* on the same inflated grid and pairs (the
    report's speed table, :func:`biastar_ms_ros.bench.speed.pipeline_table`)."""
    from biastar_ms_ros.bench import speed
    from biastar_ms_ros.bench.common import BenchContext
    nano = speed._nano()
    if nano is None:
        print("nano-astar not installed (pip install -r requirements-bench.txt): "
              "pipeline times only")
    speed.PIPELINE_PAIRS = args.pairs
    ctx = BenchContext(out_dir=REPO / "docs", maps_dir=MAPS.parent, quick=args.quick,
                       seed=args.seed, progress=False)
    table, _office = speed.pipeline_table(ctx, nano)
    print("\nTarget 2: default pipeline (optimized, paper critical nodes, minimum snap), "
          "pairs > 15 m, radius 0.2 m, v = a = 0.5 (medians, ms)")
    print(table)
    print("targets: (search + critical) / nano <= 0.2, total / nano <= 0.5, p90 total <= 50 ms")


def depot_ratios(pairs_count: int, seed: int) -> None:
    """Issue 23 target 2 on depot (see the module doc)."""
    from biastar_ms_ros.bench import speed
    nano = speed._nano()
    if nano is None:
        print("nano-astar not installed (pip install -r requirements-bench.txt)")
        return
    depot = load_map_server_yaml(MAPS / "depot.yaml")
    print(f"load average {os.getloadavg()[0]:.1f}")
    for name, grid in (("depot", depot), ("depot at 3 cm", speed.resampled(depot, 0.03))):
        planner = Planner(PlannerConfig(robot_radius_m=0.2, max_velocity=0.5,
                                        max_acceleration=0.5))
        inflated = planner.prepare(grid)
        u8 = np.ascontiguousarray(inflated.blocked.astype(np.uint8))
        total, peer, ratio, cpu_ratio = [], [], [], []
        for start, goal in sample_free_pairs(inflated, pairs_count, seed, 15.0):
            best_plan = best_nano = cpu_plan = cpu_nano = float("inf")
            for _ in range(3):
                c = time.thread_time()
                r = planner.plan(grid, start, goal)
                cpu_plan = min(cpu_plan, time.thread_time() - c)
                best_plan = min(best_plan, r.times_ms["total"])
                t, c = time.perf_counter(), time.thread_time()
                nano.astar(u8, r.start_cell, r.goal_cell, heuristic="octile", diagonal=True)
                cpu_nano = min(cpu_nano, time.thread_time() - c)
                best_nano = min(best_nano, (time.perf_counter() - t) * 1e3)
            total.append(best_plan)
            peer.append(best_nano)
            ratio.append(best_plan / best_nano)
            cpu_ratio.append(cpu_plan / cpu_nano)
        print(f"{name:14s} pairs {len(total)} total {np.median(total):.3f} ms nano-astar "
              f"{np.median(peer):.3f} ms median total / nano-astar {np.median(ratio):.3f} "
              f"(thread time: {np.median(cpu_ratio):.3f})", flush=True)


def _movingai_long_queries(max_queries: int, only: list[str] | None):
    """Per shared Moving AI map (in name order, only those named in ``only`` if given):
    ``(path, grid, planner, blocked as uint8 for nano-astar, long queries)``, the planner
    with radius 0, v = a = 0.5 and a 600 s limit, the long queries the top decile by optimal
    length (``max_queries`` > 0: that many of them, evenly spaced)."""
    from biastar_ms_ros.io import load_movingai_map, load_movingai_scen
    for path in sorted((MAPS.parent / "movingai").glob("*.map")):
        if only and path.stem not in only:
            continue
        grid = load_movingai_map(path)
        scen = load_movingai_scen(str(path) + ".scen")
        planner = Planner(PlannerConfig(robot_radius_m=0.0, max_velocity=0.5,
                                        max_acceleration=0.5, time_limit_s=600.0))
        u8 = np.ascontiguousarray(planner.prepare(grid).blocked.astype(np.uint8))
        long = sorted(scen, key=lambda q: q.optimal)[-max(1, len(scen) // 10):]
        if 0 < max_queries < len(long):
            long = [long[i] for i in np.linspace(0, len(long) - 1, max_queries).round().astype(int)]
        yield path, grid, planner, u8, long


def movingai_ratios(max_queries: int, only: list[str] | None) -> None:
    """Issue 23 target 2 on the Moving AI maps (see the module doc)."""
    from biastar_ms_ros.bench import speed
    nano = speed._nano()
    if nano is None:
        print("nano-astar not installed (pip install -r requirements-bench.txt)")
        return
    print(f"load average {os.getloadavg()[0]:.1f}")
    print(f"{'map':16s} {'queries':>7s} {'search ms':>9s} {'total ms':>9s} {'nano ms':>8s} "
          f"{'search / nano':>13s} {'total / nano':>12s} {'thread time':>11s}")
    for path, grid, planner, u8, long in _movingai_long_queries(max_queries, only):
        search, total, peer, ratio, s_ratio, cpu_ratio = [], [], [], [], [], []
        for q in long:
            start, goal = grid.cell_to_world(*q.start_cell), grid.cell_to_world(*q.goal_cell)
            best_plan = best_search = best_nano = cpu_plan = cpu_nano = float("inf")
            for _ in range(3):
                c = time.thread_time()
                r = planner.plan(grid, start, goal)
                cpu_plan = min(cpu_plan, time.thread_time() - c)
                if not r.ok:
                    raise SystemExit(f"{path.stem} {q}: {r.status} {r.message}")
                best_plan = min(best_plan, r.times_ms["total"])
                best_search = min(best_search, r.times_ms["search"])
                t, c = time.perf_counter(), time.thread_time()
                nano.astar(u8, q.start_cell, q.goal_cell, heuristic="octile", diagonal=True)
                cpu_nano = min(cpu_nano, time.thread_time() - c)
                best_nano = min(best_nano, (time.perf_counter() - t) * 1e3)
            search.append(best_search)
            total.append(best_plan)
            peer.append(best_nano)
            ratio.append(best_plan / best_nano)
            s_ratio.append(best_search / best_nano)
            cpu_ratio.append(cpu_plan / cpu_nano)
        print(f"{path.stem:16s} {len(total):7d} {np.median(search):9.3f} {np.median(total):9.3f} "
              f"{np.median(peer):8.3f} {np.median(s_ratio):13.3f} {np.median(ratio):12.3f} "
              f"{np.median(cpu_ratio):11.3f}", flush=True)


#: (module, attribute, label) of the parts ``--parts`` times (module paths under
#: biastar_ms_ros.planning; nested parts include their callees).
PARTS = (
    ("planner", "srch.search", "search"),
    ("planner", "cn.critical_nodes", "critical"),
    ("planner", "smooth_safe", "smooth_safe"),
    ("smoothing.min_snap.repair", "minimum_snap", "min snap solves"),
    ("smoothing.min_snap.solve", "refine_segment_times", "  refinement"),
    ("smoothing.min_snap.solve", "limit_time_scale", "  limit scale"),
    ("smoothing.min_snap.solve", "allocate_segment_times", "  allocation"),
    ("smoothing.min_snap.solve", "solve_coefficients", "  final solve"),
    ("smoothing.polynomial", "PiecewisePolynomial.sample_by_spacing", "dense samples"),
    ("smoothing.polynomial", "PiecewisePolynomial.sample_positions_located", "check positions"),
    ("smoothing.polynomial", "PiecewisePolynomial.sample_located", "trajectory"),
    ("smoothing.base", "SmoothInput.check", "curve check"),
    ("smoothing.base", "SmoothInput.check_polynomial", "curve check (min snap, with its positions)"),
    ("smoothing.min_snap.repair", "minimum_snap_with_stops", "stops fallback"),
    ("smoothing.min_snap.repair", "stop_and_turn_result", "stop-and-turn"),
    ("smoothing.safe", "arc_length_path", "arc-length path"),
    ("planner", "trajectory_metrics", "metrics"),
    ("inflation", "InflatedGrid.min_clearance_m", "clearance"),
)


def _wrap_parts(acc: dict[str, float]) -> None:
    """Wrap every function of :data:`PARTS` to add its thread time (s) to ``acc[label]``."""
    import functools
    import importlib

    for module, attr, label in PARTS:
        owner = importlib.import_module(f"biastar_ms_ros.planning.{module}")
        *path, name = attr.split(".")
        for step in path:
            owner = getattr(owner, step)
        fn = getattr(owner, name)

        def timed(*a, _fn=fn, _label=label, **k):
            t = time.thread_time()
            try:
                return _fn(*a, **k)
            finally:
                acc[_label] = acc.get(_label, 0.0) + time.thread_time() - t

        setattr(owner, name, functools.wraps(fn)(timed))


def movingai_parts(count: int, max_queries: int, repeats: int, only: list[str] | None) -> None:
    """``--movingai --parts``: thread ms per plan of each part (see the module doc)."""
    from biastar_ms_ros.bench import speed
    nano = speed._nano()
    acc: dict[str, float] = {}
    _wrap_parts(acc)
    print(f"load average {os.getloadavg()[0]:.1f}; thread ms per plan (best of {repeats})")
    for path, grid, planner, u8, long in _movingai_long_queries(max_queries, only):
        for i in np.linspace(0, len(long) - 1, max(1, count)).round().astype(int):
            q = long[i]
            start, goal = grid.cell_to_world(*q.start_cell), grid.cell_to_world(*q.goal_cell)
            planner.plan(grid, start, goal)  # the map's first plan pays no set-up here
            best, parts = float("inf"), {}
            for _ in range(max(1, repeats)):
                acc.clear()
                c = time.thread_time()
                r = planner.plan(grid, start, goal)
                cpu = time.thread_time() - c
                if cpu < best:
                    best, parts = cpu, dict(acc)
            peer = float("nan")
            if nano is not None:
                peer = float("inf")
                for _ in range(max(1, repeats)):
                    c = time.thread_time()
                    nano.astar(u8, q.start_cell, q.goal_cell, heuristic="octile", diagonal=True)
                    peer = min(peer, time.thread_time() - c)
            samples = len(r.trajectory.t) if r.trajectory is not None else 0
            print(f"{path.stem} optimal {q.optimal:.0f} m, {len(r.critical)} critical nodes, "
                  f"{samples} samples, {r.metrics.get('collision_fixes', 0)} fixes, fallback "
                  f"{r.smoother_info.get('fallback')}: plan {best * 1e3:.2f}, nano-astar "
                  f"{peer * 1e3:.3f} ({best / peer:.1f} x)")
            print("   " + ", ".join(f"{k.strip()} {v * 1e3:.2f}" for k, v in parts.items()),
                  flush=True)


def landmark_target() -> None:
    """Target 3: the balanced preset's landmark set-up on a 1500 x 1500 map."""
    from biastar_ms_ros.bench.speed import landmark_setup_times
    from biastar_ms_ros.planning.inflation import inflate
    grid = office_map(1500)
    times = landmark_setup_times(inflate(grid, 0.2).blocked, 3)
    t = time.perf_counter()
    Planner(PlannerConfig(algorithm="balanced")).prepare(grid)
    prep = time.perf_counter() - t
    print(f"\nTarget 3: balanced landmark set-up (4 landmarks + 1 seed Dijkstra) on the "
          f"1500 x 1500 office map: min {min(times):.3f} s, median {np.median(times):.3f} s "
          f"(target <= 0.5 s); whole prepare (inflation + search grid + landmarks) {prep:.3f} s")


def far_pairs(inflated, count: int, min_distance_m: float, seed: int = 0) -> list:
    """``count`` seeded (start, goal) poses on free cells of one component, at least
    ``min_distance_m`` apart, by rejection sampling (grid.sample_free_pairs lists every free
    cell first: a 200 MB temporary on a 4000 x 4000 map, which would dominate the peak)."""
    rng = np.random.default_rng(seed)
    h, w = inflated.blocked.shape
    out = []
    while len(out) < count:
        a, b = rng.integers(0, (h, w), size=(2, 2))
        la, lb = inflated.labels[tuple(a)], inflated.labels[tuple(b)]
        if la == 0 or la != lb:
            continue
        pa, pb = inflated.grid.cell_to_world(*a), inflated.grid.cell_to_world(*b)
        if np.hypot(pa[0] - pb[0], pa[1] - pb[1]) >= min_distance_m:
            out.append(((*pa, 0.0), (*pb, 0.0)))
    return out


def rss_child(n: int) -> None:
    """Build a planner on an n x n office map, plan across it, print VmHWM (MiB)."""
    def hwm() -> float:
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith("VmHWM:"):
                return int(line.split()[1]) / 1024.0
        return float("nan")

    warm_up()
    base = hwm()
    grid = office_map(n)
    after_map = hwm()
    planner = Planner(PlannerConfig(robot_radius_m=0.2, max_velocity=0.5, max_acceleration=0.5))
    inflated = planner.prepare(grid)
    after_prepare = hwm()
    pairs = far_pairs(inflated, 3, 0.6 * n * grid.resolution)
    statuses = []
    for start, goal in pairs:
        statuses.append(planner.plan(grid, start, goal).status)
    print(f"{hwm():.0f} {base:.0f} {after_map:.0f} {after_prepare:.0f} {','.join(statuses)}")


def rss_target(n: int) -> None:
    out = subprocess.run([sys.executable, __file__, "--rss-child", str(n)], capture_output=True,
                         text=True, check=False)
    if out.returncode != 0:
        print(f"\nTarget 5: child failed: {out.stderr[-500:]}")
        return
    peak, base, after_map, after_prepare, statuses = out.stdout.split()
    print(f"\nTarget 5: planner on a {n} x {n} office map, fresh process: peak RSS {peak} MiB "
          f"(target <= 400); after warm-up {base}, map {after_map}, prepare {after_prepare}; "
          f"plans: {statuses}")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--pairs", type=int, default=50)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--maps", default="tb3_sandbox,depot")
    ap.add_argument("--algorithms", default="optimized,astar,balanced")
    ap.add_argument("--smoothers", default="minimum_snap")
    ap.add_argument("--qp-solver", default=PlannerConfig.qp_solver, choices=QP_SOLVERS,
                    help="minimum snap's QP solver (stage table)")
    ap.add_argument("--targets", action="store_true", help="issue 12 targets 2, 3 and 5")
    ap.add_argument("--quick", action="store_true", help="with --targets: the ROS maps only")
    ap.add_argument("--depot", action="store_true", help="issue 23 target 2 on depot only")
    ap.add_argument("--movingai", action="store_true",
                    help="issue 23 target 2 on the Moving AI maps only")
    ap.add_argument("--max-queries", type=int, default=24,
                    help="--movingai: at most N long queries per map (0 = all)")
    ap.add_argument("--parts", type=int, default=0,
                    help="--movingai: the per-part profile of N long queries per map instead")
    ap.add_argument("--repeats", type=int, default=3, help="--parts: best of N plans")
    ap.add_argument("--maps-only", default="",
                    help="--movingai: only these Moving AI maps (comma-separated file stems)")
    ap.add_argument("--rss-child", type=int, help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.rss_child:
        rss_child(args.rss_child)
        return 0
    print(f"warm-up (compile or load the kernels): {warm_up():.2f} s")
    if args.depot:
        depot_ratios(args.pairs if args.pairs != 50 else 20, args.seed)
        return 0
    if args.movingai and args.parts > 0:
        movingai_parts(args.parts, max(0, args.max_queries), args.repeats,
                       [m for m in args.maps_only.split(",") if m] or None)
        return 0
    if args.movingai:
        movingai_ratios(max(0, args.max_queries),
                        [m for m in args.maps_only.split(",") if m] or None)
        return 0
    if not args.targets:
        stage_table(args)
        return 0
    pipeline_targets(args)
    landmark_target()
    rss_target(4000)
    return 0


if __name__ == "__main__":
    sys.exit(main())
