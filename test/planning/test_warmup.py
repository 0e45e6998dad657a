"""The warm-up covers what plans compile: after :func:`~biastar_ms_ros.planning.warmup.warm_up`
(each stage's own warm-up, no planner), a battery of plans through every algorithm, critical
node method, smoother, QP solver and map kind compiles no kernel signature the warm-up did
not (checked in a fresh process: in this one, other tests have compiled everything)."""
from __future__ import annotations

import json

import pytest
from dispatcher_probe import SIGNATURES, run_python

PROBE = SIGNATURES + r'''

from biastar_ms_ros.planning import warmup
MUTATION
warmup.warm_up()
before = signatures()
from biastar_ms_ros.planning import planner as pl
from biastar_ms_ros.planning.grid import GridMap
rng = np.random.default_rng(1)
data = np.zeros((80, 80), np.int8)
for r, c in rng.integers(5, 70, size=(25, 2)):
    data[r:r + 5, c:c + 5] = 100
grid = GridMap(width=80, height=80, resolution=0.05, data=data)
configs = [dict(algorithm=a) for a in pl.ALGORITHMS]
configs += [dict(critical_method=m) for m in pl.CRITICAL_METHODS]
configs += [dict(smoother=s) for s in pl.SMOOTHERS] + [dict(qp_solver=q) for q in pl.QP_SOLVERS]
configs += [dict(stop_rule="exact"), dict(distance="octile"), dict(landmarks=2),
            dict(map_kind="costmap", landmarks=1), dict(map_kind="costmap", smoother="corridor")]
for kw in configs:
    res = pl.Planner(pl.PlannerConfig(robot_radius_m=0.1, **kw), warm_up=None).plan(
        grid, (0.1, 0.1, 0.0), (3.9, 3.9, 1.0))
    assert res.status == "ok", (kw, res.message)
after = signatures()
print(json.dumps({k: [before.get(k, 0), n] for k, n in after.items() if n > before.get(k, 0)}))
'''


def run_probe(mutation: str = "") -> dict:
    return json.loads(run_python(PROBE.replace("MUTATION", mutation)))


def test_after_the_warm_up_no_plan_compiles_a_kernel():
    assert run_probe() == {}


@pytest.mark.parametrize("stage", ["_warm_smoothing", "_warm_map"])
def test_the_probe_sees_a_stage_left_cold(stage):
    """The check above can fail: without a stage's warm-up, plans compile its kernels."""
    compiled = run_probe(f"warmup.{stage} = lambda *a: None")
    assert compiled and all(before == 0 for before, _after in compiled.values()), compiled
