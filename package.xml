<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>hand_kinematics</name>
  <version>0.1.0</version>
  <description>
    Human hand kinematics from motion-capture markers: hand and thumb base frames, surface
    angles, centres of rotation and skeletal joint angles, published as JointState and TF.
  </description>
  <maintainer email="hand-kinematics@example.com">hand_kinematics maintainers</maintainer>
  <license>Apache-2.0</license>

  <!-- Every package the code imports (hand_kinematics/, launch/) or the launch files run. -->
  <exec_depend>rclpy</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>visualization_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>trajectory_msgs</exec_depend>
  <exec_depend>tf2_msgs</exec_depend>
  <!-- input_type mocap4r2_markers (imported only then); the mocap4r2 drivers' messages -->
  <exec_depend>mocap4r2_msgs</exec_depend>
  <!-- the Python module tf2_ros (TransformBroadcaster, StaticTransformBroadcaster) -->
  <exec_depend>tf2_ros_py</exec_depend>
  <!-- static_transform_publisher (teleop.launch.py) -->
  <exec_depend>tf2_ros</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>launch</exec_depend>
  <exec_depend>launch_ros</exec_depend>
  <exec_depend>ros2launch</exec_depend>
  <exec_depend>robot_state_publisher</exec_depend>
  <exec_depend>rviz2</exec_depend>
  <!-- demo.launch.py calls the node's ~/identify with `ros2 service call` -->
  <exec_depend>ros2service</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-numba</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-lxml</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <!-- GIF output of `hand_kinematics_tool retarget` (matplotlib's PillowWriter) -->
  <exec_depend>python3-pil</exec_depend>
  <!-- progress bars of hand_kinematics_tool (process, identify, folders of trials) -->
  <exec_depend>python3-tqdm</exec_depend>
  <!-- Optional, imported only when used, no rosdep keys (pip install ezc3d rosbags
       yourdfpy): ezc3d (C3D files), rosbags (rosbag2 files), yourdfpy (render with URDF). -->

  <test_depend>ament_copyright</test_depend>
  <test_depend>ament_flake8</test_depend>
  <test_depend>ament_pep257</test_depend>
  <test_depend>ament_xmllint</test_depend>
  <test_depend>launch_testing</test_depend>
  <test_depend>launch_testing_ros</test_depend>
  <test_depend>python3-pytest</test_depend>
  <test_depend>python3-pytest-timeout</test_depend>
  <test_depend>python3-hypothesis</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
