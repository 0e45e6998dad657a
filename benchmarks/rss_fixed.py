"""Where the planner node's fixed memory goes before any map (issue 23 target 3: <= 200
MiB): VmRSS of a fresh process after each import and each warm-up stage, in that order.

Steps: the interpreter; numpy; numba (with llvmlite); the search package (which imports
the planning package's modules it needs); the first call of one cached kernel
(numba's code generator and runtime start: the floor of any process that runs a compiled
kernel); rclpy; scipy's modules the package imports and osqp; the planner node's own
modules; then the warm-up's stages (:mod:`biastar_ms_ros.planning.warmup`): map
preparation, search, critical nodes, smoothing. One line per step: MiB after it and added
by it. Run with the numba cache warm (a first run compiles: the compiler's memory would
show as the kernels').

    python benchmarks/rss_fixed.py
"""
from __future__ import annotations

import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]

CHILD = r"""
import importlib, json, sys
def rss():
    for line in open("/proc/self/status"):
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024.0
steps = [("python", rss())]
def step(name, fn):
    fn()
    steps.append((name, rss()))
step("numpy", lambda: importlib.import_module("numpy"))
step("numba (+ llvmlite)", lambda: importlib.import_module("numba"))
def one_kernel():
    import numpy as np
    _cells_kernel(np.zeros(3, np.int64), 5, np.zeros((3, 2), np.int64))
step("biastar_ms_ros.planning.search",
     lambda: importlib.import_module("biastar_ms_ros.planning.search"))
from biastar_ms_ros.planning.search.search_grid import _cells_kernel
step("first cached kernel call", one_kernel)
step("rclpy", lambda: importlib.import_module("rclpy"))
for m in ("scipy.sparse", "scipy.linalg", "scipy.sparse.linalg", "scipy.special",
          "scipy.ndimage", "osqp"):
    step(m, lambda m=m: importlib.import_module(m))
step("planner node modules", lambda: importlib.import_module("biastar_ms_ros.ros.planner_node"))
from biastar_ms_ros.planning import critical_nodes, search, warmup
grid = warmup._warm_grid()
box = {}
step("warm-up: map preparation", lambda: box.setdefault("inf", warmup._warm_map(grid)))
step("warm-up: search", search.warm_up)
step("warm-up: critical nodes", critical_nodes.warm_up)
step("warm-up: smoothing", lambda: warmup._warm_smoothing(grid, box["inf"]))
print(json.dumps(steps))
"""


def main() -> int:
    import json

    out = subprocess.run([sys.executable, "-c", CHILD], cwd=REPO, capture_output=True,
                         text=True, env={**__import__("os").environ, "PYTHONPATH": str(REPO)})
    if out.returncode != 0:
        print(out.stderr[-2000:])
        return 1
    steps = json.loads(out.stdout.strip().splitlines()[-1])
    prev = 0.0
    print(f"{'step':32s} {'VmRSS MiB':>10s} {'added':>7s}")
    for name, mib in steps:
        print(f"{name:32s} {mib:10.1f} {mib - prev:+7.1f}")
        prev = mib
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
