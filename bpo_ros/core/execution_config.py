"""
The execution node's parameters, declared once: name, default, unit, range, meaning.

``execution_node`` declares every entry as a ROS parameter; ``config/execution.yaml`` is
generated from this table (``python -m bpo_ros.core.execution_config``; a test keeps the
two equal) and :func:`execution_options` turns the flat values into validated
:class:`~bpo_ros.core.execution.ExecutionOptions`.
"""

from bpo_ros.core.base_control import DriveOptions, MAX_LAG_S
from bpo_ros.core.execution import ExecutionOptions
from bpo_ros.core.parameters import Parameter, ParameterTable
from bpo_ros.core.trajectory import TrajectoryOptions

#: Arm joints while the base drives: the reference robot's arm upright over its base,
#: inside the footprint (collision-free; test/core/test_execution.py checks it).
REFERENCE_STOW = [0.0, -1.08, -0.73, 0.22, -1.57, 0.0]

EXECUTION_PARAMETERS = ParameterTable('execution_node', (
    Parameter('robot_description', '', 'robot.yaml of the robot; empty = the bundled '
              'reference robot', read_only=True),
    Parameter('reachability_map', '', 'reachability map file; empty = the default map of '
              'the robot', read_only=True),
    Parameter('planning_frame', 'map', 'frame of plans and localisation fixes'),
    Parameter('data_directory', '', 'directory of the progress record (a goal with resume '
              'continues the recorded run of its plan); nothing is written outside it; '
              'empty = $BPO_ROS_CACHE/execution_node (default ~/.cache/bpo_ros/'
              'execution_node)', read_only=True),
    Parameter('control_period_s', 0.05, 'period of base commands and progress checks [s] '
              '(diff_drive_controller wants >= 20 Hz)', 0.005, 0.1),
    Parameter('joint_states_topic', 'joint_states', 'JointState of every joint',
              read_only=True),
    Parameter('goal_time_margin_s', 2.0, 'a trajectory must end within its duration + '
              'this + 10 % [s]', 0.0, 600.0),
    Parameter('start_latency_s', 1.0, 'longest delay between sending a trajectory and the '
              'controller starting it (clock time; tracking compares with the best instant '
              'of this window) [s]', 0.001, 10.0),
    Parameter('longest_trajectory_s', 30.0, 'a sweep is sent in pieces of at most this, cut '
              'where the arm is at rest (a message of thousands of points arrives late) [s]',
              1.0, 3600.0),
    Parameter('joint_states_timeout_s', 0.5, 'longest silence of joint_states while '
              'moving [s]', 0.01, 60.0),
    Parameter('odometry_timeout_s', 0.5, 'longest silence of odometry while driving [s]',
              0.01, 60.0),
    Parameter('clock_timeout_s', 2.0, 'wall time without the clock advancing before the '
              'robot counts as gone (sim time stops when the simulator dies) [s]', 0.1,
              600.0),
    # The base (diff_drive_controller); names relative to the node namespace.
    Parameter('base.cmd_vel_topic', 'diff_drive_controller/cmd_vel', 'TwistStamped '
              'commands to the base', read_only=True),
    Parameter('base.odom_topic', 'diff_drive_controller/odom', 'Odometry of the base',
              read_only=True),
    # The arm (joint_trajectory_controller) and its trajectories.
    Parameter('arm.controller', 'arm_controller', 'joint_trajectory_controller of the arm: '
              '<controller>/joint_trajectory', read_only=True),
    Parameter('arm.joints', [''], "the arm controller's joints; [''] = the robot's arm "
              'joints', read_only=True),
    Parameter('arm.max_joint_acceleration_radps2', 2.0, 'joint acceleration limit (URDFs '
              'carry none) [rad/s^2]', 0.05, 50.0),
    Parameter('arm.velocity_scale', 1.0, "share of the URDF's joint velocity limits used "
              '(the planner times sweeps at 1.0)',
              0.01, 1.0),
    Parameter('arm.cartesian_speed_mps', 0.0, 'tool speed along the coverage path [m/s]; '
              "0 = the robot's arm_cartesian_speed_mps", 0.0, 2.0),
    Parameter('arm.sample_period_s', 0.1, 'spacing of trajectory points [s] (the controller '
              'interpolates between them with their velocities)', 0.005, 1.0),
    Parameter('arm.path_tolerance_rad', 0.3, 'largest joint error while following (0 = '
              'unchecked) [rad]', 0.0, 3.2),
    Parameter('arm.goal_tolerance_rad', 0.02, 'largest joint error at the end [rad]',
              0.0001, 1.0),
    Parameter('arm.stow_positions', list(REFERENCE_STOW), 'arm joints while the base '
              'drives [rad]; [] = leave the arm as it is'),
    # The lift (its own joint_trajectory_controller).
    Parameter('lift.controller', 'lift_controller', 'joint_trajectory_controller of the '
              "lift; '' = no lift", read_only=True),
    Parameter('lift.joints', [''], "the lift controller's joints; [''] = the robot's lift "
              'joint', read_only=True),
    Parameter('lift.speed_mps', 0.1, 'lift speed [m/s]', 0.001, 2.0),
    Parameter('lift.acceleration_mps2', 0.2, 'lift acceleration [m/s^2]', 0.001, 10.0),
    Parameter('lift.path_tolerance_m', 0.0, 'largest lift error while moving (0 = '
              'unchecked) [m]', 0.0, 1.0),
    Parameter('lift.goal_tolerance_m', 0.005, 'largest lift error at the end [m]', 0.0001,
              0.5),
    # Localisation (AMCL-like).
    Parameter('localization.pose_topic', 'amcl_pose', 'PoseWithCovarianceStamped fixes '
              "(transient-local); '' = no relocalisation", read_only=True),
    Parameter('localization.update_service', 'request_nomotion_update', 'std_srvs/Empty '
              "asking for a fix at the current pose; '' = wait for the next fix",
              read_only=True),
    Parameter('localization.timeout_s', 5.0, 'longest wait for a fix newer than the '
              'request [s]', 0.1, 120.0),
    Parameter('localization.max_std_m', 0.05, 'largest accepted position spread of a fix '
              '[m]', 0.001, 1.0),
    Parameter('localization.max_std_yaw_rad', 0.1, 'largest accepted yaw spread of a fix '
              '[rad]', 0.001, 3.2),
    Parameter('localization.fixes', 3, 'fixes averaged at each relocalisation (the base '
              'stands still; independent fixes average out their noise)', 1, 20),
    Parameter('localization.max_jump_m', 0.25, 'a fix farther than this from where '
              'odometry puts the base is refused as a jump [m]', 0.01, 10.0),
    # Driving to a placement.
    Parameter('drive.max_linear_speed_mps', 0.3, 'base speed limit [m/s]', 0.01, 2.0),
    Parameter('drive.max_angular_speed_radps', 0.8, 'base turn rate limit [rad/s]', 0.01,
              5.0),
    Parameter('drive.max_linear_acceleration_mps2', 0.4, 'base acceleration limit [m/s^2]',
              0.01, 5.0),
    Parameter('drive.max_angular_acceleration_radps2', 1.5, 'base angular acceleration '
              'limit [rad/s^2]', 0.01, 10.0),
    Parameter('drive.position_tolerance_m', 0.01, 'placement reached within [m]', 0.001,
              0.2),
    Parameter('drive.yaw_tolerance_rad', 0.0175, 'placement reached within [rad]', 0.001,
              0.5),
    Parameter('drive.allow_reverse', True, 'drive backwards rather than turn round'),
    Parameter('drive.command_lag_s', DriveOptions.command_lag_s, 'delay of a base command '
              'until the base follows it, assumed until a drive measures it [s]', 0.0,
              MAX_LAG_S),
    Parameter('drive.timeout_s', 60.0, 'longest drive to one placement [s]', 1.0, 3600.0),
    Parameter('drive.redrive_distance_m', 0.05, 'a reached pose farther than this from '
              'the placement is driven to once more [m]', 0.005, 1.0),
    Parameter('drive.redrive_yaw_rad', 0.087, 'likewise for yaw [rad]', 0.005, 3.2),
    # Local base search for discs no later placement reaches.
    Parameter('correction.step_m', 0.03, 'step of the local base search [m]', 0.001, 0.5),
    Parameter('correction.step_yaw_rad', 0.05, 'yaw step of the local base search [rad]',
              0.001, 1.0),
    Parameter('correction.rounds', 2, 'local base moves at most (0 = none)', 0, 10),
))


def execution_options(values: dict, robot) -> ExecutionOptions:
    """Turn flat parameter values (missing ones: defaults) into execution options."""
    merged = EXECUTION_PARAMETERS.defaults()
    merged.update({name: EXECUTION_PARAMETERS.check(name, value)
                   for name, value in values.items()})
    speed = merged['arm.cartesian_speed_mps'] or robot.arm_cartesian_speed_mps
    stow = tuple(merged['arm.stow_positions'])
    if stow and len(stow) != len(robot.arm_joints):
        from bpo_ros.core.errors import ConfigurationError
        raise ConfigurationError(
            f'arm.stow_positions has {len(stow)} values; robot {robot.name} has '
            f'{len(robot.arm_joints)} arm joints')
    return ExecutionOptions(
        drive=DriveOptions(**{name.split('.', 1)[1]: merged[name] for name in (
            'drive.max_linear_speed_mps', 'drive.max_angular_speed_radps',
            'drive.max_linear_acceleration_mps2', 'drive.max_angular_acceleration_radps2',
            'drive.position_tolerance_m', 'drive.yaw_tolerance_rad', 'drive.allow_reverse',
            'drive.command_lag_s')}),
        trajectory=TrajectoryOptions(
            cartesian_speed_mps=speed,
            max_joint_acceleration_radps2=merged['arm.max_joint_acceleration_radps2'],
            velocity_scale=merged['arm.velocity_scale'],
            sample_period_s=merged['arm.sample_period_s']),
        control_period_s=merged['control_period_s'],
        odometry_timeout_s=merged['odometry_timeout_s'],
        joint_states_timeout_s=merged['joint_states_timeout_s'],
        drive_timeout_s=merged['drive.timeout_s'],
        localization_timeout_s=merged['localization.timeout_s'],
        localization_max_std_m=merged['localization.max_std_m'],
        localization_max_std_yaw_rad=merged['localization.max_std_yaw_rad'],
        localization_max_jump_m=merged['localization.max_jump_m'],
        localization_fixes=merged['localization.fixes'],
        redrive_distance_m=merged['drive.redrive_distance_m'],
        redrive_yaw_rad=merged['drive.redrive_yaw_rad'],
        arm_path_tolerance_rad=merged['arm.path_tolerance_rad'],
        arm_goal_tolerance_rad=merged['arm.goal_tolerance_rad'],
        lift_path_tolerance_m=merged['lift.path_tolerance_m'],
        lift_goal_tolerance_m=merged['lift.goal_tolerance_m'],
        goal_time_margin_s=max(merged['goal_time_margin_s'], 1e-3),
        start_latency_s=merged['start_latency_s'],
        longest_trajectory_s=merged['longest_trajectory_s'],
        lift_speed_mps=merged['lift.speed_mps'],
        lift_acceleration_mps2=merged['lift.acceleration_mps2'],
        stow_arm_positions=stow,
        correction_step_m=merged['correction.step_m'],
        correction_step_yaw_rad=merged['correction.step_yaw_rad'],
        correction_rounds=merged['correction.rounds'])


def parameter_file_text() -> str:
    """config/execution.yaml: every parameter at its default."""
    return EXECUTION_PARAMETERS.file_text([
        'Parameters of execution_node, in ROS 2 parameter-file layout:',
        '  execution_node --ros-args --params-file config/execution.yaml -p use_sim_time:=true',
        'Generated from the one parameter table, bpo_ros/core/execution_config.py, with',
        '  python -m bpo_ros.core.execution_config > config/execution.yaml',
        '(a test keeps the two equal). Units are in the names and comments.'])


if __name__ == '__main__':
    print(parameter_file_text(), end='')
