# Parameters of the BiA*-MS planner running as Nav2's planner server: the managed node named
# planner_server (launch/nav2_planner.launch.py, or
#   ros2 run biastar_ms_ros managed_planner --ros-args -r __node:=planner_server \
#     --params-file <this file>).
# It serves compute_path_to_pose, compute_path_through_poses and is_path_valid (nav2_msgs) like
# nav2_planner's planner_server, plans on the global costmap that Nav2's standalone
# nav2_costmap_2d node publishes (README, "Use it as Nav2's planner server"), takes the start
# from tf (map <- base_link) and publishes every path on plan. Parameters not set here keep the
# defaults of config/planner.yaml (units and ranges are documented there).
planner_server:
  ros__parameters:
    # --- input: the global costmap (nav_msgs/OccupancyGrid of Nav2's costmap values) ---
    map_topic: global_costmap/costmap # /global_costmap/costmap of a nav2_costmap_2d node named global_costmap
    map_kind: costmap                 # Nav2 costmap: no inflation of ours; cells >= lethal_cost blocked
    lethal_cost: 99                   # 99 inscribed, 100 lethal (Nav2's 253 / 254 as OccupancyGrid values)
    cost_weight: 2.0                  # edge cost = length x (1 + cost_weight x value / 100)
    unknown_is_obstacle: true         # -1 (Nav2's NO_INFORMATION) blocked; false plans through unknown space

    # --- frames and tf (the start when use_start is false; goals in other frames) ---
    global_frame: map                 # frame of the costmap and of every returned path
    robot_base_frame: base_link       # the robot's pose: the latest map <- base_link transform
    transform_tolerance: 0.3          # s: how old that transform may be (nav2_costmap_2d's default)

    # --- planner ids: what a behaviour tree's planner_id selects ---
    # Each id overrides any planning parameter for the goals that name it (<id>.<parameter>).
    # Nav2's default behaviour trees ask for GridBased; an empty planner_id with one id selects it.
    planner_ids: ["GridBased", "Bounded", "BiAStarMS"]
    # GridBased: the cost-aware configuration for a live global costmap. `auto` on a costmap is
    # weighted A* (w = 1.5) with no per-map set-up, so a costmap that changes every second
    # costs nothing extra; `distance: coarse` raises its Euclidean h to a coarse-grid bound
    # set up per goal in ~0.5 ms (8 x 8-cell blocks, a breadth-first search from the goal's),
    # which knows the rack rows the Euclidean h does not (docs/performance.md, "Planning on
    # large live costmaps"). That h is consistent (proof: planning/search/coarse.py), so the
    # weighted cost is <= 1.5 x the optimum, proved; measured 1.012 x median, 1.093 x worst
    # on 40 goals of the bench_nav2 costmap. theta's shortcuts never cost more than the path
    # part they replace.
    GridBased:
      algorithm: auto
      distance: coarse
      critical_method: theta
      smoother: minimum_snap
    # Bounded: weighted A* w = 1.05 over 8 landmarks (cost <= 1.05 x the optimum, at 6-18 % of
    # A*'s expansions). Its landmark tables (seconds to set up on a large map, resumed across
    # plans) are kept for a republished costmap: the same content keeps them, a small change
    # (<= 5 % of the cells) shares them when no cost went down, else sets up the tables of the
    # cell-wise minimum once (the bound holds either way); a new map sets up its own.
    Bounded:
      algorithm: bounded
      smoother: minimum_snap
    BiAStarMS:                        # the paper's pipeline as published
      algorithm: optimized
      critical_method: paper
      smoother: minimum_snap
      extra_control_points: false

    # --- limits ---
    max_planning_time: 5.0            # s; longer plans end with TIMEOUT (207 / 307)
    max_velocity: 0.5                 # m/s of the timed trajectory on plan/trajectory
    max_acceleration: 1.0             # m/s^2
