"""Issue 16 in stage 3 (smoothing): the time limit and cancel flag, sample caps, parameter
ranges, the published path sampled by arc length, tolerances that scale with the map."""

from __future__ import annotations

import numpy as np
import pytest

from biastar_ms_ros.io.paper_maps import demo_scenario
from biastar_ms_ros.planning.budget import Budget, PlanInterrupted
from biastar_ms_ros.planning.planner import Planner, PlannerConfig
from biastar_ms_ros.planning.polyline import densify_polyline
from biastar_ms_ros.planning.smoothing import smooth_safe
from biastar_ms_ros.planning.smoothing.registry import SMOOTHER_CLASSES, SMOOTHERS
from biastar_ms_ros.planning.trajectory import MAX_SAMPLES, Limits


ZIGZAG = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [2.0, 1.5], [3.0, 0.0], [4.5, 0.2]])


def always_free(xy: np.ndarray) -> np.ndarray:
    return np.ones(len(xy), bool)


@pytest.mark.parametrize("method", ["minimum_snap", "corridor"])
def test_smoothing_checks_the_budget(method):
    calls = []

    def stop() -> bool:
        calls.append(1)
        return True

    with pytest.raises(PlanInterrupted) as exc:
        smooth_safe(ZIGZAG, Limits(), always_free, 0.025, method=method, budget=Budget(None, stop))
    assert calls and exc.value.status == "cancelled" and exc.value.stage == "smoothing"


class CountingCancel:
    """A cancel flag that says True at its ``fire_at``-th call (never when 0)."""

    def __init__(self, fire_at: int = 0):
        self.calls, self.fire_at = 0, fire_at

    def __call__(self) -> bool:
        self.calls += 1
        return self.fire_at > 0 and self.calls >= self.fire_at


@pytest.mark.parametrize("smoother", ["minimum_snap", "corridor"])
def test_cancel_during_smoothing_is_reported_as_cancelled(smoother):
    grid, start, goal = demo_scenario()
    planner = Planner(PlannerConfig(smoother=smoother))
    dry = CountingCancel()
    assert planner.plan(grid, start, goal, cancel=dry).ok
    # the last poll of a plan is the clearance metric's (issue 25 item 3: it polls the budget
    # once per 2^16 cells scanned, once here), the one before it the smoothing's last:
    # cancelling at either stops the plan there, with no trajectory
    for fire_at, message in ((dry.calls - 1, "cancelled during smoothing"),
                             (dry.calls, "cancelled during metrics (min_clearance_m)")):
        r = planner.plan(grid, start, goal, cancel=CountingCancel(fire_at))
        assert r.status == "cancelled" and r.message == message, (fire_at, r.message)
        assert r.trajectory is None and len(r.smoothed) == 0


@pytest.mark.parametrize("field, value", [
    ("sample_period_s", 1e-5), ("sample_period_s", 11.0), ("max_velocity", 1e-6),
    ("max_velocity", 1e300), ("max_acceleration", 1e-9), ("max_acceleration", 1e4),
    ("corridor_ramp_fraction", 1e-3), ("corridor_ramp_fraction", 11.0)])
def test_absurd_smoothing_parameters_are_rejected(field, value):
    errors = PlannerConfig(**{field: value}).validate()
    assert any(e.startswith(f"{field} must be in [") for e in errors), errors
    with pytest.raises(ValueError, match=field):
        Planner(PlannerConfig(**{field: value}))


@pytest.mark.parametrize("value", [0.0, -0.5, float("nan"), float("inf")])
def test_non_positive_or_non_finite_ramp_fraction_is_rejected(value):
    errors = PlannerConfig(corridor_ramp_fraction=value).validate()
    # one reason, from the field's spec: "must be in [0.01, 10]" or "must be a finite number"
    assert len(errors) == 1 and errors[0].startswith("corridor_ramp_fraction must be"), errors


def test_sample_count_is_capped_with_a_clear_reason():
    line = np.array([[0.0, 0.0], [500.0, 0.0]])
    # 500 m at 1e-3 m/s: 5e5 s; every 0.1 s = 5e6 samples > the cap
    for method in SMOOTHERS:
        r = smooth_safe(line, Limits(1e-3, 1e-3), always_free, 0.25, method=method,
                        sample_period_s=0.1)
        assert r.status == "invalid_input", method
        assert "samples" in r.message and f"{MAX_SAMPLES:.0e}" in r.message, r.message


@pytest.mark.parametrize("cls", [c for c in SMOOTHER_CLASSES if c.max_control_points is not None],
                         ids=lambda c: c.name)
def test_control_point_count_is_capped(cls):
    n = cls.max_control_points + 1
    zigzag = np.column_stack((np.arange(n) * 0.1, 0.1 * (np.arange(n) % 2)))
    r = smooth_safe(zigzag, Limits(), always_free, 0.025, method=cls.name)
    assert r.status == "invalid_input" and f"{n} control points" in r.message
    for uncapped in (c for c in SMOOTHER_CLASSES if c.max_control_points is None):  # O(K)
        ok = smooth_safe(zigzag, Limits(), always_free, 0.025, method=uncapped.listed_name)
        assert ok.status == "ok"


def test_planner_maps_the_sample_cap_to_invalid_input():
    grid, start, goal = demo_scenario()
    # in range, but 14 m at 1 mm/s sampled every 1 ms is 1.4e7 samples
    r = Planner(PlannerConfig(max_velocity=1e-3, max_acceleration=1e-3,
                              sample_period_s=1e-3)).plan(grid, start, goal)
    assert r.status == "invalid_input" and "samples" in r.message


@pytest.mark.parametrize("smoother", SMOOTHERS)
@pytest.mark.parametrize("period, v", [(1.0, 0.5), (10.0, 0.5), (0.1, 20.0)])
def test_published_path_is_sampled_by_arc_length_and_its_chords_are_free(smoother, period, v):
    grid, start, goal = demo_scenario()
    planner = Planner(PlannerConfig(smoother=smoother, sample_period_s=period, max_velocity=v))
    r = planner.plan(grid, start, goal)
    assert r.ok, r.message
    path = r.smoothed[:, :2]
    gaps = np.hypot(*np.diff(path, axis=0).T)
    assert gaps.max() <= grid.resolution * (1 + 1e-9)
    if r.metrics["collision_free"]:
        inflated = planner.prepare(grid)
        assert inflated.points_free(densify_polyline(path, 0.25 * grid.resolution)).all()
    # the trajectory stays timed at the period asked for
    assert np.allclose(np.diff(r.trajectory.t)[:-1], period)


@pytest.mark.parametrize("method", ["minimum_snap", "none"])
def test_merge_tolerance_scales_with_the_cell_size(method):
    """A polyline on a 1e-7 m grid (GridMap now rejects such maps, the smoother must still
    not merge their nodes): with the old fixed 1e-6 m tolerance every point merged into
    the start and the 'trajectory' stayed there."""
    pts = ZIGZAG * 1e-7
    r = smooth_safe(pts, Limits(), always_free, 0.25e-7, method=method, sample_period_s=1e-3)
    assert r.status == "ok" and len(r.control_points) >= len(pts)
    assert np.allclose(r.trajectory.positions()[-1], pts[-1], rtol=0, atol=1e-15)
    assert r.path.shape[0] > len(pts) and np.hypot(*np.diff(r.path, axis=0).T).max() <= 0.5e-7 * (1 + 1e-9)
