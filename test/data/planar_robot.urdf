<?xml version="1.0"?>
<!-- A 3-joint test arm whose reachability is known in closed form: a yaw joint, then two
     pitch joints with links of 0.30 m and 0.20 m in the vertical plane; the tool tip is at
     the end of the second link and approaches along it (+x of tool0). No lift. -->
<robot name="planar_test_robot">
  <link name="base_footprint"/>
  <link name="arm_mount"/>
  <joint name="mount_joint" type="fixed">
    <parent link="base_footprint"/>
    <child link="arm_mount"/>
    <origin xyz="0 0 0.5" rpy="0 0 0"/>
  </joint>
  <link name="turret"/>
  <joint name="yaw_joint" type="revolute">
    <parent link="arm_mount"/>
    <child link="turret"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.141592653589793" upper="3.141592653589793" velocity="1" effort="1"/>
  </joint>
  <link name="link_a"/>
  <joint name="pitch_a_joint" type="revolute">
    <parent link="turret"/>
    <child link="link_a"/>
    <origin xyz="0 0 0.1" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-3.141592653589793" upper="3.141592653589793" velocity="1" effort="1"/>
  </joint>
  <link name="link_b"/>
  <joint name="pitch_b_joint" type="revolute">
    <parent link="link_a"/>
    <child link="link_b"/>
    <origin xyz="0.3 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-3.141592653589793" upper="3.141592653589793" velocity="1" effort="1"/>
  </joint>
  <link name="tool0"/>
  <joint name="tool_joint" type="fixed">
    <parent link="link_b"/>
    <child link="tool0"/>
    <origin xyz="0.2 0 0" rpy="0 0 0"/>
  </joint>
</robot>
