"""A configured warm-up loads its pipeline's kernels, and only those (issue 23 target 3: the
node's fixed memory).  Each case runs in a fresh process (in this one, the session's
warm-up has loaded every kernel): ``warm_up(config)``, then plans of that configuration
through its map kind; no plan may compile or load a kernel signature the warm-up did not,
and the warm-up loads fewer than the whole warm-up does."""
from __future__ import annotations

import json

import pytest
from dispatcher_probe import SIGNATURES, run_python

PROBE = SIGNATURES + r'''

from biastar_ms_ros.planning import planner as pl, warmup
from biastar_ms_ros.planning.grid import GridMap
cfg = pl.PlannerConfig(robot_radius_m=0.1, **json.loads(sys.argv[1]))
MUTATION
warmup.warm_up(cfg)
before = signatures()
rng = np.random.default_rng(1)
data = np.zeros((80, 80), np.int8)
for r, c in rng.integers(5, 70, size=(25, 2)):
    data[r:r + 5, c:c + 5] = 100
if cfg.map_kind == "costmap":
    data[40:60, :] = np.where(data[40:60, :] == 0, 40, data[40:60, :])
grid = GridMap(width=80, height=80, resolution=0.05, data=data)
planner = pl.Planner(cfg, warm_up=None)
for start, goal in [((0.1, 0.1, 0.0), (3.9, 3.9, 1.0)), ((3.9, 0.1, 0.0), (0.1, 3.9, 2.0)),
                    ((0.1, 2.0, 0.0), (3.9, 2.1, 0.0))]:
    res = planner.plan(grid, start, goal)
    assert res.status == "ok", (res.status, res.message)
after = signatures()
print(json.dumps(dict(
    new={k: [before.get(k, 0), n] for k, n in after.items() if n > before.get(k, 0)},
    loaded=sum(before.values()), modules=sorted(m for m in ("osqp", "matplotlib")
                                                if m in sys.modules))))
'''

FULL = r'''
import json, sys
from numba.core.registry import CPUDispatcher
from biastar_ms_ros.planning import warmup
warmup.warm_up()
print(sum(len(v.signatures) for mod in list(sys.modules.values()) if mod is not None
          and getattr(mod, "__name__", "").startswith("biastar_ms_ros")
          for v in list(vars(mod).values()) if isinstance(v, CPUDispatcher)))
'''


def run_probe(config: dict, mutation: str = "") -> dict:
    return json.loads(run_python(PROBE.replace("MUTATION", mutation), json.dumps(config)))


@pytest.fixture(scope="module")
def full_count() -> int:
    """Kernel signatures the whole warm-up loads."""
    return int(run_python(FULL))


CONFIGS = [
    dict(),  # the default: optimized, paper critical nodes, minimum snap (banded)
    dict(map_kind="costmap"),  # auto = weighted A* on the cost grid
    dict(algorithm="bounded", smoother="corridor"),  # jps + landmarks + theta; the corridor
    dict(algorithm="astar", critical_method="farthest", smoother="bezier"),
    dict(algorithm="bidirectional", stop_rule="exact", qp_solver="osqp", landmarks=2),
    dict(map_kind="costmap", algorithm="bounded", smoother="none"),
]


@pytest.mark.parametrize("config", CONFIGS, ids=lambda c: ",".join(f"{k}={v}" for k, v in
                                                                    c.items()) or "default")
def test_a_configured_warm_up_covers_its_plans_and_loads_less_than_all(config, full_count):
    got = run_probe(config)
    assert got["new"] == {}, got["new"]  # every kernel its plans use was loaded up front
    assert 0 < got["loaded"] < full_count, (got["loaded"], full_count)
    assert "matplotlib" not in got["modules"]
    if config.get("qp_solver") != "osqp" and config.get("smoother") != "corridor":
        assert "osqp" not in got["modules"]  # only the pipelines that solve with OSQP


def test_the_probe_sees_a_part_left_out():
    """The check above can fail: without the smoothing part, the plans load its kernels."""
    got = run_probe({}, "_parts = warmup.pipeline_parts\n"
                        "warmup.pipeline_parts = lambda c: frozenset(\n"
                        "    p for p in _parts(c) if not p.startswith('smoothing'))")
    assert got["new"] and any("polynomial" in k or "smoothing" in k for k in got["new"]), got


def test_a_pipeline_warmed_later_is_warmed_once_and_reported():
    """A plan with a pipeline the process has not warmed warms it before its time limit
    (``times_ms['warm_up']``) and logs it; the next plan of it does nothing."""
    code = r'''
import json, logging
import numpy as np
from biastar_ms_ros.planning import planner as pl, warmup
from biastar_ms_ros.planning.grid import GridMap
warmup.warm_up(pl.PlannerConfig())
records = []
logging.getLogger("biastar_ms_ros.planning.planner").addHandler(
    type("H", (logging.Handler,), {"emit": lambda self, r: records.append(r.getMessage())})())
logging.getLogger("biastar_ms_ros.planning.planner").setLevel(logging.INFO)
g = GridMap(width=20, height=20, resolution=0.05, data=np.zeros((20, 20), np.int8))
p = pl.Planner(pl.PlannerConfig(robot_radius_m=0.0))
same = p.plan(g, (0.1, 0.1), (0.9, 0.9))
cfg = pl.PlannerConfig(robot_radius_m=0.0, smoother="corridor", critical_method="theta")
a, b = p.plan(g, (0.1, 0.1), (0.9, 0.9), config=cfg), p.plan(g, (0.1, 0.1), (0.9, 0.5), config=cfg)
print(json.dumps([same.times_ms, a.status, a.times_ms, b.times_ms, records]))
'''
    same, status, times_a, times_b, records = json.loads(run_python(code))
    assert "warm_up" not in same  # the default pipeline was warmed
    assert status == "ok" and times_a["warm_up"] > 0 and "warm_up" not in times_b
    assert sum("compiled kernels of this plan's pipeline ready" in r for r in records) == 1


def test_released_compiler_pages_come_back_when_llvm_runs_again():
    """After :func:`~biastar_ms_ros.planning.code_pages.release_compiler_code` LLVM's code is
    not resident, and LLVM still works: a kernel compiled afterwards (no cache) gives the
    right result, and the pages it brought back are released again."""
    code = r'''
import json
import numba, numpy as np
from biastar_ms_ros.planning import code_pages, planner as pl, warmup
warmup.warm_up(pl.PlannerConfig())
def resident():
    return sum(m["rss_kib"] for m in code_pages.compiler_mappings()
               if "w" not in m["perms"] and m["private_kib"] == 0) / 1024.0
first = code_pages.release_compiler_code()
after = resident()
fresh = numba.njit(lambda a: (a * a).sum())  # compiled now: LLVM runs again
value = float(fresh(np.arange(5.0)))
back = resident()
again = code_pages.release_compiler_code()
kept = [m for m in code_pages.compiler_mappings() if "w" in m["perms"] or m["private_kib"]]
print(json.dumps(dict(first=first, after=after, value=value, back=back, again=again,
                      kept=sum(m["rss_kib"] for m in kept))))
'''
    got = json.loads(run_python(code))
    assert got["first"] > 20 and got["after"] < 1.0, got  # tens of MiB released
    assert got["value"] == 30.0
    assert got["back"] > 1.0 and got["again"] > 1.0, got  # mapped back, released again
    assert got["kept"] > 0  # the library's own data (relocated, writable) is never released
