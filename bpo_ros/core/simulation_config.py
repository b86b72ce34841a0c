"""
sim_robot's parameters, declared once: name, default, unit, range, meaning.

``sim_robot`` declares every entry as a ROS parameter; ``config/sim_robot.yaml`` is
generated from this table (``python -m bpo_ros.core.simulation_config``; a test keeps the
two equal). Everything but the ``fault.*`` switches is read at start; the switches inject
faults while the node runs (``ros2 param set /sim_robot fault.arm_stalled true``).
"""

from dataclasses import replace

from bpo_ros.core.parameters import Parameter, ParameterTable

#: A stowed arm over the base of the reference robot (shoulder pan, lift, elbow, wrists)
#: [rad]: collision-free with 4.8 cm to spare at every lift height, inside the footprint.
STOWED_ARM_RAD = [0.0, -0.5236, -2.618, -1.5708, 1.5708, 0.0]


#: Everything but the fault switches is read at start.
SIM_ROBOT_PARAMETERS = ParameterTable('sim_robot', tuple(replace(
    spec, read_only=not spec.name.startswith('fault.')) for spec in (
    Parameter('robot_description', '', 'robot.yaml of the robot; empty = the bundled reference '
              'robot'),
    Parameter('planning_frame', 'map', 'frame of localisation fixes and ground truth'),
    Parameter('real_time_factor', 1.0, 'simulated seconds per wall second', 0.1, 50.0),
    Parameter('step_period_s', 0.01, 'simulated time per physics step [s]', 0.001, 0.05),
    Parameter('clock_period_s', 0.02, 'period of /clock (simulated) [s]: every node on sim '
              'time wakes for each message, so a period of one physics step at a high '
              'real-time factor costs each of them a large share of a core', 0.001, 0.1),
    Parameter('publish_period_s', 0.02, 'period of odom, joint_states and ground truth '
              '(simulated) [s]', 0.001, 1.0),
    Parameter('cmd_vel_timeout_s', 0.5, 'commands older than this are dropped and the base '
              'brakes [s]', 0.01, 10.0),
    Parameter('initial_pose', [0.0, 0.0, 0.0], 'true base pose at start in the planning frame: '
              'x [m], y [m], yaw [rad]'),
    Parameter('initial_lift_m', 0.0, 'lift position at start [m] (within the URDF limits)',
              0.0, 10.0),
    Parameter('initial_arm_positions', STOWED_ARM_RAD, 'arm joint positions at start, base to '
              'tool [rad]; default: stowed over the base of the reference robot'),
    Parameter('base.max_linear_speed_mps', 0.5, 'base speed limit [m/s]', 0.01, 10.0),
    Parameter('base.max_angular_speed_radps', 1.5, 'base turn rate limit [rad/s]', 0.01, 20.0),
    Parameter('base.max_linear_acceleration_mps2', 1.0, 'base acceleration limit [m/s^2]',
              0.01, 100.0),
    Parameter('base.max_angular_acceleration_radps2', 3.0, 'base angular acceleration limit '
              '[rad/s^2]', 0.01, 100.0),
    Parameter('odometry.linear_scale_error', 0.01, 'odometry distance error (wheel radius), '
              'relative', -0.5, 0.5),
    Parameter('odometry.angular_scale_error', 0.02, 'odometry turning error (track width), '
              'relative', -0.5, 0.5),
    Parameter('localization.sigma_xy_m', 0.02, 'fix noise, standard deviation in x and y [m]',
              0.0, 1.0),
    Parameter('localization.sigma_yaw_rad', 0.035, 'fix noise, standard deviation in yaw [rad]',
              0.0, 1.0),
    Parameter('localization.bias', [0.0, 0.0, 0.0], 'constant fix error: dx [m], dy [m], '
              'dyaw [rad] in the planning frame'),
    Parameter('localization.update_delay_s', 0.1, 'delay of a fix after request_nomotion_update '
              '[s]', 0.0, 10.0),
    Parameter('localization.period_s', 1.0, 'period of fixes while the base moves [s]',
              0.01, 100.0),
    Parameter('localization.seed', 0, 'seed of the fix noise', 0, 2 ** 31 - 1),
    Parameter('fault.odometry_silent', False, 'stop publishing odometry'),
    Parameter('fault.joint_states_frozen', False, 'stop publishing joint_states'),
    Parameter('fault.localization_silent', False, 'publish no localisation fixes'),
    Parameter('fault.localization_jump_m', 0.0, 'move every fix this far along the planning '
              'frame x axis [m]', -10.0, 10.0),
    Parameter('fault.arm_stalled', False, 'arm trajectories are accepted, the arm does not '
              'move'),
    Parameter('fault.lift_stalled', False, 'lift trajectories are accepted, the lift does not '
              'move'),
)))


def parameter_file_text() -> str:
    """config/sim_robot.yaml: every parameter at its default."""
    return SIM_ROBOT_PARAMETERS.file_text([
        'Parameters of sim_robot, in ROS 2 parameter-file layout:',
        '  sim_robot --ros-args --params-file config/sim_robot.yaml -p real_time_factor:=10.0',
        'Generated from the one parameter table, bpo_ros/core/simulation_config.py',
        '(parameter_file_text; a test keeps the two equal). The fault.* switches can be set',
        'while the node runs (ros2 param set /sim_robot fault.arm_stalled true).'])


#: Parameters that hold a fixed number of values, and that number.
ARRAY_LENGTHS = {'initial_pose': 3, 'localization.bias': 3}


if __name__ == '__main__':
    print(parameter_file_text(), end='')
