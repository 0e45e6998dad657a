"""ROS smoke test: a latched map reaches a subscriber that joins after it was published."""
from __future__ import annotations

import os

from nav_msgs.msg import OccupancyGrid
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

LATCHED = QoSProfile(depth=1, history=HistoryPolicy.KEEP_LAST,
                     reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)


def test_dds_is_loopback_only():
    assert os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "LOCALHOST"
    assert 1 <= int(os.environ["ROS_DOMAIN_ID"]) <= 200


def test_latched_map_reaches_late_subscriber(rclpy_context, executor, spin):
    pub_node = Node("smoke_map_pub", context=rclpy_context)
    executor.add_node(pub_node)
    pub = pub_node.create_publisher(OccupancyGrid, "smoke_map", LATCHED)
    msg = OccupancyGrid()
    msg.header.frame_id = "map"
    msg.info.width, msg.info.height, msg.info.resolution = 3, 2, 0.05
    msg.data = [0, 100, -1, 0, 0, 100]
    pub.publish(msg)

    # The subscriber only exists after the map was published.
    sub_node = Node("smoke_map_sub", context=rclpy_context)
    executor.add_node(sub_node)
    received: list[OccupancyGrid] = []
    sub_node.create_subscription(OccupancyGrid, "smoke_map", received.append, LATCHED)

    assert spin(executor, lambda: bool(received), 5.0), "latched map did not arrive"
    got = received[0]
    assert got.header.frame_id == "map"
    assert (got.info.width, got.info.height) == (3, 2)
    assert list(got.data) == [0, 100, -1, 0, 0, 100]
