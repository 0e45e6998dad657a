"""The cases of issue 25 ("every request answered, every stage bounded") and issue 22
target 4 (republished costmaps), one process per case, figures printed.

    python benchmarks/bench_robustness.py [--cases republished_2000,...]

Cases (5 cm cells unless said):

* ``republished_2000`` (issue 22 target 4, issue 25 item 2): a 2000 x 2000 map with square
  obstacles, ``balanced`` (4 landmarks), a 0.3 s limit; before each of 8 goals the identical
  map arrives again as a new ``GridMap`` and is prepared (as the node does with every
  message). Before: every plan ``timeout`` (the landmark set-up started over).
* ``prepare_race_6000`` (item 2): a 6000 x 6000 costmap is current; the next one (one cell
  changed) is being prepared on another thread when a plan on the current one starts, with
  a 0.2 s limit and cancel set at 0.1 s. Before: 0.86 s (it waited for the build, then
  rebuilt its own map).
* ``theta_costmap_8000`` (item 4): an 8000 x 8000 costmap, ``critical_method: theta``, a
  0.05 s limit, a 0.3 m path, 5 plans after the map's preparation. Before: every plan
  ``timeout`` (the cost grid was scanned twice per plan in stage 2).
* ``clearance_40x50000``, ``clearance_1x100000`` (item 3): a 2.5 m plan on an obstacle-free
  strip, a 1 s limit. Before: ``ok`` after 3.0 s and 12.3 s (the ``min_clearance_m`` ring
  scan visited rings outside the map and polled nothing).
* ``peak_occupancy``, ``peak_costmap`` (item 6): a corner-to-corner plan on an N-cell map
  (``--cells``, default 10^7; the cap is 10^8), peak RSS (VmHWM) against the bound of
  docs/robustness.md.

Numbers depend on the machine's load; the statuses do not. Run it alone for numbers to
compare.
"""
from __future__ import annotations

import argparse
import json
import resource
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Callable

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from biastar_ms_ros.planning.costmap import inflate_to_costmap  # noqa: E402
from biastar_ms_ros.planning.grid import GridMap  # noqa: E402
from biastar_ms_ros.planning.planner import Planner, PlannerConfig  # noqa: E402

RES = 0.05


def _grid(data: np.ndarray, res: float = RES) -> GridMap:
    return GridMap(width=data.shape[1], height=data.shape[0], resolution=res, data=data)


def _blocks(h: int, w: int, n: int, block: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    data = np.zeros((h, w), np.int8)
    if n:
        rows = rng.integers(0, max(1, h - block), n)
        cols = rng.integers(0, max(1, w - block), n)
        for r, c in zip(rows, cols):
            data[r:r + block, c:c + block] = 100
    return data


def _row(res, t_wall: float) -> dict:
    return dict(status=res.status, message=res.message[:120], wall_s=round(t_wall, 3),
                plan_s=round(res.times_ms.get("total", 0.0) / 1e3, 3),
                stages_ms={k: round(v, 1) for k, v in res.times_ms.items()
                           if k not in ("total", "warm_up")})


def _timed_plan(planner: Planner, grid: GridMap, start, goal, **kw) -> dict:
    t = time.perf_counter()
    res = planner.plan(grid, start, goal, **kw)
    return _row(res, time.perf_counter() - t)


def _copy(grid: GridMap) -> GridMap:
    return GridMap(width=grid.width, height=grid.height, resolution=grid.resolution,
                   origin_x=grid.origin_x, origin_y=grid.origin_y, data=np.array(grid.data))


def republished_2000() -> list[dict]:
    data = _blocks(2000, 2000, 600, 20, seed=3)
    data[:40, :40] = 0
    data[-40:, -40:] = 0
    grid = _grid(data)
    planner = Planner(PlannerConfig(algorithm="balanced", robot_radius_m=0.1, time_limit_s=0.3,
                                    smoother="none"))
    planner.prepare(grid)
    start, goal = grid.cell_to_world(10, 10), grid.cell_to_world(1990, 1990)
    rows = []
    for _ in range(8):
        copy = _copy(grid)  # a new message with the same cells
        t = time.perf_counter()
        planner.prepare(copy)
        prep = time.perf_counter() - t
        row = _timed_plan(planner, copy, start, goal)
        row["prepare_s"] = round(prep, 3)
        rows.append(row)
    return rows


def _costmap(n: int, seed: int) -> GridMap:
    return inflate_to_costmap(_grid(_blocks(n, n, n // 20, 30, seed)), 0.2, 0.6, 3.0)


def prepare_race_6000() -> list[dict]:
    g1 = _costmap(6000, seed=4)
    d2 = np.array(g1.data)
    d2[0, 0] = 100
    g2 = _grid(d2)
    planner = Planner(PlannerConfig(map_kind="costmap", algorithm="astar", time_limit_s=0.2,
                                    smoother="none"))
    planner.prepare(g1)
    free = np.argwhere(g1.data[2990:3010, 2990:3010] == 0)
    (r0, c0), (r1, c1) = free[0] + 2990, free[-1] + 2990
    planner.plan(g1, g1.cell_to_world(r0, c0), g1.cell_to_world(r1, c1))  # warm
    prep = threading.Thread(target=planner.prepare, args=(g2,))
    prep.start()
    time.sleep(0.05)  # the build of the next map is under way
    cancel = threading.Event()
    threading.Timer(0.1, cancel.set).start()
    row = _timed_plan(planner, g1, g1.cell_to_world(r0, c0), g1.cell_to_world(r1, c1),
                      cancel=cancel)
    row["next_map_building"] = prep.is_alive()
    prep.join()
    return [row]


def theta_costmap_8000() -> list[dict]:
    grid = _costmap(8000, seed=5)
    planner = Planner(PlannerConfig(map_kind="costmap", critical_method="theta",
                                    time_limit_s=0.05, smoother="none"))
    planner.prepare(grid)
    free = np.argwhere(grid.data[4000:4010, 4000:4010] == 0)
    (r0, c0), (r1, c1) = free[0] + 4000, free[-1] + 4000
    return [_timed_plan(planner, grid, grid.cell_to_world(r0, c0), grid.cell_to_world(r1, c1))
            for _ in range(5)]


def clearance_strip(h: int, w: int) -> list[dict]:
    grid = _grid(np.zeros((h, w), np.int8))
    planner = Planner(PlannerConfig(robot_radius_m=0.0, time_limit_s=1.0))
    planner.prepare(grid)
    mid = h // 2
    return [_timed_plan(planner, grid, grid.cell_to_world(mid, 10), grid.cell_to_world(mid, 60))]


def peak(map_kind: str, cells: int) -> list[dict]:
    side = int(round(cells ** 0.5))
    data = _blocks(side, side, side // 10, 8, seed=6)
    data[:20, :20] = 0
    data[-20:, -20:] = 0
    grid = _grid(data)
    if map_kind == "costmap":
        grid = inflate_to_costmap(grid, 0.1, 0.3, 3.0)
    del data
    base = _vm_kib("VmRSS")
    planner = Planner(PlannerConfig(map_kind=map_kind, robot_radius_m=0.1, time_limit_s=600.0,
                                    smoother="none"))
    row = _timed_plan(planner, grid, grid.cell_to_world(5, 5),
                      grid.cell_to_world(side - 5, side - 5))
    row.update(cells=side * side, rss_before_plan_mib=round(base / 1024, 1),
               vmhwm_mib=round(_vm_kib("VmHWM") / 1024, 1))
    return [row]


def _vm_kib(field: str) -> int:
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith(field + ":"):
                return int(line.split()[1])
    return 0


CASES: dict[str, Callable[[argparse.Namespace], list[dict]]] = {
    "republished_2000": lambda a: republished_2000(),
    "prepare_race_6000": lambda a: prepare_race_6000(),
    "theta_costmap_8000": lambda a: theta_costmap_8000(),
    "clearance_40x50000": lambda a: clearance_strip(40, 50000),
    "clearance_1x100000": lambda a: clearance_strip(1, 100000),
    "peak_occupancy": lambda a: peak("occupancy", a.cells),
    "peak_costmap": lambda a: peak("costmap", a.cells),
}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--cases", default=",".join(CASES))
    ap.add_argument("--cells", type=int, default=10 ** 7, help="peak_* map size (cells)")
    ap.add_argument("--child", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.child:
        from biastar_ms_ros.planning.warmup import ensure_warm
        ensure_warm()
        rows = CASES[args.child](args)
        print(json.dumps(dict(rows=rows, maxrss_mib=round(
            resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024, 1))))
        return 0
    for name in [n for n in args.cases.split(",") if n]:
        if name not in CASES:
            ap.error(f"unknown case {name!r}; known: {', '.join(CASES)}")
        t = time.perf_counter()
        proc = subprocess.run([sys.executable, __file__, "--child", name,
                               "--cells", str(args.cells)], capture_output=True, text=True)
        wall = time.perf_counter() - t
        try:
            out = json.loads(proc.stdout.strip().splitlines()[-1])
        except (ValueError, IndexError):
            print(f"{name}: crashed (exit {proc.returncode}): {proc.stderr.strip()[-300:]}")
            continue
        print(f"{name} (process {wall:.1f} s, max RSS {out['maxrss_mib']} MiB)")
        for i, row in enumerate(out["rows"], start=1):
            extra = {k: v for k, v in row.items()
                     if k not in ("status", "message", "wall_s", "plan_s", "stages_ms")}
            print(f"  {i}: {row['status']:9s} wall {row['wall_s']:.3f} s, plan {row['plan_s']:.3f}"
                  f" s  {row['message'][:70]}  {extra or ''}")
            print(f"     stages ms: {row['stages_ms']}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
