"""Bring up the BiA*-MS planner: a map publisher, the planner (plain or managed) and RViz.

    ros2 launch biastar_ms_ros planner.launch.py map:=/path/to/map.yaml \
        [managed:=true] [params_file:=...] [rviz:=true] [costmap:=false]

Arguments:
  map          map_server YAML published on 'map' (default: the bundled demo map)
  managed      run 'managed_planner' (lifecycle) instead of 'planner'; with autostart it
               is configured and activated by this launch file (no Nav2 lifecycle manager
               needed; with one, set bond_timeout: 0.0 for it)
  autostart    configure + activate the managed planner (default true)
  params_file  planner parameters (default: the installed config/planner.yaml)
  costmap      publish the map's Nav2-style costmap and plan with map_kind:=costmap
  rviz         start RViz with the installed rviz/biastar.rviz (default true)
"""
import os

import launch
import launch.actions
import launch.conditions
import launch.events
import launch.substitutions
import launch_ros.actions
import launch_ros.event_handlers
import launch_ros.events.lifecycle
from ament_index_python.packages import get_package_share_directory
from lifecycle_msgs.msg import Transition

PACKAGE = "biastar_ms_ros"


def generate_launch_description() -> launch.LaunchDescription:
    share = get_package_share_directory(PACKAGE)
    cfg = launch.substitutions.LaunchConfiguration
    managed = cfg("managed")
    plain = launch.conditions.UnlessCondition(managed)
    is_managed = launch.conditions.IfCondition(managed)
    planner_params = [cfg("params_file"), {"map_kind": launch.substitutions.PythonExpression(
        ["'costmap' if '", cfg("costmap"), "'.lower() == 'true' else 'occupancy'"])}]

    map_publisher = launch_ros.actions.Node(
        package=PACKAGE, executable="map_publisher", name="map_publisher", output="screen",
        parameters=[{"yaml_filename": cfg("map"), "costmap": cfg("costmap")}])
    planner = launch_ros.actions.Node(
        package=PACKAGE, executable="planner", name="planner", output="screen",
        parameters=planner_params, condition=plain)
    managed_planner = launch_ros.actions.LifecycleNode(
        package=PACKAGE, executable="managed_planner", name="planner", namespace="",
        output="screen", parameters=planner_params, condition=is_managed)

    def transition(transition_id: int) -> launch.actions.EmitEvent:
        return launch.actions.EmitEvent(event=launch_ros.events.lifecycle.ChangeState(
            lifecycle_node_matcher=launch.events.matches_action(managed_planner),
            transition_id=transition_id))

    configure = launch.actions.TimerAction(
        period=1.0, actions=[transition(Transition.TRANSITION_CONFIGURE)],
        condition=launch.conditions.IfCondition(launch.substitutions.PythonExpression(
            ["'", managed, "'.lower() == 'true' and '", cfg("autostart"),
             "'.lower() == 'true'"])))
    activate = launch.actions.RegisterEventHandler(launch_ros.event_handlers.OnStateTransition(
        target_lifecycle_node=managed_planner, goal_state="inactive",
        entities=[transition(Transition.TRANSITION_ACTIVATE)]),
        condition=launch.conditions.IfCondition(cfg("autostart")))
    rviz = launch_ros.actions.Node(
        package="rviz2", executable="rviz2", name="rviz2", output="log",
        arguments=["-d", os.path.join(share, "rviz", "biastar.rviz")],
        condition=launch.conditions.IfCondition(cfg("rviz")))

    return launch.LaunchDescription([
        launch.actions.DeclareLaunchArgument(
            "map", default_value="", description="map_server YAML (empty: the bundled demo map)"),
        launch.actions.DeclareLaunchArgument(
            "managed", default_value="false", description="run managed_planner (lifecycle)"),
        launch.actions.DeclareLaunchArgument(
            "autostart", default_value="true",
            description="configure and activate the managed planner"),
        launch.actions.DeclareLaunchArgument(
            "params_file", default_value=os.path.join(share, "config", "planner.yaml"),
            description="planner parameters file"),
        launch.actions.DeclareLaunchArgument(
            "costmap", default_value="false",
            description="publish the map's Nav2-style costmap and plan with map_kind costmap"),
        launch.actions.DeclareLaunchArgument(
            "rviz", default_value="true", description="start RViz with rviz/biastar.rviz"),
        map_publisher, planner, managed_planner, configure, activate, rviz,
    ])
