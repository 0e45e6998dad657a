# Parameters of the BiA*-MS planner node (ros2 run biastar_ms_ros planner --ros-args
# --params-file <this file>). Values here are the node's built-in defaults; units are in the
# comments (metres, seconds, radians; REP 103). Read-only parameters can only be set at start.
planner:
  ros__parameters:
    # --- topics and frame (read-only) ---
    map_topic: map                    # nav_msgs/OccupancyGrid, reliable + transient_local
    goal_topic: goal_pose             # geometry_msgs/PoseStamped (RViz "2D Goal Pose"); plans
    start_topic: start_pose           # geometry_msgs/PoseStamped start
    initialpose_topic: initialpose    # geometry_msgs/PoseWithCovarianceStamped (RViz "2D Pose Estimate")
    odom_topic: ""                    # nav_msgs/Odometry start (only if in map_frame); "" = off
    map_frame: map                    # maps / poses in other frames are rejected (no TF); "" = the map's
    max_map_cells: 100000000          # maps with more cells (width x height) are rejected; = map_publisher's max_cells

    # --- map and robot ---
    robot_radius: 0.2                 # protection radius around obstacles, m (0..1000; occupancy mode only)
    occupied_threshold: 65            # occupancy % counted as obstacle (1..100)
    unknown_is_obstacle: true         # unknown (-1) cells are obstacles
    map_kind: occupancy               # occupancy (threshold + robot_radius inflation) | costmap (a Nav2 costmap, no inflation)
    lethal_cost: 99                   # costmap: cells >= this are blocked (99 inscribed, 100 lethal)
    cost_weight: 2.0                  # costmap: edge cost = length x (1 + cost_weight x value / 100)

    # --- search (stage 1) ---
    algorithm: auto                   # auto: optimized (the paper) on occupancy maps, weighted A* w=1.5 on costmaps | astar | bidirectional | optimized | jps | balanced | bounded (occupancy: JPS, 8 landmarks, octile, theta; costmap: w=1.05 A*, 8 landmarks, octile, theta)
    heuristic: auto                   # auto (per algorithm, as in the paper) | exp (e^h * h) | weighted | normalized_exp | euclidean
    heuristic_target: auto            # auto (optimized: current, bidirectional: end) | current (paper) | end
    weight: 1.5                       # weight of the 'weighted' heuristic, 1 .. 1e6 (search.MAX_WEIGHT)
    landmarks: 0                      # 0 = Euclidean h; K > 0 = landmark (differential) h, once per map
    stop_rule: paper                  # paper | exact
    distance: euclidean               # base h: euclidean (the paper) | octile (exact on an empty grid, tighter) | coarse (astar only: euclidean raised to a per-goal coarse-grid bound that knows walls; consistent)
    tolerance: 0.0                    # m: an occupied start/goal may move to a free cell this close

    # --- critical nodes (stage 2) and smoothing (stage 3) ---
    critical_method: paper            # paper | paper_literal | farthest | fixed_point | theta | none
    smoother: minimum_snap            # minimum_snap (paper) | corridor | bezier | none
    extra_control_points: false       # the paper's quarter and mid points as control points
    qp_solver: banded                 # banded (exact optimum, O(S)) | osqp (paper's solver, same optimum within its tolerance) | kkt (exact sparse LU)
    max_velocity: 0.5                 # m/s (0.001..100)
    max_acceleration: 1.0             # m/s^2 (0.001..1000)
    sample_period: 0.1                # s, trajectory sample period (0.001..10)
    corridor_ramp_fraction: 0.1       # smoother corridor: time-law smoothing width as a fraction of max_velocity / max_acceleration (0.01..10; larger = lower snap, slower: 0.1 is ~1.02 x the time bound on the ROS maps; docs/performance.md has the trade-off)
    max_collision_fixes: 20           # repairs of the smoothed curve before a fallback (0..1000)
    max_planning_time: 5.0            # s, (0, 1e6]; longer plans end with status 'timeout'

    # --- outputs ---
    publish_expanded: false           # expanded search cells in plan/markers
    max_expanded_markers: 20000       # cap on expanded cells drawn
    trajectory_joint_name: base_link  # joint of plan/trajectory (MultiDOFJointTrajectory)

    # Fallback start [x, y, yaw] (m, m, rad) until a start message arrives; unset = none.
    # start: [0.35, 0.35, 0.785]
