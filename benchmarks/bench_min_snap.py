#!/usr/bin/env python3
"""Benchmark of stage 3 (minimum snap, Bezier baseline, sampling + collision check).

Prints wall-clock times (median of ``--repeats`` runs, milliseconds) for

* the QP solve alone (fixed segment times) with the exact banded solve (the default),
  OSQP and the exact sparse KKT system, for 10, 50, 100 and 500 segments (and 2000 = 500
  with the paper's extra control points),
* an OSQP re-solve through a reused :class:`MinimumSnapProblem` (new times, ``update``),
* the full :func:`minimum_snap` (time allocation + solve + root-found time scaling),
* sampling with spacing <= half a cell (0.025 m) plus the grid collision test,
* :func:`smooth_safe` end to end, and the Bezier baseline curve / trajectory,
* on real maps (the bundled demo map, ``../shared/maps/ros`` tb3_sandbox and depot with a
  0.2 m robot, 50 seeded pairs from ``grid.sample_free_pairs``): minimum-snap duration /
  stop-and-turn duration of the same critical path, max lateral deviation from that
  polyline, collision fixes, fallbacks and the smoothing time -- for the default time
  allocation and for the old one (rest-to-rest trapezoid per segment, one global scale,
  no splitting) side by side; then the fixed per-plan cost of stage 3 with the planner's
  settings: smooth_safe + trajectory_metrics, and the parts of one minimum-snap solve
  (time allocation, refinement, QP solve, root-found limit scale, sampling) re-run on
  each result's control points (medians over the paths, ms).

Usage: ``python benchmarks/bench_min_snap.py [--repeats 5] [--pairs 50] [--skip-maps]``
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from biastar_ms_ros.planning.smoothing.bezier import bezier_curve, bezier_trajectory  # noqa: E402
from biastar_ms_ros.planning.smoothing import smooth_safe  # noqa: E402
from biastar_ms_ros.planning.smoothing.backend import default_backend  # noqa: E402
from biastar_ms_ros.planning.smoothing.min_snap.problem import MinimumSnapProblem  # noqa: E402
from biastar_ms_ros.planning.smoothing.min_snap.solve import (  # noqa: E402
    add_extra_control_points,
    minimum_snap,
    solve_coefficients,
)
from biastar_ms_ros.planning.smoothing.min_snap.time_allocation import allocate_segment_times  # noqa: E402
from biastar_ms_ros.planning.polyline import densify_polyline  # noqa: E402
from biastar_ms_ros.planning.trajectory import Limits  # noqa: E402

LIM = Limits(0.5, 1.0)
RES = 0.05  # m per cell of the synthetic grid
REPO = Path(__file__).resolve().parents[1]
ROS_MAPS = REPO.parent / "shared" / "maps" / "ros"
#: smooth_safe keyword sets compared on the real maps
VARIANTS = {
    "default": {},
    "old (trapezoid, 1 scale)": {"time_allocation": "trapezoid", "refine_iterations": 0,
                                 "max_segment_length_m": None},
}


def timed(fn, repeats: int) -> tuple[float, object]:
    """Median wall time (ms) of ``fn()`` over ``repeats`` runs, and the last result."""
    times = []
    out = None
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = fn()
        times.append((time.perf_counter() - t0) * 1e3)
    return statistics.median(times), out


def grid_path(segments: int, seed: int = 0) -> np.ndarray:
    """A grid-like polyline: 45-degree multiples, lengths 0.1 .. 3 m (metres)."""
    rng = np.random.default_rng(seed)
    ang = rng.integers(0, 8, segments) * np.pi / 4
    length = rng.uniform(0.1, 3.0, segments)
    steps = np.column_stack((np.cos(ang) * length, np.sin(ang) * length))
    return np.vstack(([0.0, 0.0], np.cumsum(steps, axis=0)))


def free_checker(points: np.ndarray):
    """``is_free`` on an all-free grid covering the points (a real array lookup)."""
    lo = points.min(axis=0) - 50.0
    shape = (int((points[:, 1].max() + 50 - lo[1]) / RES) + 1, int((points[:, 0].max() + 50 - lo[0]) / RES) + 1)
    blocked = np.zeros(shape, dtype=bool)

    def is_free(xy: np.ndarray) -> np.ndarray:
        col = np.floor((xy[:, 0] - lo[0]) / RES).astype(int)
        row = np.floor((xy[:, 1] - lo[1]) / RES).astype(int)
        ok = (row >= 0) & (row < shape[0]) & (col >= 0) & (col < shape[1])
        out = np.zeros(xy.shape[0], dtype=bool)
        out[ok] = ~blocked[row[ok], col[ok]]
        return out

    return is_free


def map_cases(pairs: int) -> list[tuple[str, object, list[np.ndarray]]]:
    """(name, inflated grid, critical paths) for the demo map and the ROS maps found."""
    from biastar_ms_ros.bench.sampling import sample_free_pairs
    from biastar_ms_ros.io import load_map_server_yaml
    from biastar_ms_ros.planning.planner import Planner, PlannerConfig

    out = []
    demo = load_map_server_yaml(REPO / "biastar_ms_ros" / "data" / "maps" / "demo.yaml")
    planner = Planner(PlannerConfig(smoother="none"))
    res = planner.plan(demo, (0.35, 0.35), (7.65, 7.65))
    out.append(("demo", planner.prepare(demo), [res.critical] if res.ok else []))
    for name in ("tb3_sandbox", "depot"):
        path = ROS_MAPS / f"{name}.yaml"
        if not path.exists():
            print(f"({path} not found: skipped)")
            continue
        grid = load_map_server_yaml(path)
        planner = Planner(PlannerConfig(robot_radius_m=0.2, smoother="none"))
        inflated = planner.prepare(grid)
        crit = [r.critical for r in (planner.plan(grid, s, g)
                                     for s, g in sample_free_pairs(inflated, pairs, 0, 1.0)) if r.ok]
        out.append((name, inflated, crit))
    return out


def map_table(pairs: int, repeats: int) -> None:
    """Duration ratio vs stop-and-turn, lateral deviation, fixes and time on real maps."""
    from scipy.spatial import cKDTree

    print("\n== real maps: minimum snap vs stop-and-turn of the same critical path ==")
    print(f"{'map':12s} {'allocation':25s} {'n':>3s} {'ratio med':>9s} {'p90':>6s} {'max':>6s} "
          f"{'dev med m':>9s} {'max':>6s} {'fixes':>5s} {'s&t fb':>6s} {'smooth ms med':>13s} {'p90':>6s}")
    for name, inflated, crits in map_cases(pairs):
        spacing = 0.5 * inflated.grid.resolution
        for label, kwargs in VARIANTS.items():
            ratio, dev, fixes, ms, fallbacks = [], [], 0, [], 0
            for crit in crits:
                t_ms, res = timed(lambda: smooth_safe(crit, LIM, inflated.points_free, spacing,
                                                      max_insertions=20, sample_period_s=0.1,
                                                      **kwargs), repeats)
                stop = smooth_safe(crit, LIM, inflated.points_free, spacing, method="none")
                poly = res.polynomial
                xy = poly.sample_by_spacing(0.01)[0] if poly is not None else res.trajectory.positions()
                duration = poly.duration_s if poly is not None else res.trajectory.duration_s
                ratio.append(duration / max(stop.trajectory.duration_s, 1e-9))
                dev.append(float(cKDTree(densify_polyline(crit, 0.005)).query(xy)[0].max()))
                fixes += res.collision_fixes
                fallbacks += res.fallback == "stop_and_turn"
                ms.append(t_ms)
            if not crits:
                continue
            print(f"{name:12s} {label:25s} {len(crits):3d} {np.median(ratio):9.3f} "
                  f"{np.percentile(ratio, 90):6.3f} {np.max(ratio):6.3f} {np.median(dev):9.3f} "
                  f"{np.max(dev):6.3f} {fixes:5d} {fallbacks:6d} {np.median(ms):13.1f} "
                  f"{np.percentile(ms, 90):6.1f}")


def stage_table(pairs: int, repeats: int) -> None:
    """Per-plan cost of stage 3 on the real maps, planner settings (0.1 s samples)."""
    from biastar_ms_ros.planning.metrics import trajectory_metrics
    from biastar_ms_ros.planning.smoothing.polynomial import PiecewisePolynomial
    from biastar_ms_ros.planning.smoothing.min_snap.time_allocation import limit_time_scale, refine_segment_times

    cols = ("smooth+metrics", "smooth_safe", "metrics", "allocate", "refine", "qp solve",
            "limit scale", "sample")
    print("\n== stage 3 per plan (planner settings), median ms over the paths ==")
    print(f"{'map':12s} {'n':>3s} {'segs':>4s} " + " ".join(f"{c:>14s}" for c in cols))
    for name, inflated, crits in map_cases(pairs):
        spacing = 0.5 * inflated.grid.resolution
        rows, segs = [], []
        for crit in crits:
            def smooth():
                return smooth_safe(crit, LIM, inflated.points_free, spacing, max_insertions=20,
                                   sample_period_s=0.1)

            t_sm, res = timed(smooth, repeats)
            t_me, _ = timed(lambda: trajectory_metrics(res.trajectory, polynomial=res.polynomial),
                            repeats)
            row = [t_sm + t_me, t_sm, t_me]
            if res.polynomial is not None:
                pts = res.control_points
                segs.append(pts.shape[0] - 1)
                t_al, t0 = timed(lambda: allocate_segment_times(pts, LIM), repeats)
                t_re, (t1, _) = timed(lambda: refine_segment_times(pts, t0, LIM), repeats)
                t_qp, (c, used, _) = timed(lambda: solve_coefficients(pts, t1), repeats)
                t_ls, _ = timed(lambda: limit_time_scale(PiecewisePolynomial(c, t1, used, points=pts),
                                                         LIM), repeats)
                t_sa, _ = timed(lambda: res.polynomial.sample(0.1), repeats)
                row += [t_al, t_re, t_qp, t_ls, t_sa]
            rows.append(row)
        if not rows:
            continue
        med = [float(np.median([r[i] for r in rows if len(r) > i])) if any(len(r) > i for r in rows)
               else float("nan") for i in range(len(cols))]
        print(f"{name:12s} {len(rows):3d} {np.median(segs) if segs else float('nan'):4.0f} "
              + " ".join(f"{m:14.2f}" for m in med))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--pairs", type=int, default=50, help="seeded start/goal pairs per real map")
    ap.add_argument("--skip-maps", action="store_true", help="skip the real-map table")
    args = ap.parse_args(argv)
    r = max(1, args.repeats)
    from biastar_ms_ros.planning.warmup import warm_up

    print(f"warm-up (compile or load the kernels): {warm_up():.2f} s")
    try:
        import osqp

        print(f"osqp {osqp.__version__}, numpy {np.__version__}")
    except ImportError:
        print("osqp not installed: OSQP rows fall back to KKT")

    print("\n== QP solve only (fixed times, both axes) ==")
    print(f"{'segments':>8} {'banded ms':>10} {'osqp ms':>9} {'kkt ms':>8} {'osqp re-solve ms':>17} "
          f"{'max |c_osqp - c_kkt| / max|c|':>31} {'max |c_banded - c_kkt| / max|c|':>33}")
    for segments, extra in ((10, False), (50, False), (100, False), (500, False), (500, True)):
        pts = grid_path(segments, seed=segments)
        if extra:
            pts = add_extra_control_points(pts)
        s = pts.shape[0] - 1
        t = allocate_segment_times(pts, LIM)
        t_band, (c_b, _, _) = timed(lambda: solve_coefficients(pts, t, "banded"), r)
        t_osqp, (c_o, used, info) = timed(lambda: solve_coefficients(pts, t, "osqp"), r)
        t_kkt, (c_k, _, _) = timed(lambda: solve_coefficients(pts, t, "kkt"), r)
        problem, backend = MinimumSnapProblem(s), default_backend()
        backend.solve_osqp(problem, pts, t)
        t2 = t * np.linspace(0.8, 1.25, s)

        def resolve():
            return backend.solve_osqp(problem, pts, t2)

        try:
            t_re, _ = timed(resolve, r)
            re = f"{t_re:17.1f}"
        except Exception as exc:  # noqa: BLE001 - benchmark prints what happened
            re = f"{'failed':>17} ({exc})"
        diff = float(np.max(np.abs(c_o - c_k)) / np.max(np.abs(c_k)))
        diff_b = float(np.max(np.abs(c_b - c_k)) / np.max(np.abs(c_k)))
        note = "" if used == "osqp" else f"  (OSQP failed -> {used}: {info.get('osqp_error')})"
        print(f"{s:8d} {t_band:10.2f} {t_osqp:9.1f} {t_kkt:8.1f} {re} {diff:31.2e} {diff_b:33.2e}{note}")

    print("\n== minimum_snap(): allocation + solve + root-found time scaling ==")
    print(f"{'segments':>8} {'banded ms':>10} {'osqp ms':>9} {'kkt ms':>8}")
    for segments in (10, 50, 100, 500):
        pts = grid_path(segments, seed=segments)
        t_b, _ = timed(lambda: minimum_snap(pts, LIM, solver="banded"), r)
        t_o, _ = timed(lambda: minimum_snap(pts, LIM, solver="osqp"), r)
        t_k, _ = timed(lambda: minimum_snap(pts, LIM, solver="kkt"), r)
        print(f"{segments:8d} {t_b:10.2f} {t_o:9.1f} {t_k:8.1f}")

    print(f"\n== sampling (spacing <= {RES / 2} m) + collision check, and smooth_safe ==")
    print(f"{'segments':>8} {'samples':>8} {'sample ms':>10} {'check ms':>9} {'smooth_safe kkt ms':>19} {'traj 0.1 s ms':>14}")
    for segments in (10, 50, 100, 500):
        pts = grid_path(segments, seed=segments)
        poly = minimum_snap(pts, LIM, solver="kkt")
        is_free = free_checker(pts)
        t_s, (xy, _) = timed(lambda: poly.sample_by_spacing(RES / 2), r)
        t_c, _ = timed(lambda: is_free(xy), r)
        t_ss, res = timed(lambda: smooth_safe(pts, LIM, is_free, RES / 2, solver="kkt"), r)
        t_tr, _ = timed(lambda: poly.sample(0.1), r)
        assert res.collision_free
        print(f"{segments:8d} {xy.shape[0]:8d} {t_s:10.1f} {t_c:9.1f} {t_ss:19.1f} {t_tr:14.1f}")

    if not args.skip_maps:
        map_table(args.pairs, r)
        stage_table(args.pairs, r)

    print("\n== Bezier baseline ==")
    print(f"{'control pts':>11} {'curve 2000 ms':>14} {'trajectory 0.1 s ms':>20}")
    for k in (11, 101, 501, 2001):
        pts = grid_path(k - 1, seed=k)
        t_c, _ = timed(lambda: bezier_curve(pts, 2000), r)
        t_t, _ = timed(lambda: bezier_trajectory(pts, LIM, 0.1), max(1, r // 2))
        print(f"{k:11d} {t_c:14.1f} {t_t:20.1f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
