"""biastar_ms_ros: the BiA*-MS global planner (Zhang & An) as a ROS 2 Jazzy package."""

__version__ = "0.1.0"
