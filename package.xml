<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>bpo_ros</name>
  <version>0.1.0</version>
  <description>
    Base placement optimisation for coverage mobile manipulation tasks: where a mobile
    manipulator should park so that its arm covers a whole surface, as a ROS 2 planner
    node (service, action, PoseArray goals) and an execution node.
  </description>
  <maintainer email="maintainers@bpo-ros.dev">bpo_ros maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>bpo_interfaces</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>visualization_msgs</exec_depend>
  <exec_depend>trajectory_msgs</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>pinocchio</exec_depend>
  <exec_depend>coal</exec_depend>
  <exec_depend>python3-open3d-pip</exec_depend>
  <exec_depend>python3-deap</exec_depend>
  <exec_depend>python3-numba</exec_depend>
  <exec_depend>python3-scipy</exec_depend>

  <test_depend>ament_flake8</test_depend>
  <test_depend>ament_pep257</test_depend>
  <test_depend>python3-pytest</test_depend>
  <test_depend>python3-hypothesis</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
