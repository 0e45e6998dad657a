"""The command-line map tools (biastar_ms_ros/map_tools.py): ``biastar-costmap`` and the
demo map writer, and the console scripts setup.py declares."""
from __future__ import annotations

import importlib
import re
from pathlib import Path

import numpy as np

from biastar_ms_ros.io import load_map_server_yaml
from biastar_ms_ros.io.paper_maps import DEMO_MAP_YAML
from biastar_ms_ros.map_tools import costmap_main, main
from biastar_ms_ros.planning.costmap import inflate_to_costmap

REPO = Path(__file__).resolve().parents[1]


def test_costmap_yaml_round_trip_and_console_script(tmp_path, capsys):
    out = tmp_path / "demo_costmap.yaml"
    assert costmap_main([str(DEMO_MAP_YAML), str(out), "--robot-radius", "0.15"]) == 0
    assert "lethal" in capsys.readouterr().out
    want = inflate_to_costmap(load_map_server_yaml(DEMO_MAP_YAML), 0.15)
    got = load_map_server_yaml(out)
    assert np.array_equal(got.data, want.data)
    assert (got.resolution, got.origin_x, got.origin_y) == \
        (want.resolution, want.origin_x, want.origin_y)
    assert costmap_main([str(tmp_path / "missing.yaml"), str(out)]) == 2
    assert costmap_main([str(DEMO_MAP_YAML), str(out), "--inflation-radius", "0.01"]) == 2
    assert "below the inscribed radius" in capsys.readouterr().err


def test_write_demo_regenerates_the_bundled_demo_map_byte_for_byte(tmp_path, capsys):
    assert main(["write-demo", str(tmp_path)]) == 0
    assert str(tmp_path / "demo.yaml") in capsys.readouterr().out
    for name in ("demo.yaml", "demo.pgm"):
        assert (tmp_path / name).read_bytes() == (DEMO_MAP_YAML.parent / name).read_bytes()


def test_map_tools_costmap_subcommand_and_help(tmp_path, capsys):
    out = tmp_path / "c.yaml"
    assert main(["costmap", str(DEMO_MAP_YAML), str(out)]) == 0
    assert np.array_equal(load_map_server_yaml(out).data,
                          inflate_to_costmap(load_map_server_yaml(DEMO_MAP_YAML), 0.2).data)
    assert main([]) == 0 and "write-demo" in capsys.readouterr().out


def test_every_console_script_in_setup_py_resolves_to_a_callable():
    """A moved main() (costmap's, paper_maps') must not leave a console script pointing at
    nothing."""
    text = (REPO / "setup.py").read_text()
    scripts = re.findall(r'"([\w-]+) = ([\w.]+):(\w+)"', text)
    assert ("biastar-costmap", "biastar_ms_ros.map_tools", "costmap_main") in scripts
    for name, module, attr in scripts:
        if module.startswith("biastar_ms_ros.ros"):
            continue  # needs rclpy: the ROS tests start those entry points
        assert callable(getattr(importlib.import_module(module), attr)), name
