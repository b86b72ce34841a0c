# Parameters of execution_node, in ROS 2 parameter-file layout:
#   execution_node --ros-args --params-file config/execution.yaml -p use_sim_time:=true
# Generated from the one parameter table, bpo_ros/core/execution_config.py, with
#   python -m bpo_ros.core.execution_config > config/execution.yaml
# (a test keeps the two equal). Units are in the names and comments.
execution_node:
  ros__parameters:
    # robot.yaml of the robot; empty = the bundled reference robot (read at start)
    robot_description: ''
    # reachability map file; empty = the default map of the robot (read at start)
    reachability_map: ''
    # frame of plans and localisation fixes
    planning_frame: 'map'
    # directory of the progress record (a goal with resume continues the recorded run of its plan); nothing is written outside it; empty = $BPO_ROS_CACHE/execution_node (default ~/.cache/bpo_ros/execution_node) (read at start)
    data_directory: ''
    # period of base commands and progress checks [s] (diff_drive_controller wants >= 20 Hz) [0.005 .. 0.1]
    control_period_s: 0.05
    # JointState of every joint (read at start)
    joint_states_topic: 'joint_states'
    # a trajectory must end within its duration + this + 10 % [s] [0.0 .. 600.0]
    goal_time_margin_s: 2.0
    # longest delay between sending a trajectory and the controller starting it (clock time; tracking compares with the best instant of this window) [s] [0.001 .. 10.0]
    start_latency_s: 1.0
    # a sweep is sent in pieces of at most this, cut where the arm is at rest (a message of thousands of points arrives late) [s] [1.0 .. 3600.0]
    longest_trajectory_s: 30.0
    # longest silence of joint_states while moving [s] [0.01 .. 60.0]
    joint_states_timeout_s: 0.5
    # longest silence of odometry while driving [s] [0.01 .. 60.0]
    odometry_timeout_s: 0.5
    # wall time without the clock advancing before the robot counts as gone (sim time stops when the simulator dies) [s] [0.1 .. 600.0]
    clock_timeout_s: 2.0
    base:
      # TwistStamped commands to the base (read at start)
      cmd_vel_topic: 'diff_drive_controller/cmd_vel'
      # Odometry of the base (read at start)
      odom_topic: 'diff_drive_controller/odom'
    arm:
      # joint_trajectory_controller of the arm: <controller>/joint_trajectory (read at start)
      controller: 'arm_controller'
      # the arm controller's joints; [''] = the robot's arm joints (read at start)
      joints: ['']
      # joint acceleration limit (URDFs carry none) [rad/s^2] [0.05 .. 50.0]
      max_joint_acceleration_radps2: 2.0
      # share of the URDF's joint velocity limits used (the planner times sweeps at 1.0) [0.01 .. 1.0]
      velocity_scale: 1.0
      # tool speed along the coverage path [m/s]; 0 = the robot's arm_cartesian_speed_mps [0.0 .. 2.0]
      cartesian_speed_mps: 0.0
      # spacing of trajectory points [s] (the controller interpolates between them with their velocities) [0.005 .. 1.0]
      sample_period_s: 0.1
      # largest joint error while following (0 = unchecked) [rad] [0.0 .. 3.2]
      path_tolerance_rad: 0.3
      # largest joint error at the end [rad] [0.0001 .. 1.0]
      goal_tolerance_rad: 0.02
      # arm joints while the base drives [rad]; [] = leave the arm as it is
      stow_positions: [0.0, -1.08, -0.73, 0.22, -1.57, 0.0]
    lift:
      # joint_trajectory_controller of the lift; '' = no lift (read at start)
      controller: 'lift_controller'
      # the lift controller's joints; [''] = the robot's lift joint (read at start)
      joints: ['']
      # lift speed [m/s] [0.001 .. 2.0]
      speed_mps: 0.1
      # lift acceleration [m/s^2] [0.001 .. 10.0]
      acceleration_mps2: 0.2
      # largest lift error while moving (0 = unchecked) [m] [0.0 .. 1.0]
      path_tolerance_m: 0.0
      # largest lift error at the end [m] [0.0001 .. 0.5]
      goal_tolerance_m: 0.005
    localization:
      # PoseWithCovarianceStamped fixes (transient-local); '' = no relocalisation (read at start)
      pose_topic: 'amcl_pose'
      # std_srvs/Empty asking for a fix at the current pose; '' = wait for the next fix (read at start)
      update_service: 'request_nomotion_update'
      # longest wait for a fix newer than the request [s] [0.1 .. 120.0]
      timeout_s: 5.0
      # largest accepted position spread of a fix [m] [0.001 .. 1.0]
      max_std_m: 0.05
      # largest accepted yaw spread of a fix [rad] [0.001 .. 3.2]
      max_std_yaw_rad: 0.1
      # fixes averaged at each relocalisation (the base stands still; independent fixes average out their noise) [1 .. 20]
      fixes: 3
      # a fix farther than this from where odometry puts the base is refused as a jump [m] [0.01 .. 10.0]
      max_jump_m: 0.25
    drive:
      # base speed limit [m/s] [0.01 .. 2.0]
      max_linear_speed_mps: 0.3
      # base turn rate limit [rad/s] [0.01 .. 5.0]
      max_angular_speed_radps: 0.8
      # base acceleration limit [m/s^2] [0.01 .. 5.0]
      max_linear_acceleration_mps2: 0.4
      # base angular acceleration limit [rad/s^2] [0.01 .. 10.0]
      max_angular_acceleration_radps2: 1.5
      # placement reached within [m] [0.001 .. 0.2]
      position_tolerance_m: 0.01
      # placement reached within [rad] [0.001 .. 0.5]
      yaw_tolerance_rad: 0.0175
      # drive backwards rather than turn round
      allow_reverse: true
      # delay of a base command until the base follows it, assumed until a drive measures it [s] [0.0 .. 2.0]
      command_lag_s: 0.0
      # longest drive to one placement [s] [1.0 .. 3600.0]
      timeout_s: 60.0
      # a reached pose farther than this from the placement is driven to once more [m] [0.005 .. 1.0]
      redrive_distance_m: 0.05
      # likewise for yaw [rad] [0.005 .. 3.2]
      redrive_yaw_rad: 0.087
    correction:
      # step of the local base search [m] [0.001 .. 0.5]
      step_m: 0.03
      # yaw step of the local base search [rad] [0.001 .. 1.0]
      step_yaw_rad: 0.05
      # local base moves at most (0 = none) [0 .. 10]
      rounds: 2
