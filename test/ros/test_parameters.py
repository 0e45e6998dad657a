"""The node's parameter table (ros/parameters.py) is generated from the configuration's field
specs (planning/config.py), and config/planner.yaml is checked against it."""
from __future__ import annotations

from pathlib import Path

import yaml

from biastar_ms_ros.planning.config import config_fields, parameter_name
from biastar_ms_ros.planning.planner import PlannerConfig
from biastar_ms_ros.ros.parameters import CONFIG_PARAMS, PARAMETERS, yaml_problems

PLANNER_YAML = Path(__file__).resolve().parents[2] / "config" / "planner.yaml"


def _yaml_params() -> dict:
    return yaml.safe_load(PLANNER_YAML.read_text())["planner"]["ros__parameters"]


def test_every_config_field_is_its_parameter_with_the_specs_range_and_choices():
    table = {p.name: p for p in PARAMETERS}
    for f, s in config_fields(PlannerConfig):
        p = table[parameter_name(f)]
        assert p.field == f.name and p.default == f.default
        assert s.description in p.description
        if s.kind is float:
            assert p.float_range == s.range and p.int_range is None, p.name
        elif s.kind is int:
            assert p.int_range == s.range and p.float_range is None, p.name
        assert p.choices == s.choices, p.name
    # the flat names users know stay valid
    assert {"algorithm", "smoother", "robot_radius", "sample_period", "tolerance",
            "max_planning_time", "max_collision_fixes", "corridor_ramp_fraction"} <= set(table)
    assert CONFIG_PARAMS["robot_radius"] == "robot_radius_m"


def test_the_shipped_params_file_passes_the_yaml_check():
    assert yaml_problems(_yaml_params()) == []


def test_the_yaml_check_names_every_problem():
    bad = dict(_yaml_params(), robot_radius="big", landmarks=99, smoother="spline",
               no_such_parameter=1)
    found = yaml_problems(bad)
    assert "unknown parameter 'no_such_parameter'" in found
    assert any(e.startswith("robot_radius must be a float") for e in found), found
    assert any(e.startswith("landmarks must lie in [0, 64]") for e in found), found
    # ranges and types pass: the configuration's own rule names the rest
    only = yaml_problems(dict(_yaml_params(), smoother="spline"))
    assert len(only) == 1 and only[0].startswith("smoother must be one of"), only
    assert yaml_problems(dict(_yaml_params(), cost_weight=2)) == []  # an int for a float
