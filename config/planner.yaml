# Parameters of planner_node (and of the plan command), in ROS 2 parameter-file
# layout:
#   planner_node --ros-args --params-file config/planner.yaml
#   plan --params config/planner.yaml --cloud FILE
# Generated from the one parameter table, bpo_ros/core/config.py, with
#   python -m bpo_ros.core.config > config/planner.yaml
# (a test keeps the two equal). Units are in the names and comments.
planner_node:
  ros__parameters:
    # reachability map file; empty = the default map of the robot (build_reachability_map --print-default-path) (read at start)
    reachability_map: ''
    # robot.yaml of the robot; empty = the bundled reference robot (read at start)
    robot_description: ''
    # frame of clouds, placements and plans
    planning_frame: 'map'
    # cloud file (.ply, .pcd, .npy) used when a request has no cloud and none was received on target_cloud; empty = none
    default_cloud: ''
    # directory of the last good plan (republished after a restart); nothing is written outside it; empty = $BPO_ROS_CACHE/planner_node (default ~/.cache/bpo_ros/planner_node) (read at start)
    data_directory: ''
    # where the planning runs: a process of its own (the callbacks keep the interpreter lock; a cancel not honoured in 0.25 s ends it and starts a fresh one) or a thread of the node (process | thread) (read at start)
    planning_worker: 'process'
    # threads each reachability map query shares (its compiled loops split the pairs); the same plans whatever the number [1 .. 64] (read at start)
    query_threads: 1
    surface:
      # disc (SLD) radius [m] [0.005 .. 0.5]
      disc_radius_m: 0.04
      # keep only points inside [xmin, ymin, zmin, xmax, ymax, zmax] [m]; empty = all
      region_of_interest: []
      # leave out points inside these boxes, 6 numbers each: xmin, ymin, zmin, xmax, ymax, zmax [m]
      exclusion_boxes: []
      # disc normals point to this side (x, y, z): up for counters, towards the robot for walls
      normal_hint: [0.0, 0.0, 1.0]
      # statistical outlier removal: neighbours (0 = off; 1 is refused: a point is its own nearest) [0 .. 200]
      outlier_neighbours: 16
      # statistical outlier removal: spread beyond which a point is dropped [std] [0.5 .. 10.0]
      outlier_std_ratio: 2.5
    placements:
      # candidate grid step in x [m] [0.005 .. 1.0]
      step_x_m: 0.05
      # candidate grid step in y [m] [0.005 .. 1.0]
      step_y_m: 0.05
      # candidate grid step in yaw [deg] [1.0 .. 360.0]
      step_yaw_deg: 90.0
      # candidate region [xmin, ymin, xmax, ymax] [m]; empty = the fixture footprint grown by the arm reach
      region: []
      # gap between robot and fixture footprints [m] [0.0 .. 1.0]
      clearance_m: 0.05
      # raster of the fixture footprint [m] [0.005 .. 0.2]
      footprint_resolution_m: 0.02
    optimization:
      # NSGA-II population [4 .. 1000]
      population_size: 40
      # NSGA-II generations [0 .. 10000]
      generations: 80
      # probability of mutating a child [0.0 .. 1.0]
      mutation_probability: 0.6
      # genes changed by a mutation [1 .. 6]
      mutated_genes: 1
      # probability of crossing a pair [0.0 .. 1.0]
      crossover_probability: 0.9
      # mating tournament participants [1 .. 1000]
      tournament_size: 20
      # least distance between two placements of a set [m] [0.0 .. 10.0]
      min_spacing_m: 0.1
      # greedy set-cover solutions in the first population [0 .. 100]
      greedy_seeds: 4
      # processes the NSGA-II runs (one per placement count) share; the same fronts whatever the number [1 .. 64]
      workers: 1
    refinement:
      # fine-tuning step in x and y [m] [0.001 .. 0.5]
      step_xy_m: 0.01
      # fine-tuning step in yaw [deg] [0.1 .. 90.0]
      step_yaw_deg: 5.0
      # fine-tuning moves per axis and side per round [1 .. 10]
      steps: 1
      # lift positions tried over the travel [1 .. 101]
      lift_levels: 11
      # fine-tuning rounds at most [0 .. 100]
      max_rounds: 8
    coverage_path:
      # width one pass of the tool cleans [m] [0.005 .. 1.0]
      tool_width_m: 0.08
      # share of the tool width neighbouring passes overlap [0.0 .. 0.9]
      pass_overlap: 0.1
      # spacing of tool waypoints along a pass [m] [0.001 .. 0.5]
      waypoint_spacing_m: 0.02
      # tool lifted off the surface along the normal between strips [m] [0.0 .. 0.5]
      transfer_clearance_m: 0.05
      # tool acceleration of the time model and the arm trajectories [m/s^2] [0.01 .. 10.0]
      acceleration_mps2: 0.5
    planning:
      # fewest placements (NSGA-II runs per count) [1 .. 6]
      min_placements: 2
      # most placements [1 .. 6]
      max_placements: 4
      # which Pareto-front plan to choose (max_coverage | min_time | knee)
      selection_policy: 'max_coverage'
      # coverage the min_time policy must reach [0.01 .. 1.0]
      target_coverage: 0.95
      # fine-tune the chosen placements
      fine_tune: true
      # confirm the chosen plan with IK
      verify_with_ik: true
      # time each chosen placement's sweep by its IK trajectory (what the execution sends; exact where joint limits bind, about 2 ms per waypoint) instead of the Cartesian model
      time_with_trajectories: true
      # keep the arm out of the fixture voxels in the chosen plan
      environment_collision: true
      # fixture voxel size [m] [0.005 .. 0.2]
      occupancy_resolution_m: 0.02
      # lift height during the search [m]; -1 = automatic [-1.0 .. 10.0]
      search_lift_m: -1.0
      # what the search maximises: robust coverage (a disc counts only if reached from the pose and every perturbed pose) or nominal coverage (at the exact pose) (robust | nominal)
      objective: 'robust'
    planning.robust:
      # base position error a robustly covered disc must stay reachable under: the radius of the perturbed poses [m] (1.5 sigma of the localisation; 0 with yaw 0: nominal) [0.0 .. 0.5]
      position_error_m: 0.03
      # base yaw error of the perturbed poses [deg] [0.0 .. 30.0]
      yaw_error_deg: 3.0
      # perturbed poses on the error circle, every 360/n deg, turned by + and - the yaw error in turn [1 .. 16]
      perturbed_poses: 12
