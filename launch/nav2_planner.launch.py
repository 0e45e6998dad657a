"""Bring up the BiA*-MS planner as Nav2's planner server: the managed planner node named
``planner_server``, with the installed config/nav2_planner_server.yaml.

    ros2 launch biastar_ms_ros nav2_planner.launch.py [params_file:=...] [namespace:=...] \
        [use_sim_time:=false] [autostart:=false]

It stands where nav2_bringup's planner_server stands (README, "Use it as Nav2's planner
server"): Nav2's lifecycle_manager configures and activates it (list ``planner_server`` in its
``node_names`` and set ``bond_timeout: 0.0``; this node offers no bond). The global costmap
comes from Nav2's standalone nav2_costmap_2d node.

Arguments:
  params_file   planner parameters (default: the installed config/nav2_planner_server.yaml)
  namespace     namespace of the node (default: none, as in nav2_bringup without one)
  use_sim_time  use /clock (default false)
  autostart     configure + activate the node from this launch file, for use without a
                lifecycle_manager (default false: the lifecycle_manager does it)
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

    planner_server = launch_ros.actions.LifecycleNode(
        package=PACKAGE, executable="managed_planner", name="planner_server",
        namespace=cfg("namespace"), output="screen",
        parameters=[cfg("params_file"), {"use_sim_time": cfg("use_sim_time")}])

    def transition(transition_id: int) -> launch.actions.EmitEvent:
        return launch.actions.EmitEvent(event=launch_ros.events.lifecycle.ChangeState(
            lifecycle_node_matcher=launch.events.matches_action(planner_server),
            transition_id=transition_id))

    configure = launch.actions.TimerAction(
        period=1.0, actions=[transition(Transition.TRANSITION_CONFIGURE)],
        condition=launch.conditions.IfCondition(cfg("autostart")))
    activate = launch.actions.RegisterEventHandler(launch_ros.event_handlers.OnStateTransition(
        target_lifecycle_node=planner_server, goal_state="inactive",
        entities=[transition(Transition.TRANSITION_ACTIVATE)]),
        condition=launch.conditions.IfCondition(cfg("autostart")))

    return launch.LaunchDescription([
        launch.actions.DeclareLaunchArgument(
            "params_file",
            default_value=os.path.join(share, "config", "nav2_planner_server.yaml"),
            description="planner_server parameters file"),
        launch.actions.DeclareLaunchArgument(
            "namespace", default_value="", description="namespace of planner_server"),
        launch.actions.DeclareLaunchArgument(
            "use_sim_time", default_value="false", description="use /clock"),
        launch.actions.DeclareLaunchArgument(
            "autostart", default_value="false",
            description="configure and activate planner_server here (no lifecycle_manager)"),
        planner_server, configure, activate,
    ])
