<?xml version="1.0" encoding="UTF-8"?>
<!--
  SROS2 access-control policy of bpo_ros (sros2 policy format 0.2.0): one enclave per node,
  listing exactly the topics it publishes and subscribes, the services it serves (reply)
  and calls (request) and the actions it serves (execute), including every node's
  parameter services, type-description service, /parameter_events and /rosout.
  Generate the DDS permissions with
    ros2 security create_permission <keystore> /bpo/planner_node config/sros2/policy.xml
  (and the same for /bpo/execution_node and /bpo/sim_robot); see README "Deploying".
  test/reliability/test_security_policy.py starts the three nodes and fails if a node opens
  an endpoint this file does not grant, or a grant here is used by nothing.
  Names: "/x" absolute, "x" relative to the namespace (ns), "~/x" under the node's name.
-->
<policy version="0.2.0">
  <enclaves>
    <enclave path="/bpo/planner_node">
      <profiles>
        <profile ns="/" node="planner_node">
          <topics publish="ALLOW">
            <topic>base_placements</topic>
            <topic>placement_plan</topic>
            <topic>~/summary</topic>
            <topic>~/markers</topic>
            <topic>/parameter_events</topic>
            <topic>/rosout</topic>
          </topics>
          <topics subscribe="ALLOW">
            <topic>target_cloud</topic>
            <!-- use_sim_time: the simulator's clock -->
            <topic>/clock</topic>
            <!-- clouds in another frame: only when tf2_ros is installed (a ROS install) -->
            <topic>/tf</topic>
            <topic>/tf_static</topic>
          </topics>
          <services reply="ALLOW">
            <service>compute_base_placements</service>
            <service>~/describe_parameters</service>
            <service>~/get_parameter_types</service>
            <service>~/get_parameters</service>
            <service>~/get_type_description</service>
            <service>~/list_parameters</service>
            <service>~/set_parameters</service>
            <service>~/set_parameters_atomically</service>
          </services>
          <actions execute="ALLOW">
            <action>plan_base_placements</action>
          </actions>
        </profile>
      </profiles>
    </enclave>
    <enclave path="/bpo/execution_node">
      <profiles>
        <profile ns="/" node="execution_node">
          <topics publish="ALLOW">
            <topic>diff_drive_controller/cmd_vel</topic>
            <topic>lift_controller/joint_trajectory</topic>
            <topic>arm_controller/joint_trajectory</topic>
            <topic>~/summary</topic>
            <topic>/parameter_events</topic>
            <topic>/rosout</topic>
          </topics>
          <topics subscribe="ALLOW">
            <topic>placement_plan</topic>
            <topic>diff_drive_controller/odom</topic>
            <topic>amcl_pose</topic>
            <topic>joint_states</topic>
            <!-- use_sim_time: the simulator's clock -->
            <topic>/clock</topic>
          </topics>
          <services request="ALLOW">
            <service>request_nomotion_update</service>
          </services>
          <services reply="ALLOW">
            <service>~/describe_parameters</service>
            <service>~/get_parameter_types</service>
            <service>~/get_parameters</service>
            <service>~/get_type_description</service>
            <service>~/list_parameters</service>
            <service>~/set_parameters</service>
            <service>~/set_parameters_atomically</service>
          </services>
          <actions execute="ALLOW">
            <action>execute_base_placements</action>
          </actions>
        </profile>
      </profiles>
    </enclave>
    <enclave path="/bpo/sim_robot">
      <profiles>
        <profile ns="/" node="sim_robot">
          <topics publish="ALLOW">
            <topic>/clock</topic>
            <topic>diff_drive_controller/odom</topic>
            <topic>joint_states</topic>
            <topic>amcl_pose</topic>
            <topic>~/ground_truth</topic>
            <topic>/parameter_events</topic>
            <topic>/rosout</topic>
          </topics>
          <topics subscribe="ALLOW">
            <topic>diff_drive_controller/cmd_vel</topic>
            <topic>lift_controller/joint_trajectory</topic>
            <topic>arm_controller/joint_trajectory</topic>
          </topics>
          <services reply="ALLOW">
            <service>request_nomotion_update</service>
            <service>~/describe_parameters</service>
            <service>~/get_parameter_types</service>
            <service>~/get_parameters</service>
            <service>~/get_type_description</service>
            <service>~/list_parameters</service>
            <service>~/set_parameters</service>
            <service>~/set_parameters_atomically</service>
          </services>
        </profile>
      </profiles>
    </enclave>
  </enclaves>
</policy>
