"""Map publisher (console script ``map_publisher``): a tiny stand-in for nav2_map_server.

Loads a map_server YAML (+ PGM/PNG image) given by the parameter
``yaml_filename`` and publishes it once on ``map`` (``nav_msgs/OccupancyGrid``)
with reliable + transient_local QoS, so subscribers that start later still get
it. The frame is the ``frame_id`` parameter (default ``map``, REP 105). An empty
``yaml_filename`` loads the map bundled with the package
(``biastar_ms_ros/data/maps/demo.yaml``). Setting ``yaml_filename`` at run time
loads and publishes the new map (a file that does not load is rejected and the
old map stays published).

With ``costmap: true`` it publishes the Nav2-style costmap of the loaded map instead
(:func:`~biastar_ms_ros.planning.costmap.inflate_to_costmap`: ``inscribed_radius``,
``inflation_radius``, ``cost_scaling_factor``, as Nav2's inflation layer), for the
planner's ``map_kind: costmap`` without Nav2 (read-only parameters).
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from nav_msgs.msg import OccupancyGrid
from rcl_interfaces.msg import ParameterDescriptor, SetParametersResult
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.utilities import remove_ros_args

from biastar_ms_ros.planning.costmap import (DEFAULT_COST_SCALING_FACTOR,
                                             DEFAULT_INFLATION_RADIUS_M, inflate_to_costmap)
from biastar_ms_ros.planning.grid import GridMap
from biastar_ms_ros.planning.map_io import MapLoadError, load_map_server_yaml
from biastar_ms_ros.planning.paper_maps import DEMO_MAP_YAML
from biastar_ms_ros.ros.conversions import grid_map_to_occupancy_grid
from biastar_ms_ros.ros.qos import LATCHED_QOS
from biastar_ms_ros.ros.entry import run_node


def resolve_map_path(yaml_filename: str) -> Path:
    """The YAML to load: ``yaml_filename`` (``~`` expanded) or the bundled demo map."""
    return Path(yaml_filename).expanduser() if yaml_filename else DEMO_MAP_YAML


class MapPublisher(Node):
    """Publishes one map_server map, latched, on ``map``."""

    def __init__(self, node_name: str = "map_publisher", **kwargs: Any) -> None:
        super().__init__(node_name, **kwargs)
        self.declare_parameter("yaml_filename", "", ParameterDescriptor(
            description="map_server YAML to publish; empty = the bundled demo map"))
        self.declare_parameter("frame_id", "map", ParameterDescriptor(
            description="header.frame_id of the published map", read_only=True))
        self.declare_parameter("topic", "map", ParameterDescriptor(
            description="topic of the OccupancyGrid (reliable, transient_local)",
            read_only=True))
        ro = dict(read_only=True)
        self.declare_parameter("costmap", False, ParameterDescriptor(
            description="publish the Nav2-style costmap of the map (inflation with "
                        "exponential decay) instead of the map", **ro))
        self.declare_parameter("inscribed_radius", 0.2, ParameterDescriptor(
            description="costmap: inscribed radius (the robot radius), m", **ro))
        self.declare_parameter("inflation_radius", DEFAULT_INFLATION_RADIUS_M,
                               ParameterDescriptor(description="costmap: m", **ro))
        self.declare_parameter("cost_scaling_factor", DEFAULT_COST_SCALING_FACTOR,
                               ParameterDescriptor(description="costmap: 1/m", **ro))
        self._pub = self.create_publisher(OccupancyGrid, self.get_parameter("topic").value,
                                          LATCHED_QOS)
        self.grid: GridMap | None = None
        self.map_path: Path | None = None
        # Raises MapLoadError at start-up: a map publisher without a map is useless.
        self._load_and_publish(str(self.get_parameter("yaml_filename").value))
        self.add_on_set_parameters_callback(self._on_set_parameters)

    def _load_and_publish(self, yaml_filename: str) -> None:
        path = resolve_map_path(yaml_filename)
        grid = load_map_server_yaml(path)
        if self.get_parameter("costmap").value:
            value = lambda name: float(self.get_parameter(name).value)  # noqa: E731
            grid = inflate_to_costmap(grid, value("inscribed_radius"), value("inflation_radius"),
                                      value("cost_scaling_factor"))
        msg = grid_map_to_occupancy_grid(grid, stamp=self.get_clock().now().to_msg(),
                                         frame_id=str(self.get_parameter("frame_id").value))
        self._pub.publish(msg)
        self.grid, self.map_path = grid, path
        self.get_logger().info(
            f"publishing {path} on '{self._pub.topic_name}': {grid.width} x {grid.height} cells, "
            f"{grid.resolution} m/cell, origin ({grid.origin_x}, {grid.origin_y}, "
            f"{grid.origin_yaw}), frame '{msg.header.frame_id}'"
            + (" (as a costmap)" if self.get_parameter("costmap").value else ""))

    def _on_set_parameters(self, params: list[Parameter]) -> SetParametersResult:
        for p in params:
            if p.name != "yaml_filename":
                continue
            try:
                self._load_and_publish(str(p.value))
            except (MapLoadError, OSError, ValueError) as exc:
                self.get_logger().error(f"cannot load map: {exc}; keeping the current map")
                return SetParametersResult(successful=False, reason=str(exc))
        return SetParametersResult(successful=True)


def main(args: list[str] | None = None) -> int:
    """``ros2 run biastar_ms_ros map_publisher --ros-args -p yaml_filename:=<map.yaml>``."""
    argv = sys.argv if args is None else list(args)
    argparse.ArgumentParser(
        prog="map_publisher", description="Publish a map_server YAML map, latched, on 'map'. "
        "--ros-args -p yaml_filename:=<map.yaml> (default: the bundled demo map)"
    ).parse_args(remove_ros_args(args=argv)[1:])
    return run_node(argv, MapPublisher, SingleThreadedExecutor, "map_publisher",
                    (MapLoadError, OSError, ValueError))


if __name__ == "__main__":
    raise SystemExit(main())
