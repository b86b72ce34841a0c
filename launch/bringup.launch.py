"""
Bring up bpo_ros on a ROS 2 Jazzy install: planner, execution and (optionally) sim robot.

planner_node, execution_node and sim_robot, with the parameter files of this package.

    ros2 launch bpo_ros bringup.launch.py                 # against a real robot
    ros2 launch bpo_ros bringup.launch.py sim:=true       # against the simulated robot

With sim:=true every node runs on sim_robot's /clock (use_sim_time); the simulation then
runs real_time_factor times faster than the wall clock (config/sim_robot.yaml).
Each node names its SROS2 enclave (/bpo/<node>, config/sros2/policy.xml); the enclave is
used only when ROS_SECURITY_ENABLE=true (README, "Deploying").
"""

import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.conditions import IfCondition
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node


def generate_launch_description():
    config = os.path.join(get_package_share_directory('bpo_ros'), 'config')
    sim = LaunchConfiguration('sim')
    use_sim_time = {'use_sim_time': sim}
    return LaunchDescription([
        DeclareLaunchArgument('sim', default_value='false',
                              description='start sim_robot and run every node on its clock'),
        DeclareLaunchArgument('fixture', default_value='washbasin.yaml',
                              description='parameter file of the fixture, in config/'),
        Node(package='bpo_ros', executable='planner_node', name='planner_node',
             ros_arguments=['--enclave', '/bpo/planner_node'],
             output='screen',
             parameters=[os.path.join(config, 'planner.yaml'),
                         [config, '/', LaunchConfiguration('fixture')], use_sim_time]),
        Node(package='bpo_ros', executable='execution_node', name='execution_node',
             ros_arguments=['--enclave', '/bpo/execution_node'],
             output='screen',
             parameters=[os.path.join(config, 'execution.yaml'), use_sim_time]),
        Node(package='bpo_ros', executable='sim_robot', name='sim_robot',
             ros_arguments=['--enclave', '/bpo/sim_robot'], output='screen',
             parameters=[os.path.join(config, 'sim_robot.yaml')], condition=IfCondition(sim)),
    ])
