#!/usr/bin/env python3
"""Benchmark of stage 2 (critical node retention) and the grid line-of-sight test.

Prints

* microseconds per :func:`line_of_sight` call for segment lengths (Chebyshev, cells) 1 (one
  move), 2-8, 9-24, 25-100 and 101-250, free and blocked separately, on Berlin_0_256, and
  microseconds per target of :func:`visible_from` (1000 targets from one anchor);
* milliseconds per :func:`critical_nodes` call (median of ``--repeats``) for every method, on raw
  paths of about 100, 1000 and 4000 cells from Moving AI scenarios: the optimal A* path and the
  paper's greedy optimized bidirectional A* path, with node counts and length / 8-connected
  optimum (compiled code is loaded before timing);
* with ``--limits``: issue 16's hostile stage-2 cases, each in a fresh process: the whole
  ``Planner.plan`` on an empty 20 x 8000 map and a 1 x 20000 corridor (5 cm, radius 0, limit
  2 s, start and goal at the two ends), stage 2 alone on an open 3000-cell L, and the
  ``min_clearance_m`` metric on an 8000 x 8000 map; per case the limit, status, time and
  peak RSS.

Needs the shared maps (``$BIASTAR_SHARED_MAPS``, ``../shared/maps`` or ``--maps``). Usage:

    python benchmarks/bench_critical_nodes.py [--repeats 3] [--maps PATH] [--limits]
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import statistics
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from biastar_ms_ros.planning.critical_nodes import METHODS, critical_nodes, warm_up  # noqa: E402
from biastar_ms_ros.planning.polyline import path_length  # noqa: E402
from biastar_ms_ros.io import load_movingai_map, load_movingai_scen  # noqa: E402
from biastar_ms_ros.planning.search import SearchGrid, search  # noqa: E402
from biastar_ms_ros.planning.visibility import line_of_sight, visible_from  # noqa: E402

BUCKETS = ((1, 1), (2, 8), (9, 24), (25, 100), (101, 250))


def blocked_of(maps: Path, name: str) -> np.ndarray:
    return load_movingai_map(maps / "movingai" / f"{name}.map").occupied()


def bench_line_of_sight(blocked: np.ndarray, rng: np.random.Generator, calls: int = 2000) -> None:
    free = np.argwhere(~blocked)
    h, w = blocked.shape
    print(f"line_of_sight on Berlin_0_256 ({h}x{w}), {calls} random segments per bucket")
    print(f"{'length':>10} {'free us':>9} {'blocked us':>11} {'free %':>7}")
    for lo, hi in BUCKETS:
        pairs = []
        while len(pairs) < calls:
            a = free[rng.integers(len(free))]
            d = rng.integers(lo, hi + 1)
            off = rng.integers(-d, d + 1, 2)
            off[rng.integers(2)] = d * rng.choice([-1, 1])  # Chebyshev length exactly d
            b = a + off
            if 0 <= b[0] < h and 0 <= b[1] < w:
                pairs.append(((int(a[0]), int(a[1])), (int(b[0]), int(b[1]))))
        res, times = [], []
        for a, b in pairs:
            t0 = time.perf_counter()
            r = line_of_sight(blocked, a, b)
            times.append(time.perf_counter() - t0)
            res.append(r)
        res, times = np.array(res), np.array(times) * 1e6
        f = f"{np.median(times[res]):9.2f}" if res.any() else f"{'-':>9}"
        bl = f"{np.median(times[~res]):11.2f}" if (~res).any() else f"{'-':>11}"
        print(f"{f'{lo}-{hi}':>10} {f} {bl} {100 * res.mean():6.1f}%")
    a = tuple(int(v) for v in free[rng.integers(len(free))])
    targets = free[rng.integers(len(free), size=1000)]
    visible_from(blocked, a, targets[:2])  # compiled code loaded before timing
    t0 = time.perf_counter()
    vis = visible_from(blocked, a, targets)
    dt = time.perf_counter() - t0
    print(f"visible_from: {1e6 * dt / len(targets):.2f} us per target (1000 random targets, "
          f"{int(vis.sum())} visible)\n")


def pick_scenario(maps: Path, name: str, length: float):
    scens = load_movingai_scen(maps / "movingai" / f"{name}.map.scen")
    return min(scens, key=lambda s: abs(s.optimal - length))


def bench_methods(maps: Path, repeats: int) -> None:
    cases = [("lak303d", 100), ("random512-10-0", 100), ("Berlin_0_256", 350),
             ("random512-10-0", 1000), ("maze512-1-0", 1000), ("maze512-1-0", 4000)]
    print(f"critical_nodes, median of {repeats} runs; len = length / 8-connected optimum")
    print(f"{'map':>15} {'raw':>8} {'nodes':>6} {'len':>6} | " +
          " | ".join(f"{m:>19}" for m in METHODS))
    print(f"{'':>15} {'':>8} {'':>6} {'':>6} | "
          + " | ".join(f"{'ms  nodes   len':>19}" for _ in METHODS))
    for name, length in cases:
        blocked = blocked_of(maps, name)
        sg = SearchGrid(blocked)
        sc = pick_scenario(maps, name, length)
        for label, kw in (("astar", dict(algorithm="astar")),
                          ("greedy", dict(algorithm="optimized"))):
            res = search(sg, sc.start_cell, sc.goal_cell, **kw)
            raw = np.asarray(res.path)
            cols = []
            for m in METHODS:
                times = []
                for _ in range(repeats):
                    t0 = time.perf_counter()
                    out = critical_nodes(blocked, raw, m)
                    times.append(time.perf_counter() - t0)
                cols.append(f"{1e3 * statistics.median(times):7.2f} {len(out):5d} "
                            f"{path_length(out) / sc.optimal:5.3f}")
            print(f"{name:>15} {label:>8} {len(raw):6d} {path_length(raw) / sc.optimal:6.3f} | "
                  + " | ".join(cols), flush=True)


LIMIT_CASES = ("plan_empty_20x8000", "plan_corridor_1x20000", "paper_open_L_3000",
               "clearance_8000x8000")


def run_limit_case(name: str) -> dict:
    """One hostile case in this process; returns status, seconds and peak RSS (MiB)."""
    from biastar_ms_ros.planning.grid import GridMap
    from biastar_ms_ros.planning.inflation import inflate
    from biastar_ms_ros.planning.planner import Planner, PlannerConfig

    out: dict = {"case": name}
    if name.startswith("plan_"):
        h, w = (20, 8000) if "20x8000" in name else (1, 20000)
        res = 0.05
        grid = GridMap(width=w, height=h, resolution=res, data=np.zeros((h, w), np.int8))
        y = (h // 2 + 0.5) * res
        cfg = PlannerConfig(robot_radius_m=0.0, critical_method="paper", time_limit_s=2.0)
        t0 = time.perf_counter()
        plan = Planner(cfg).plan(grid, (0.5 * res, y), ((w - 0.5) * res, y))
        out.update(limit_s=2.0, status=plan.status, seconds=time.perf_counter() - t0,
                   critical_ms=plan.times_ms.get("critical", float("nan")))
    elif name == "paper_open_L_3000":
        warm_up()
        blocked = np.zeros((1500, 1500), dtype=bool)
        path = np.array([(0, c) for c in range(1500)] + [(r, 1499) for r in range(1, 1500)])
        t0 = time.perf_counter()
        nodes = critical_nodes(blocked, path, "paper")
        out.update(limit_s=None, status=f"{len(nodes)} nodes", seconds=time.perf_counter() - t0)
    else:
        n = 8000
        data = np.zeros((n, n), np.int8)
        data[0, :] = data[-1, :] = data[:, 0] = data[:, -1] = 100
        for r, c in np.random.default_rng(0).integers(10, n - 10, (2000, 2)):
            data[r:r + 5, c:c + 5] = 100
        inflated = inflate(GridMap(width=n, height=n, resolution=0.05, data=data), 0.2)
        pts = np.stack([np.linspace(100, 104, 400), np.full(400, 100.0)], axis=1)
        t0 = time.perf_counter()
        clearance = inflated.clearance_m(pts)
        out.update(limit_s=None, status=f"min {clearance.min():.3f} m",
                   seconds=time.perf_counter() - t0)
    out["peak_rss_mib"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    return out


def bench_limits() -> None:
    print("issue 16 stage-2 cases, one fresh process each (peak RSS of that process)")
    print(f"{'case':>24} {'limit s':>8} {'status':>16} {'time s':>8} {'peak RSS MiB':>13}")
    for name in LIMIT_CASES:
        proc = subprocess.run([sys.executable, __file__, "--case", name], capture_output=True,
                              text=True, check=False)
        lines = [line for line in proc.stdout.splitlines() if line.startswith("{")]
        if proc.returncode != 0 or not lines:
            print(f"{name:>24} failed: {proc.stderr.strip().splitlines()[-1:]}")
            continue
        r = json.loads(lines[-1])
        limit = "-" if r["limit_s"] is None else f"{r['limit_s']:.1f}"
        print(f"{name:>24} {limit:>8} {r['status']:>16} {r['seconds']:8.3f} "
              f"{r['peak_rss_mib']:13.0f}", flush=True)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3)
    default_maps = Path(os.environ.get("BIASTAR_SHARED_MAPS",
                                       Path(__file__).resolve().parents[2] / "shared" / "maps"))
    ap.add_argument("--maps", type=Path, default=default_maps)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--limits", action="store_true", help="also run issue 16's hostile cases")
    ap.add_argument("--case", choices=LIMIT_CASES, help=argparse.SUPPRESS)  # child process
    args = ap.parse_args()
    if args.case:
        print(json.dumps(run_limit_case(args.case)))
        return 0
    warm_up()
    if not (args.maps / "movingai").is_dir():
        print(f"shared maps not found at {args.maps} (use --maps)", file=sys.stderr)
        return 1
    rng = np.random.default_rng(args.seed)
    bench_line_of_sight(blocked_of(args.maps, "Berlin_0_256"), rng)
    bench_methods(args.maps, args.repeats)
    if args.limits:
        bench_limits()
    return 0


if __name__ == "__main__":
    sys.exit(main())
