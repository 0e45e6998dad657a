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

``max_cells`` (read-only, default :data:`~biastar_ms_ros.io.MAX_MAP_CELLS` =
10^8) caps the size a map image declares, checked before it is decoded, as the CLI's
``--max-map-cells``: a larger map is refused (at start-up: one error line, exit 1; at run
time: the change is rejected and the old map stays); raise it for a real map that large.
"""
from __future__ import annotations

from pathlib import Path
from typing import Any

from nav_msgs.msg import OccupancyGrid
from rcl_interfaces.msg import IntegerRange, ParameterDescriptor, SetParametersResult
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter

from biastar_ms_ros.planning.costmap import (DEFAULT_COST_SCALING_FACTOR,
                                             DEFAULT_INFLATION_RADIUS_M, inflate_to_costmap)
from biastar_ms_ros.planning.grid import GridMap
from biastar_ms_ros.io import MAX_MAP_CELLS, MapLoadError, load_map_server_yaml
from biastar_ms_ros.io.paper_maps import DEMO_MAP_YAML
from biastar_ms_ros.ros.messages import grid_map_to_occupancy_grid
from biastar_ms_ros.ros.qos import LATCHED_QOS
from biastar_ms_ros.ros.entry import run_main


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
        self.declare_parameter("max_cells", MAX_MAP_CELLS, ParameterDescriptor(
            description="refuse a map image declaring more cells than this (width x height; "
                        "checked before decoding; the CLI's --max-map-cells)",
            integer_range=[IntegerRange(from_value=1, to_value=2 ** 63 - 1, step=1)], **ro))
        self._pub = self.create_publisher(OccupancyGrid, self.get_parameter("topic").value,
                                          LATCHED_QOS)
        self.grid: GridMap | None = None
        self.map_path: Path | None = None
        # Raises MapLoadError at start-up: a map publisher without a map is useless. The
        # rcl node (and its /rosout publisher, registered per node name) is released first.
        try:
            self._load_and_publish(str(self.get_parameter("yaml_filename").value))
        except BaseException:
            self.destroy_node()
            raise
        self.add_on_set_parameters_callback(self._on_set_parameters)

    def _load_and_publish(self, yaml_filename: str) -> None:
        path = resolve_map_path(yaml_filename)
        grid = load_map_server_yaml(path, max_cells=int(self.get_parameter("max_cells").value))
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
    return run_main(args, "map_publisher", "Publish a map_server YAML map, latched, on 'map'. "
                    "--ros-args -p yaml_filename:=<map.yaml> (default: the bundled demo map)",
                    MapPublisher, SingleThreadedExecutor, (MapLoadError, OSError, ValueError))


if __name__ == "__main__":
    raise SystemExit(main())
