"""The QoS profiles of this package's topics, in one place.

* :data:`LATCHED_QOS` -- maps and plan outputs (``map``, ``plan/*``): reliable +
  transient_local, depth 1, as nav2_map_server publishes ``map``. A subscriber that
  joins late (RViz, a restarted planner) still gets the last message.
* :data:`POSE_QOS` -- goals and start poses (``goal_pose``, ``initialpose``,
  ``start_pose``): reliable + volatile, depth 10, what RViz's pose tools publish. Under a
  flood (more than 10 goals before the node takes them) the oldest queued goals are
  dropped by the transport, never the newest: the newest goal is always served.
* :data:`ODOM_QOS` -- odometry: the sensor-data profile (best effort, volatile).
* :data:`DIAGNOSTICS_DEPTH` -- ``/diagnostics`` (reliable, volatile): deep enough for
  a burst of superseded requests, each of which gets its own message.
"""
from __future__ import annotations

from rclpy.qos import (DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy,
                       qos_profile_sensor_data)

#: Reliable + transient_local, depth 1: a late subscriber still gets the last message.
LATCHED_QOS = QoSProfile(depth=1, history=HistoryPolicy.KEEP_LAST,
                         reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)
#: Goals and start poses (RViz publishes reliable, volatile).
POSE_QOS = QoSProfile(depth=10, history=HistoryPolicy.KEEP_LAST,
                      reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.VOLATILE)
#: Odometry (sensor data: best effort).
ODOM_QOS = qos_profile_sensor_data
#: Depth of the ``/diagnostics`` publisher.
DIAGNOSTICS_DEPTH = 100

__all__ = ["DIAGNOSTICS_DEPTH", "LATCHED_QOS", "ODOM_QOS", "POSE_QOS"]
