<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>mocap4r2_msgs</name>
  <version>0.0.3</version>
  <description>
    Stand-in for the mocap4r2_msgs/msg/Marker and Markers interfaces, built by hand_kinematics'
    scripts/setup_venv.sh only on machines without a ROS 2 distro (where the distro's
    mocap4r2_msgs is absent). The message definitions are upstream's files unchanged
    (MOCAP4ROS2-Project/mocap4r2_msgs 0.0.3, Apache-2.0, see LICENSE), hence the same type
    hashes. On a ROS 2 distro the real mocap4r2_msgs is used and this package is never built.
  </description>
  <maintainer email="hand-kinematics@example.com">hand_kinematics maintainers</maintainer>
  <license>Apache-2.0</license>

  <buildtool_depend>ament_cmake</buildtool_depend>
  <buildtool_depend>rosidl_default_generators</buildtool_depend>

  <depend>builtin_interfaces</depend>
  <depend>std_msgs</depend>
  <depend>geometry_msgs</depend>

  <exec_depend>rosidl_default_runtime</exec_depend>

  <member_of_group>rosidl_interface_packages</member_of_group>

  <export>
    <build_type>ament_cmake</build_type>
  </export>
</package>
