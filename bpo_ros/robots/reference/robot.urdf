<?xml version="1.0"?>
<!--
  Reference mobile manipulator of bpo_ros: the paper's platform class.

  - base_footprint: on the floor, x forward, z up; the planner's base pose (x, y, yaw).
  - base_link: differential-drive base, a 0.60 m x 0.50 m box, top at 0.37 m.
  - lift_joint: prismatic, 0 .. 0.50 m, raises the arm mount (a telescopic column coaxial
    with the arm's first joint, mounted 0.15 m ahead of the base centre).
  - shoulder_pan_joint .. wrist_3_joint: a UR5e-class arm built from the UR5e's published
    standard DH parameters (d1 = 0.1625, a2 = -0.425, a3 = -0.3922, d4 = 0.1333,
    d5 = 0.0997, d6 = 0.0996, alpha = pi/2, 0, 0, pi/2, -pi/2, 0). Link k's frame is the
    DH frame k-1 turned by joint k, so joint k+1 sits at (a_k, 0, d_k) turned by alpha_k
    about x, and at zero joint angles the chain is the DH chain at theta = 0.
  - flange: the DH frame 6 (the arm's tool flange).
  - tool0: the tip of a 0.15 m cleaning tool on the flange. Its z axis is the tool's
    approach axis: the tool presses along +z of tool0 into the surface.

  Collision geometry is boxes and cylinders only (coal primitives).
-->
<robot name="bpo_reference_robot">
  <link name="base_footprint"/>

  <link name="base_link">
    <collision>
      <origin xyz="0 0 0.2" rpy="0 0 0"/>
      <geometry><box size="0.6 0.5 0.34"/></geometry>
    </collision>
  </link>
  <joint name="base_joint" type="fixed">
    <parent link="base_footprint"/>
    <child link="base_link"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
  </joint>

  <link name="lift_link">
    <collision>
      <origin xyz="0 0 -0.21" rpy="0 0 0"/>
      <geometry><cylinder radius="0.08" length="0.58"/></geometry>
    </collision>
  </link>
  <joint name="lift_joint" type="prismatic">
    <parent link="base_link"/>
    <child link="lift_link"/>
    <origin xyz="0.15 0 0.37" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="0.0" upper="0.5" velocity="0.1" effort="2000"/>
  </joint>

  <link name="arm_mount"/>
  <joint name="arm_mount_joint" type="fixed">
    <parent link="lift_link"/>
    <child link="arm_mount"/>
    <origin xyz="0 0 0.08" rpy="0 0 0"/>
  </joint>

  <link name="shoulder_link">
    <collision>
      <origin xyz="0 0 0.08125" rpy="0 0 0"/>
      <geometry><cylinder radius="0.065" length="0.1625"/></geometry>
    </collision>
  </link>
  <joint name="shoulder_pan_joint" type="revolute">
    <parent link="arm_mount"/>
    <child link="shoulder_link"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.283185307179586" upper="6.283185307179586" velocity="3.14159" effort="150"/>
  </joint>

  <link name="upper_arm_link">
    <collision>
      <origin xyz="-0.2125 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.055" length="0.425"/></geometry>
    </collision>
  </link>
  <joint name="shoulder_lift_joint" type="revolute">
    <parent link="shoulder_link"/>
    <child link="upper_arm_link"/>
    <origin xyz="0 0 0.1625" rpy="1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.283185307179586" upper="6.283185307179586" velocity="3.14159" effort="150"/>
  </joint>

  <link name="forearm_link">
    <collision>
      <origin xyz="-0.1961 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.045" length="0.3922"/></geometry>
    </collision>
  </link>
  <joint name="elbow_joint" type="revolute">
    <parent link="upper_arm_link"/>
    <child link="forearm_link"/>
    <origin xyz="-0.425 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.141592653589793" upper="3.141592653589793" velocity="3.14159" effort="150"/>
  </joint>

  <link name="wrist_1_link">
    <collision>
      <origin xyz="0 0 0.06665" rpy="0 0 0"/>
      <geometry><cylinder radius="0.04" length="0.1333"/></geometry>
    </collision>
  </link>
  <joint name="wrist_1_joint" type="revolute">
    <parent link="forearm_link"/>
    <child link="wrist_1_link"/>
    <origin xyz="-0.3922 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.283185307179586" upper="6.283185307179586" velocity="3.14159" effort="28"/>
  </joint>

  <link name="wrist_2_link">
    <collision>
      <origin xyz="0 0 0.04985" rpy="0 0 0"/>
      <geometry><cylinder radius="0.04" length="0.0997"/></geometry>
    </collision>
  </link>
  <joint name="wrist_2_joint" type="revolute">
    <parent link="wrist_1_link"/>
    <child link="wrist_2_link"/>
    <origin xyz="0 0 0.1333" rpy="1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.283185307179586" upper="6.283185307179586" velocity="3.14159" effort="28"/>
  </joint>

  <link name="wrist_3_link">
    <collision>
      <origin xyz="0 0 0.0498" rpy="0 0 0"/>
      <geometry><cylinder radius="0.04" length="0.0996"/></geometry>
    </collision>
  </link>
  <joint name="wrist_3_joint" type="revolute">
    <parent link="wrist_2_link"/>
    <child link="wrist_3_link"/>
    <origin xyz="0 0 0.0997" rpy="-1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.283185307179586" upper="6.283185307179586" velocity="3.14159" effort="28"/>
  </joint>

  <link name="flange"/>
  <joint name="flange_joint" type="fixed">
    <parent link="wrist_3_link"/>
    <child link="flange"/>
    <origin xyz="0 0 0.0996" rpy="0 0 0"/>
  </joint>

  <link name="tool_link">
    <collision>
      <origin xyz="0 0 0.06" rpy="0 0 0"/>
      <geometry><cylinder radius="0.03" length="0.12"/></geometry>
    </collision>
  </link>
  <joint name="tool_joint" type="fixed">
    <parent link="flange"/>
    <child link="tool_link"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
  </joint>

  <link name="tool0"/>
  <joint name="tool0_joint" type="fixed">
    <parent link="flange"/>
    <child link="tool0"/>
    <origin xyz="0 0 0.15" rpy="0 0 0"/>
  </joint>
</robot>
