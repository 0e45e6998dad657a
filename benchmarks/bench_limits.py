"""Time-limit and memory cases of issue 16: does the whole plan return within its limit?

Each case runs ``Planner(PlannerConfig(...)).plan`` once, in a subprocess of its own (a cold
process: the first plan on a map pays for its inflation, as in the issue), and the parent
prints per case the limit, the wall time of the plan, its status and the peak RSS of the
process. The parent polls the child's RSS every 20 ms and kills it above ``--rss-cap-gib``
(default 6) or after ``--wall-cap-s`` (default: 10 x the limit + 30 s), so a runaway case
cannot take the machine; such a row says ``killed (...)``. The goal of the issue: every
plan returns within ``limit + 10 % + 50 ms`` or says ``timeout`` / ``invalid_input`` with
a reason, and the peak memory stays within a stated multiple of the map size.

    python benchmarks/bench_limits.py [--cases corridor_20x8000,...] [--rss-cap-gib 6]

Cases (5 cm cells, radius 0 unless said):

The process's wall time (with imports and map building) is printed too.

* ``corridor_20x8000``: empty 20 x 8000 map (400 m), start and goal at the two ends of the
  middle row, ``paper`` critical nodes, limit 2 s (issue: timeout after 12 s, 1.5 GB).
* ``corridor_1x20000``: a 1 x 20000 corridor, the same (issue: 50 s, > 5 GB, then a
  MemoryError).
* ``ring_maze``: concentric square walls 2 cells apart, one gap each on alternating sides
  (one-cell corridors, ~1000 cells across), A*, minimum snap, ``critical_method: none``,
  limit 5 s (issue: ok after 74 s, 71 s of it smoothing, 2.7 GB).
* ``sample_period_1e-5``: tb3_sandbox (radius 0.2 m), (-2, -0.5) to (1.6, 0),
  ``sample_period_s = 1e-5``, limit 5 s (issue, in the node: 17 s, 2.6 GB).
* ``max_velocity_1e-6``: the same with ``max_velocity = 1e-6``, the CLI's limit 30 s (issue:
  31 s, 9 GB, then a MemoryError asking for 111 GiB).
* ``max_velocity_1e-4``: ``max_velocity = 1e-4``, limit 1 s (issue: ok after 10 s).
* ``max_acceleration_1e-9``: ``max_acceleration = 1e-9``, limit 30 s (issue: still running
  after 60 s at 6 GB).
* ``slowest_allowed``: the smallest velocity, acceleration and sample period the planner
  accepts (1e-3 each; the three cases above are outside its ranges now), limit 5 s: a
  4 m path of about an hour, ~3.6e6 samples.
* ``map_8000x8000``: the first plan on an 8000 x 8000 map with a border wall and 400 square
  obstacles, radius 0.2 m, a 4 m path, limit 5 s (issue: 16.6 s, 3.6 GB, 14.5 s of it a
  full-map distance transform for ``min_clearance_m``).
* ``landmarks_64``: ``landmarks = 64`` on a 1000 x 1000 map with 200 square obstacles,
  corner to corner, limit 5 s (issue: timeout after 19 s, 788 MB).
* ``landmarks_33_next``: the same map with 33 landmarks (the most the memory cap allows
  there), limit 1 s, up to 3 plans in one process: the set-up runs in the first plans, within
  their limit, and a plan that runs out leaves the finished landmarks to the next.
* ``qp_at_the_cap``: a 3 x 4990 corridor with ``critical_method: none`` (4990 control points,
  just under the 5000 cap of one minimum snap QP), limit 0.2 s: the OSQP solve is told the
  time left and stops at the deadline (``qp_at_the_cap_2s``: the same with 2 s, ``ok``).
* ``kkt_at_the_cap``: the same corridor with ``qp_solver: kkt``, limit 0.05 s (issue 23
  target 6: its one sparse LU cannot be polled; it runs where it can be abandoned).
* ``bezier_at_the_cap``: a 3 x 999 corridor (999 control points, the Bezier cap is 1000),
  ``smoother: bezier``, limit 0.05 s (issue 23 target 6: polled between chunks of the curve's
  evaluation).

``plan s`` is the plan's own time (``times_ms['total']``: from the start of its time limit);
a fresh process's first plan warms up the compiled kernels before that (``warm s``, not
counted in the limit; docs/performance.md).

``--prepare N`` (issue 23 target 4) instead times each piece of a map's preparation on the
N x N map of ``map_8000x8000`` (radius 0.2 m at 5 cm: 4 cells), in-process after the warm-up,
best and median of ``--repeats``: the content key (SHA-256 of the cells), ``GridMap.occupied``,
the disk dilation, the labels, the search grid, the whole ``inflate`` and the whole
preparation of a plan (``Planner.prepare``, a fresh planner each time).

Benchmark numbers depend on the machine's load; run it alone for numbers to compare.
"""
from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import time
from pathlib import Path
from typing import Callable

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from biastar_ms_ros.planning.grid import GridMap  # noqa: E402
from biastar_ms_ros.planning.planner import Planner, PlannerConfig  # noqa: E402

SHARED_MAPS = Path(os.environ.get("BIASTAR_SHARED_MAPS", REPO.parent / "shared" / "maps"))
RES = 0.05


def _centre(row: int, col: int, res: float = RES) -> tuple[float, float]:
    return ((col + 0.5) * res, (row + 0.5) * res)


def _grid(data: np.ndarray, res: float = RES) -> GridMap:
    return GridMap(width=data.shape[1], height=data.shape[0], resolution=res, data=data)


def corridor(height: int, width: int) -> dict:
    grid = _grid(np.zeros((height, width), np.int8))
    mid = height // 2
    return dict(grid=grid, start=_centre(mid, 0), goal=_centre(mid, width - 1),
                config=dict(robot_radius_m=0.0, critical_method="paper"))


def ring_maze(size: int = 1001) -> dict:
    """Square walls on every second ring, each with one gap, alternating sides."""
    data = np.zeros((size, size), np.int8)
    rings = (size - 1) // 4
    for k in range(rings):
        lo, hi = 2 * k + 1, size - 2 - 2 * k
        if hi - lo < 2:
            break
        data[lo, lo:hi + 1] = data[hi, lo:hi + 1] = 100
        data[lo:hi + 1, lo] = data[lo:hi + 1, hi] = 100
        mid = (lo + hi) // 2
        if k % 2:
            data[lo, mid] = 0  # gap at the top
        else:
            data[hi, mid] = 0  # gap at the bottom
    centre = size // 2
    while data[centre, centre]:
        centre += 1
    return dict(grid=_grid(data), start=_centre(0, 0), goal=_centre(centre, centre),
                config=dict(robot_radius_m=0.0, algorithm="astar", smoother="minimum_snap",
                            critical_method="none"))


def tb3(**config) -> dict:
    from biastar_ms_ros.io import load_map_server_yaml
    grid = load_map_server_yaml(SHARED_MAPS / "ros" / "tb3_sandbox.yaml")
    return dict(grid=grid, start=(-2.0, -0.5), goal=(1.6, 0.0),
                config=dict(robot_radius_m=0.2, **config))


def blocks_map(size: int, n_blocks: int, block: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    data = np.zeros((size, size), np.int8)
    data[0, :] = data[-1, :] = data[:, 0] = data[:, -1] = 100
    for r, c in rng.integers(2, size - block - 2, size=(n_blocks, 2)):
        data[r:r + block, c:c + block] = 100
    return data


def map_8000() -> dict:
    data = blocks_map(8000, 400, 40, seed=1)
    data[3900:4100, 3900:4100] = 0  # keep the 4 m path in the middle free
    grid = _grid(data)
    return dict(grid=grid, start=_centre(4000, 3960), goal=_centre(4000, 4040),
                config=dict(robot_radius_m=0.2))


def landmarks_64() -> dict:
    data = blocks_map(1000, 200, 12, seed=2)
    data[1:20, 1:20] = 0
    data[-20:-1, -20:-1] = 0
    grid = _grid(data)
    return dict(grid=grid, start=_centre(5, 5), goal=_centre(994, 994),
                config=dict(robot_radius_m=0.0, landmarks=64))


def landmarks_next(k: int = 33, plans: int = 3) -> dict:
    case = landmarks_64()
    return dict(case, config=dict(case["config"], landmarks=k), plans=plans)


def qp_at_the_cap(cells: int = 4990) -> dict:
    grid = _grid(np.zeros((3, cells), np.int8))
    return dict(grid=grid, start=_centre(1, 0), goal=_centre(1, cells - 1),
                config=dict(robot_radius_m=0.0, critical_method="none", smoother="minimum_snap"))


def with_config(case: dict, **config) -> dict:
    return dict(case, config=dict(case["config"], **config))


#: name -> (time limit s, builder of the grid, start, goal and config).
CASES: dict[str, tuple[float, Callable[[], dict]]] = {
    "corridor_20x8000": (2.0, lambda: corridor(20, 8000)),
    "corridor_1x20000": (2.0, lambda: corridor(1, 20000)),
    "ring_maze": (5.0, ring_maze),
    "sample_period_1e-5": (5.0, lambda: tb3(sample_period_s=1e-5)),
    "max_velocity_1e-6": (30.0, lambda: tb3(max_velocity=1e-6)),
    "max_velocity_1e-4": (1.0, lambda: tb3(max_velocity=1e-4)),
    "max_acceleration_1e-9": (30.0, lambda: tb3(max_acceleration=1e-9)),
    "slowest_allowed": (5.0, lambda: tb3(max_velocity=1e-3, max_acceleration=1e-3,
                                         sample_period_s=1e-3)),
    "map_8000x8000": (5.0, map_8000),
    "landmarks_64": (5.0, landmarks_64),
    "landmarks_33_next": (1.0, landmarks_next),
    "qp_at_the_cap": (0.2, qp_at_the_cap),
    "qp_at_the_cap_2s": (2.0, qp_at_the_cap),
    "kkt_at_the_cap": (0.05, lambda: with_config(qp_at_the_cap(), qp_solver="kkt")),
    "bezier_at_the_cap": (0.05, lambda: with_config(qp_at_the_cap(999), smoother="bezier")),
}


def run_case(name: str) -> dict:
    """In the child: build the case, plan once, return what happened."""
    limit_s, build = CASES[name]
    case = build()
    cfg = dict(case["config"], time_limit_s=limit_s)
    try:
        planner = Planner(PlannerConfig(**cfg))
    except ValueError as exc:  # a configuration rejected up front is an answer too
        return dict(status="invalid_config", message=str(exc), plan_s=0.0,
                    limit_s=limit_s)
    rows = []
    for _ in range(int(case.get("plans", 1))):
        res = planner.plan(case["grid"], case["start"], case["goal"])
        rows.append(dict(status=res.status, message=res.message[:160],
                         plan_s=res.times_ms["total"] / 1e3,
                         warm_s=res.times_ms.get("warm_up", 0.0) / 1e3,
                         stages_ms={k: round(v, 1) for k, v in res.times_ms.items()
                                    if k != "warm_up"}))
        if res.status == "ok":
            break
    return dict(rows[0], limit_s=planner.config.time_limit_s, next=rows[1:],
                cells=case["grid"].width * case["grid"].height)


def _rss_kib(pid: int) -> int:
    try:
        with open(f"/proc/{pid}/status") as f:
            for line in f:
                if line.startswith("VmRSS:"):
                    return int(line.split()[1])
    except OSError:
        pass
    return 0


def supervise(name: str, rss_cap_gib: float, wall_cap_s: float | None) -> dict:
    """Run one case in a child process; poll its RSS; kill it above the caps."""
    proc = subprocess.Popen([sys.executable, __file__, "--child", name],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    t0, peak, killed = time.perf_counter(), 0, ""
    limit_s = CASES[name][0]
    cap_s = wall_cap_s if wall_cap_s is not None else max(120.0, 10 * limit_s + 30)
    while proc.poll() is None:
        peak = max(peak, _rss_kib(proc.pid))
        elapsed = time.perf_counter() - t0
        if peak > rss_cap_gib * 2 ** 20:
            killed = f"killed (RSS > {rss_cap_gib:g} GiB after {elapsed:.1f} s)"
        elif elapsed > cap_s:
            killed = f"killed (wall > {cap_s:g} s)"
        if killed:
            proc.kill()
            break
        time.sleep(0.02)
    out, err = proc.communicate()
    wall = time.perf_counter() - t0
    if killed:
        return dict(case=name, status=killed, plan_s=float("nan"), wall_s=wall,
                    peak_mib=peak / 1024, limit_s=limit_s, message="")
    try:
        row = json.loads(out.strip().splitlines()[-1])
    except (ValueError, IndexError):
        tail = (err.strip().splitlines() or ["no output"])[-1]
        return dict(case=name, status=f"crashed (exit {proc.returncode})", plan_s=float("nan"),
                    wall_s=wall, peak_mib=peak / 1024, limit_s=limit_s, message=tail[:160])
    row.update(case=name, wall_s=wall, peak_mib=max(peak, row.pop("maxrss_kib", 0)) / 1024)
    return row


def prepare_pieces(n: int, repeats: int) -> None:
    """Time each piece of the preparation of an n x n blocks map (see the module doc)."""
    from biastar_ms_ros.planning import inflation as infl
    from biastar_ms_ros.planning.labels import free_labels
    from biastar_ms_ros.planning.map_key import map_key
    from biastar_ms_ros.planning.search import SearchGrid
    from biastar_ms_ros.planning.warmup import warm_up
    warm_up()
    data = blocks_map(n, max(1, 400 * n * n // 8000 ** 2), 40, seed=1)
    radius_m = 0.2
    grid = _grid(data)
    occupied = grid.occupied()
    blocked = infl.disk_dilation(occupied, radius_m / RES)

    def fresh_key() -> tuple:
        return map_key(_grid(data))  # a new map object: its key is computed again

    pieces: list[tuple[str, Callable[[], object]]] = [
        ("map_key (SHA-256 of the cells)", fresh_key),
        ("GridMap.occupied", grid.occupied),
        ("disk_dilation (4 cells)", lambda: infl.disk_dilation(occupied, radius_m / RES)),
        ("free_labels", lambda: free_labels(blocked)),
        ("SearchGrid.from_blocked", lambda: SearchGrid.from_blocked(blocked)),
        ("inflate (occupied + dilation + labels)", lambda: infl.inflate(grid, radius_m)),
        ("Planner.prepare (key + inflate + search grid)",
         lambda: Planner(PlannerConfig(robot_radius_m=radius_m)).prepare(_grid(data))),
    ]
    print(f"map preparation pieces, {n} x {n} cells, radius {radius_m} m at {RES} m: best and "
          f"median of {repeats}, wall s and this thread's CPU s (the load: os.getloadavg "
          f"{os.getloadavg()[0]:.1f})")
    print(f"  {'piece':48s} {'wall':>7s} {'median':>7s} {'cpu':>7s} {'median':>7s}")
    for name, fn in pieces:
        wall, cpu = [], []
        for _ in range(repeats):
            t, c = time.perf_counter(), time.thread_time()
            fn()
            cpu.append(time.thread_time() - c)
            wall.append(time.perf_counter() - t)
        print(f"  {name:48s} {min(wall):7.3f} {float(np.median(wall)):7.3f} {min(cpu):7.3f} "
              f"{float(np.median(cpu)):7.3f}", flush=True)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--prepare", type=int, default=0, metavar="N",
                    help="time the pieces of an N x N map's preparation instead")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--cases", default=",".join(CASES))
    ap.add_argument("--rss-cap-gib", type=float, default=6.0)
    ap.add_argument("--wall-cap-s", type=float, default=None)
    ap.add_argument("--child", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.prepare:
        prepare_pieces(args.prepare, args.repeats)
        return 0
    if args.child:
        row = run_case(args.child)
        row["maxrss_kib"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
        print(json.dumps(row))
        return 0
    names = [n for n in args.cases.split(",") if n]
    unknown = [n for n in names if n not in CASES]
    if unknown:
        ap.error(f"unknown case(s) {', '.join(unknown)}; known: {', '.join(CASES)}")
    header = (f"{'case':22s} {'limit s':>8s} {'plan s':>8s} {'within':>7s} {'warm s':>7s} "
              f"{'proc s':>7s} {'peak MiB':>9s}  status / message")
    print(header)
    print("-" * len(header))

    def line(label: str, limit: float, r: dict, proc: str, peak: str) -> None:
        plan_s = r["plan_s"]
        within = ("yes" if plan_s <= limit * 1.1 + 0.05 else "NO") if np.isfinite(plan_s) \
            else "-"
        msg = f"{r['status']}" + (f": {r['message']}" if r.get("message") else "")
        print(f"{label:22s} {limit:8.2f} {plan_s:8.2f} {within:>7s} {r.get('warm_s', 0.0):7.2f} "
              f"{proc:>7s} {peak:>9s}  {msg[:110]}", flush=True)
        if r.get("stages_ms"):
            stages = ", ".join(f"{k} {v / 1e3:.2f} s" for k, v in r["stages_ms"].items())
            print(f"{'':22s} stages: {stages}", flush=True)

    for name in names:
        r = supervise(name, args.rss_cap_gib, args.wall_cap_s)
        line(name, r["limit_s"], r, f"{r['wall_s']:.1f}", f"{r['peak_mib']:.0f}")
        for i, nxt in enumerate(r.get("next", []), start=2):  # later plans, same process
            line(f"  plan {i}", r["limit_s"], nxt, "", "")
    return 0


if __name__ == "__main__":
    sys.exit(main())
