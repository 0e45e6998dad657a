"""PromptActionServer between ``destroy()``'s two steps: the handle is invalid, the server is
still listed by its node (rclpy's executor can meet it so from another thread)."""
from __future__ import annotations

import pytest

nav2_action = pytest.importorskip(
    "nav2_msgs.action", reason="nav2_msgs is not built here (scripts/env.sh builds it)")

from rclpy.node import Node  # noqa: E402

from biastar_ms_ros.ros.action_server import PromptActionServer  # noqa: E402


def _half_destroyed(context):
    """A server whose handle was destroyed, still in its node's waitables."""
    node = Node("half_destroyed", context=context)
    server = PromptActionServer(node, nav2_action.ComputePathToPose, "compute_path_to_pose",
                                execute_callback=lambda goal: None)
    server._handle.destroy_when_not_in_use()  # destroy()'s first step, not its last
    assert server in node.waitables
    return node, server


def test_a_destroyed_server_still_listed_is_never_ready_and_gives_no_data(rclpy_context):
    from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy

    node, server = _half_destroyed(rclpy_context)
    with rclpy_context.handle:
        wait_set = _rclpy.WaitSet(0, 1, 0, 0, 0, 0, rclpy_context.handle)
    server.add_to_wait_set(wait_set)  # adds nothing, raises nothing
    assert server.is_ready(wait_set) is False  # rclpy's: "action server pointer is invalid"
    assert server.take_data() == {}
    node.destroy_node()


def test_an_executor_spins_past_a_half_destroyed_server(rclpy_context):
    """What the executor does with every listed waitable, on each spin: no exception."""
    from rclpy.executors import SingleThreadedExecutor

    node, server = _half_destroyed(rclpy_context)
    ex = SingleThreadedExecutor(context=rclpy_context)
    ex.add_node(node)
    for _ in range(3):
        ex.spin_once(timeout_sec=0.01)
    ex.remove_node(node)
    node.destroy_node()
    ex.shutdown(timeout_sec=1.0)
