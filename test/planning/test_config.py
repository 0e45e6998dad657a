"""The planner's configuration (planning/config.py): one default, range and description per
field, composed per stage into the flat PlannerConfig, validated from the specs, and the
flat-overrides entry point a Nav2 planner server uses."""
from __future__ import annotations

import dataclasses
import math

import pytest

from biastar_ms_ros.planning import config as cfgmod
from biastar_ms_ros.planning import critical_nodes
from biastar_ms_ros.planning.budget import Budget
from biastar_ms_ros.planning.config import (PARTS, CriticalConfig, MapConfig, SearchConfig,
                                            SmoothingConfig, config_fields, parameter_name)
from biastar_ms_ros.planning.planner import BALANCED_PRESET, PlannerConfig, config_from_overrides
from biastar_ms_ros.planning.smoothing.corridor import CorridorOptions
from biastar_ms_ros.planning.smoothing import SmoothingOptions

UNITS = {"m", "s", "m/s", "m/s^2", "%", "cells", "-"}


def test_every_field_has_one_spec_whose_default_it_satisfies():
    names = [f.name for f in dataclasses.fields(PlannerConfig)]
    assert len(names) == len(set(names))
    specs = dict((f.name, s) for f, s in config_fields(PlannerConfig))
    assert set(specs) == set(names)  # no field without a spec
    d = PlannerConfig()
    for f, s in config_fields(PlannerConfig):
        assert s.unit in UNITS and s.description, f.name
        assert isinstance(f.default, s.kind), f.name
        assert (s.range is not None) == (s.kind in (int, float)), f.name
        assert (s.choices is not None) == (s.kind is str), f.name
        assert s.error(f.name, getattr(d, f.name)) == "", f.name
    assert d.validate() == []
    params = [parameter_name(f) for f in dataclasses.fields(PlannerConfig)]
    assert len(params) == len(set(params))


def test_planner_config_is_the_parts_flat_plus_the_time_limit():
    part_fields = [f.name for part in PARTS.values() for f in dataclasses.fields(part)]
    assert [f.name for f in dataclasses.fields(PlannerConfig)] == part_fields + ["time_limit_s"]
    c = PlannerConfig(algorithm="astar", smoother="corridor", robot_radius_m=0.3,
                      critical_method="theta", corridor_ramp_fraction=0.5)
    assert c.search == SearchConfig(algorithm="astar")
    assert c.smoothing == SmoothingConfig(smoother="corridor", corridor_ramp_fraction=0.5)
    assert c.map == MapConfig(robot_radius_m=0.3) and c.critical == CriticalConfig("theta")
    assert dataclasses.replace(c, weight=2.0).search.weight == 2.0 and c.weight == 1.5
    # class attributes keep the defaults (cli and bench read PlannerConfig.qp_solver etc.)
    assert PlannerConfig.qp_solver == "banded" and PlannerConfig.max_velocity == 0.5
    assert c.resolved().landmarks == BALANCED_PRESET["landmarks"] or c.algorithm != "balanced"
    b = PlannerConfig(algorithm="balanced").resolved()
    assert all(getattr(b, k) == v for k, v in BALANCED_PRESET.items())


def test_one_default_per_field_the_smoothers_own():
    """The smoother's options and the planner agree (they did not: 0.05 s vs 0.1 s, 200 vs
    20 collision fixes); the planner's values are what users always got."""
    opts, d = SmoothingOptions(), PlannerConfig()
    assert d.sample_period_s == opts.sample_period_s == 0.1
    assert d.max_collision_fixes == opts.max_insertions == 20
    assert d.qp_solver == opts.solver
    assert d.corridor_ramp_fraction == CorridorOptions.ramp_fraction


def test_smoothing_config_builds_the_options_the_planner_uses():
    s = SmoothingConfig(smoother="corridor", max_collision_fixes=7, qp_solver="kkt",
                        sample_period_s=0.2, extra_control_points=True,
                        corridor_ramp_fraction=0.7)
    budget = Budget()
    o = s.options(budget=budget)
    assert (o.method, o.max_insertions, o.solver, o.sample_period_s, o.extra_control_points,
            o.corridor.ramp_fraction, o.budget) == ("corridor", 7, "kkt", 0.2, True, 0.7, budget)


def test_critical_methods_come_from_stage_two():
    assert set(cfgmod.CRITICAL_METHODS) == set(critical_nodes.METHODS) | {"none"}


def _outside(s):
    lo, hi = s.range
    if s.kind is int:
        return [lo - 1, hi + 1, 1.5, True, "3"]
    return [hi * 2 + 1, math.nan, math.inf, "x"] + ([lo] if s.min_exclusive else [lo - 1])


@pytest.mark.parametrize("name", [f.name for f, s in config_fields(PlannerConfig)])
def test_validate_refuses_each_field_outside_its_spec_and_accepts_its_bounds(name):
    s = dict((f.name, s) for f, s in config_fields(PlannerConfig))[name]
    if s.kind is str:
        bad, good = ["no-such-name", 3], list(s.choices)
    elif s.kind is bool:
        bad, good = [1, "true", None], [True, False]
    else:
        bad = _outside(s)
        good = [s.range[1]] + ([] if s.min_exclusive else [s.range[0]])
        good = [int(v) for v in good] if s.kind is int else good
    for v in bad:
        errors = PlannerConfig(**{name: v}).validate()
        assert len(errors) == 1 and errors[0].startswith(name), (v, errors)
    for v in good:
        assert PlannerConfig(**{name: v}).validate() == [], v


def test_overrides_by_parameter_or_field_name_validated():
    c = config_from_overrides({"robot_radius": 0.35, "sample_period": 0.2, "algorithm": "astar",
                               "max_planning_time": 2.0, "landmarks": 4})
    assert isinstance(c, PlannerConfig)
    assert (c.robot_radius_m, c.sample_period_s, c.algorithm, c.time_limit_s, c.landmarks) == \
        (0.35, 0.2, "astar", 2.0, 4)
    base = PlannerConfig(smoother="corridor")
    c2 = config_from_overrides({"robot_radius_m": 0.1}, base=base)
    assert c2.smoother == "corridor" and c2.robot_radius_m == 0.1 and base.robot_radius_m == 0.2
    assert config_from_overrides({}) == PlannerConfig()
    with pytest.raises(ValueError, match="unknown planner parameter bogus"):
        config_from_overrides({"bogus": 1})
    with pytest.raises(ValueError, match="robot_radius_m must be in .*; algorithm must be one of"):
        config_from_overrides({"algorithm": "dijkstra", "robot_radius": -1.0})


def test_the_algorithm_names_beyond_the_search_are_the_planners_presets_and_auto():
    from biastar_ms_ros.planning import planner, search
    extra = set(cfgmod.ALGORITHMS) - set(search.ALGORITHMS)
    assert extra == set(planner.PRESETS) | {"auto"}
    for name in extra:  # each resolves to a search algorithm
        assert PlannerConfig(algorithm=name).resolved().algorithm in search.ALGORITHMS
