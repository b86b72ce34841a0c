# Parameters of sim_robot, in ROS 2 parameter-file layout:
#   sim_robot --ros-args --params-file config/sim_robot.yaml -p real_time_factor:=10.0
# Generated from the one parameter table, bpo_ros/core/simulation_config.py
# (parameter_file_text; a test keeps the two equal). The fault.* switches can be set
# while the node runs (ros2 param set /sim_robot fault.arm_stalled true).
sim_robot:
  ros__parameters:
    # robot.yaml of the robot; empty = the bundled reference robot (read at start)
    robot_description: ''
    # frame of localisation fixes and ground truth (read at start)
    planning_frame: 'map'
    # simulated seconds per wall second [0.1 .. 50.0] (read at start)
    real_time_factor: 1.0
    # simulated time per physics step [s] [0.001 .. 0.05] (read at start)
    step_period_s: 0.01
    # period of /clock (simulated) [s]: every node on sim time wakes for each message, so a period of one physics step at a high real-time factor costs each of them a large share of a core [0.001 .. 0.1] (read at start)
    clock_period_s: 0.02
    # period of odom, joint_states and ground truth (simulated) [s] [0.001 .. 1.0] (read at start)
    publish_period_s: 0.02
    # commands older than this are dropped and the base brakes [s] [0.01 .. 10.0] (read at start)
    cmd_vel_timeout_s: 0.5
    # true base pose at start in the planning frame: x [m], y [m], yaw [rad] (read at start)
    initial_pose: [0.0, 0.0, 0.0]
    # lift position at start [m] (within the URDF limits) [0.0 .. 10.0] (read at start)
    initial_lift_m: 0.0
    # arm joint positions at start, base to tool [rad]; default: stowed over the base of the reference robot (read at start)
    initial_arm_positions: [0.0, -0.5236, -2.618, -1.5708, 1.5708, 0.0]
    base:
      # base speed limit [m/s] [0.01 .. 10.0] (read at start)
      max_linear_speed_mps: 0.5
      # base turn rate limit [rad/s] [0.01 .. 20.0] (read at start)
      max_angular_speed_radps: 1.5
      # base acceleration limit [m/s^2] [0.01 .. 100.0] (read at start)
      max_linear_acceleration_mps2: 1.0
      # base angular acceleration limit [rad/s^2] [0.01 .. 100.0] (read at start)
      max_angular_acceleration_radps2: 3.0
    odometry:
      # odometry distance error (wheel radius), relative [-0.5 .. 0.5] (read at start)
      linear_scale_error: 0.01
      # odometry turning error (track width), relative [-0.5 .. 0.5] (read at start)
      angular_scale_error: 0.02
    localization:
      # fix noise, standard deviation in x and y [m] [0.0 .. 1.0] (read at start)
      sigma_xy_m: 0.02
      # fix noise, standard deviation in yaw [rad] [0.0 .. 1.0] (read at start)
      sigma_yaw_rad: 0.035
      # constant fix error: dx [m], dy [m], dyaw [rad] in the planning frame (read at start)
      bias: [0.0, 0.0, 0.0]
      # delay of a fix after request_nomotion_update [s] [0.0 .. 10.0] (read at start)
      update_delay_s: 0.1
      # period of fixes while the base moves [s] [0.01 .. 100.0] (read at start)
      period_s: 1.0
      # seed of the fix noise [0 .. 2147483647] (read at start)
      seed: 0
    fault:
      # stop publishing odometry
      odometry_silent: false
      # stop publishing joint_states
      joint_states_frozen: false
      # publish no localisation fixes
      localization_silent: false
      # move every fix this far along the planning frame x axis [m] [-10.0 .. 10.0]
      localization_jump_m: 0.0
      # arm trajectories are accepted, the arm does not move
      arm_stalled: false
      # lift trajectories are accepted, the lift does not move
      lift_stalled: false
