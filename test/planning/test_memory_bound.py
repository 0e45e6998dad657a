"""Peak memory of a plan against the bound docs/robustness.md states (issue 25 item 6), in a
subprocess of its own, measured with ``/proc/self/status`` (VmRSS, VmHWM after resetting it
through ``/proc/self/clear_refs``) on a 2500 x 2500 map, the formula scaled to its cells.

Bytes per padded cell beyond the map's own cells (1 B), from docs/robustness.md ("Memory"),
the same for both modes: preparation 7 (occupancy: obstacles, inflated cells, which the
search grid shares, and move bytes, 1 B each, int32 labels; costmap: the lethal cells, shared
the same way, move bytes and the search grid's coded multipliers, 1 B each, int32 labels:
the multipliers are one uint8 code per cell into a 256-entry float64 table, no float64
grid); a plan at most 25
(per search side 8 of g and 4 of the indexed heap's slot index, two sides; 1 for the
expanded-cell mask), plus the open list (24 B per entry) and the closed list and path walk
(12 B per expansion), small here.
"""
from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
SIDE = 2500
CELLS = SIDE * SIDE
MIB = 2 ** 20
#: bytes per cell (docs/robustness.md): kept by a prepared map, and its plan's peak above it;
#: a costmap holds the occupancy bound (issue 25 item 6: it kept 15 B/cell, 23 while building).
PREPARED_B = {"occupancy": 7, "costmap": 7}
PLAN_B = {"occupancy": 7 + 25, "costmap": 7 + 25}
SLACK = 24 * MIB  # allocator and interpreter noise, lists of the path, the search's heap

CHILD = r"""
import gc, json, sys
import numpy as np
from biastar_ms_ros.planning.grid import GridMap
from biastar_ms_ros.planning.planner import Planner, PlannerConfig
from biastar_ms_ros.planning.warmup import ensure_warm

def vm(field):
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith(field + ":"):
                return int(line.split()[1]) * 1024
kind, side = sys.argv[1], int(sys.argv[2])
ensure_warm()
rng = np.random.default_rng(6)
data = (rng.integers(0, 60, size=(side, side)) if kind == "costmap"
        else np.zeros((side, side))).astype(np.int8)
for r, c in rng.integers(20, side - 30, size=(side // 10, 2)):
    data[r:r + 8, c:c + 8] = 100
grid = GridMap(width=side, height=side, resolution=0.05, data=data)
del data
gc.collect()
planner = Planner(PlannerConfig(map_kind=kind, robot_radius_m=0.1, time_limit_s=600.0,
                                smoother="none"))
start, goal = grid.cell_to_world(5, 5), grid.cell_to_world(side - 5, side - 5)
before = vm("VmRSS")
with open("/proc/self/clear_refs", "w") as f:
    f.write("5")  # VmHWM := VmRSS
planner.prepare(grid)
gc.collect()
prepared = vm("VmRSS")
with open("/proc/self/clear_refs", "w") as f:
    f.write("5")
res = planner.plan(grid, start, goal)
print(json.dumps(dict(status=res.status, before=before, prepared=prepared,
                      peak=vm("VmHWM"), expanded=int(res.metrics.get("expanded", 0)))))
"""


def _measure(kind: str) -> dict:
    # The child is a fresh process: its VmHWM is this plan's peak, nothing to reset here.
    env = dict(os.environ, PYTHONPATH=str(REPO))
    out = subprocess.run([sys.executable, "-c", CHILD, kind, str(SIDE)], capture_output=True,
                         text=True, env=env, cwd=REPO, timeout=600)
    assert out.returncode == 0, out.stderr[-2000:]
    return json.loads(out.stdout.strip().splitlines()[-1])


@pytest.mark.parametrize("kind", ["occupancy", "costmap"])
def test_peak_memory_of_a_plan_is_within_the_stated_bound(kind):
    m = _measure(kind)
    assert m["status"] == "ok"
    kept = m["prepared"] - m["before"]
    # Issue 25 item 6: a prepared costmap kept 23 B/cell (the cost layer's float64 copy and
    # the search grid's), then 15 (the search grid's padded float64 multipliers); now 7.
    assert kept <= PREPARED_B[kind] * CELLS + SLACK, f"{kept / CELLS:.1f} B/cell kept"
    peak = m["peak"] - m["prepared"]
    assert peak <= (PLAN_B[kind] - PREPARED_B[kind]) * CELLS + SLACK, \
        f"{peak / CELLS:.1f} B/cell above the prepared map"
    assert m["peak"] - m["before"] <= PLAN_B[kind] * CELLS + SLACK
