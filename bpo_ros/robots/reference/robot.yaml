# Reference mobile manipulator (see robot.urdf): differential-drive base, vertical lift,
# UR5e-class arm, 0.15 m cleaning tool. Another robot is another URDF + a file like this.
name: bpo_reference_robot
urdf: robot.urdf                 # relative to this file
base_link: base_footprint        # frame of the planner's base pose (x, y, yaw) on the floor
arm_mount_link: arm_mount        # frame the reachability map is expressed in
tool_link: tool0                 # tool tip frame
approach_axis: [0.0, 0.0, 1.0]   # tool's approach direction in tool_link (into the surface)
lift_joint: lift_joint           # prismatic joint between base and arm mount; null if none
arm_joints:                      # base to tool, the joints the map samples
  - shoulder_pan_joint
  - shoulder_lift_joint
  - elbow_joint
  - wrist_1_joint
  - wrist_2_joint
  - wrist_3_joint
# Floor outline of the robot in base_link, counter-clockwise [m].
footprint:
  - [0.30, -0.25]
  - [0.30, 0.25]
  - [-0.30, 0.25]
  - [-0.30, -0.25]
arm_cartesian_speed_mps: 0.1     # mean tool speed along a coverage path (paper, Table I)
base_speed_mps: 0.2              # mean base speed between placements (paper, Table I)
# Links that must stay out of the environment (the fixture). The tool and the wrist that
# carries it touch the surface on purpose and are left out.
environment_collision_links:
  - shoulder_link
  - upper_arm_link
  - forearm_link
  - wrist_1_link
  - wrist_2_link
# Link pairs never checked for self-collision, besides parent/child links (which always
# touch at their joint): the wrist housings sit within a few millimetres of each other by
# design and never collide (checked on 5000 random configurations).
disabled_collisions:
  - [wrist_1_link, wrist_3_link]
