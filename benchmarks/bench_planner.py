"""Whole-pipeline planning time (search + critical nodes + smoothing) on real ROS maps.

For ``tb3_sandbox`` and ``depot`` (``../shared/maps/ros``) with a 0.2 m robot radius,
plans 50 seeded random start/goal pairs (free, connected, >= 1 m apart) with the
planning class (no ROS) and prints, per map, algorithm and smoother, the median and
p90 of the total plan time and of each stage, plus median expansions. Targets
(issue 4): median total < 50 ms and smoothing < 20 ms for the default pipeline.

    python benchmarks/bench_planner.py [--pairs 50] [--seed 0] [--algorithms optimized,astar]
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from biastar_ms_ros.planning.grid import sample_free_pairs  # noqa: E402
from biastar_ms_ros.planning.map_io import load_map_server_yaml  # noqa: E402
from biastar_ms_ros.planning.planner import Planner, PlannerConfig  # noqa: E402

MAPS = REPO.parent / "shared" / "maps" / "ros"


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--pairs", type=int, default=50)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--maps", default="tb3_sandbox,depot")
    ap.add_argument("--algorithms", default="optimized,astar,balanced")
    ap.add_argument("--smoothers", default="minimum_snap")
    ap.add_argument("--qp-solver", default="osqp", choices=("osqp", "kkt"))
    args = ap.parse_args()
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
                p90 = float(np.percentile(times["total"], 90)) if times["total"] else float("nan")
                print(f"{name:12s} {algorithm:10s} {smoother:12s} {ok:>2d}/{len(pairs):<2d} "
                      f"{med['total']:9.1f} {p90:7.1f} {med['search']:7.1f} "
                      f"{med['critical']:8.1f} {med['smooth']:7.1f} "
                      f"{np.median(expanded) if expanded else float('nan'):9.0f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
