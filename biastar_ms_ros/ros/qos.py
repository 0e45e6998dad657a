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
* :func:`output_events` -- the event callbacks of the node's own publishers: none.
"""
from __future__ import annotations

from rclpy.event_handler import PublisherEventCallbacks
from rclpy.qos import (DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy,
                       qos_profile_sensor_data)


def _reliable(depth: int, durability: DurabilityPolicy) -> QoSProfile:
    """Reliable, keep-last ``depth`` with ``durability``."""
    return QoSProfile(depth=depth, history=HistoryPolicy.KEEP_LAST,
                      reliability=ReliabilityPolicy.RELIABLE, durability=durability)


#: Reliable + transient_local, depth 1: a late subscriber still gets the last message.
LATCHED_QOS = _reliable(1, DurabilityPolicy.TRANSIENT_LOCAL)
#: Goals and start poses (RViz publishes reliable, volatile).
POSE_QOS = _reliable(10, DurabilityPolicy.VOLATILE)
#: ``/tf`` as tf2_ros's listener subscribes it: reliable + volatile, depth 100.
TF_QOS = _reliable(100, DurabilityPolicy.VOLATILE)
#: ``/tf_static``: reliable + transient_local, depth 100 (a listener that starts late still
#: gets every static transform).
TF_STATIC_QOS = _reliable(100, DurabilityPolicy.TRANSIENT_LOCAL)
#: Odometry (sensor data: best effort).
ODOM_QOS = qos_profile_sensor_data
#: Depth of the ``/diagnostics`` publisher.
DIAGNOSTICS_DEPTH = 100



def output_events() -> PublisherEventCallbacks:
    """The event callbacks of the node's output publishers (``plan/*``, ``plan``,
    ``/diagnostics``): none. rclpy's defaults (a warning on an incompatible QoS or type)
    are two waitables per publisher, which the executor polls in Python at every wake-up:
    for the planner node's 7 output publishers about a third of each executor cycle
    (docs/performance.md, Nav2 section). The subscriber's side still reports an
    incompatible QoS (rclpy's and rclcpp's default callbacks, e.g. RViz's); the node's
    subscriptions keep rclpy's defaults, so a publisher the node cannot hear is logged
    here."""
    return PublisherEventCallbacks(use_default_callbacks=False)


__all__ = ["DIAGNOSTICS_DEPTH", "LATCHED_QOS", "ODOM_QOS", "POSE_QOS", "TF_QOS", "TF_STATIC_QOS",
           "output_events"]
