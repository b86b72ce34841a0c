name: planar_test_robot
urdf: planar_robot.urdf
base_link: base_footprint
arm_mount_link: arm_mount
tool_link: tool0
approach_axis: [1.0, 0.0, 0.0]
lift_joint: null
arm_joints: [yaw_joint, pitch_a_joint, pitch_b_joint]
footprint: [[0.2, -0.2], [0.2, 0.2], [-0.2, 0.2], [-0.2, -0.2]]
arm_cartesian_speed_mps: 0.1
base_speed_mps: 0.2
environment_collision_links: []
disabled_collisions: []
