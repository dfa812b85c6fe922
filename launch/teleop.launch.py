# Copyright 2026 hand_kinematics contributors
#
# Licensed under the Apache License, Version 2.0 (the "License");
# you may not use this file except in compliance with the License.
# You may obtain a copy of the License at
#
#     http://www.apache.org/licenses/LICENSE-2.0
#
# Unless required by applicable law or agreed to in writing, software
# distributed under the License is distributed on an "AS IS" BASIS,
# WITHOUT WARRANTIES OR CONDITIONS OF ANY KIND, either express or implied.
# See the License for the specific language governing permissions and
# limitations under the License.
#
# SPDX-License-Identifier: Apache-2.0
r"""
Teleoperation: the human hand node, the retargeting node and both hands in rviz2.

For ROS 2 distros (Humble, Jazzy, Kilted)::

    ros2 launch hand_kinematics teleop.launch.py robot:=allegro_right \\
        robot_urdf:=/path/to/allegro_hand_right.urdf use_rviz:=true

Starts ``hand_kinematics_node`` (markers -> human ``joint_states`` and TF),
``robot_state_publisher`` for the human hand (the generated hand URDF, as in
hand_kinematics.launch.py), ``hand_retargeting_node`` (human ``joint_states`` -> robot
command on ``/hand_retargeting_node/joint_command``), a second ``robot_state_publisher`` in
namespace ``robot`` (TF prefix ``robot/``) that shows the commanded robot hand, a static
transform that places the robot hand ``robot_offset`` m beside the human one in the mocap
frame, and rviz2 with ``config/teleop.rviz``. The retargeting node waits for
``ros2 service call /hand_retargeting_node/enable std_srvs/srv/SetBool "{data: true}"``.

``use_robot_state_publisher:=false`` leaves out both robot_state_publishers and the static
transform (the visualisation side); ``use_rviz:=false`` leaves out rviz2. The state
publishers start first, and every package an enabled action needs (robot_state_publisher,
tf2_ros, rviz2) is looked up before anything starts: a missing one stops the launch with a
message naming it, and no node is left running without it.
"""

import os

from ament_index_python.packages import get_package_share_directory
from hand_kinematics.launch_support import (
    default_calibration_path as _default_calibration_path, require_packages as _require_packages)
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, OpaqueFunction
from launch.conditions import IfCondition
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node


def _is_true(context, name):
    """Evaluate a true/false launch argument the way ``IfCondition`` does (else an error)."""
    return IfCondition(LaunchConfiguration(name)).evaluate(context)


def _launch_setup(context, *args, **kwargs):
    from hand_kinematics.calibration import load_calibration
    from hand_kinematics.identification import default_calibration
    from hand_kinematics.retargeting import load_config, RobotModel
    from hand_kinematics.urdf import urdf_from_calibration

    use_state_publishers = _is_true(context, 'use_robot_state_publisher')
    use_rviz = _is_true(context, 'use_rviz')
    hint = 'pass use_robot_state_publisher:=false'
    _require_packages(
        ([('robot_state_publisher', hint), ('tf2_ros', hint)] if use_state_publishers else [])
        + ([('rviz2', 'pass use_rviz:=false')] if use_rviz else []))
    robot = LaunchConfiguration('robot').perform(context)
    robot_urdf = os.path.expanduser(LaunchConfiguration('robot_urdf').perform(context))
    side = load_config(robot).side
    calibration_file = os.path.expanduser(
        LaunchConfiguration('calibration_file').perform(context)
        or _default_calibration_path(side))
    if os.path.isfile(calibration_file):
        calibration = load_calibration(calibration_file)
    else:
        calibration = default_calibration(side=side)
    with open(robot_urdf, encoding='utf-8') as f:
        robot_description = f.read()
    robot_root = RobotModel(robot_urdf).root
    marker_frame = LaunchConfiguration('marker_frame').perform(context)
    offset = LaunchConfiguration('robot_offset').perform(context)

    hand_node = Node(
        package='hand_kinematics', executable='hand_kinematics_node',
        name='hand_kinematics_node', output='screen',
        parameters=[{'side': side, 'calibration_file': calibration_file}],
        remappings=[('markers', LaunchConfiguration('markers_topic'))])
    human_state_publisher = Node(
        package='robot_state_publisher', executable='robot_state_publisher',
        name='robot_state_publisher', output='screen',
        parameters=[{'robot_description': urdf_from_calibration(calibration)}])
    retargeting_node = Node(
        package='hand_kinematics', executable='hand_retargeting_node',
        name='hand_retargeting_node', output='screen',
        parameters=[{'robot': robot, 'robot_urdf': robot_urdf,
                     'method': LaunchConfiguration('method'),
                     'calibration_file': calibration_file}])
    robot_state_publisher = Node(
        package='robot_state_publisher', executable='robot_state_publisher',
        name='robot_state_publisher', namespace='robot', output='screen',
        parameters=[{'robot_description': robot_description, 'frame_prefix': 'robot/'}],
        remappings=[('joint_states', '/hand_retargeting_node/joint_command')])
    beside = Node(
        package='tf2_ros', executable='static_transform_publisher', name='robot_beside_human',
        arguments=['--x', '0', '--y', offset, '--z', '0', '--frame-id', marker_frame,
                   '--child-frame-id', f'robot/{robot_root}'])
    rviz = Node(
        package='rviz2', executable='rviz2', name='rviz2', output='screen',
        arguments=['-d', LaunchConfiguration('rviz_config')])
    # The state publishers first: the node pushes the identified URDF to the human one.
    return (([human_state_publisher, robot_state_publisher, beside]
             if use_state_publishers else [])
            + [hand_node, retargeting_node]
            + ([rviz] if use_rviz else []))


def generate_launch_description():
    """Declare the arguments and the set-up function."""
    share = get_package_share_directory('hand_kinematics')
    return LaunchDescription([
        DeclareLaunchArgument('robot', default_value='allegro_right',
                              description='Retargeting configuration (shipped name or YAML)'),
        DeclareLaunchArgument('robot_urdf', description="The robot hand's URDF file"),
        DeclareLaunchArgument('method', default_value='task_space',
                              description="'task_space' or 'joint_mapping'"),
        DeclareLaunchArgument('calibration_file', default_value='',
                              description="Calibration YAML; '' = "
                                          '$ROS_HOME/hand_kinematics/calibration_<side>.yaml'),
        DeclareLaunchArgument('markers_topic', default_value='markers',
                              description='MarkerArray topic of the mocap system'),
        DeclareLaunchArgument('marker_frame', default_value='mocap',
                              description='Frame of the markers (rviz fixed frame)'),
        DeclareLaunchArgument('robot_offset', default_value='0.3',
                              description='Robot hand shown this far (m) along y of the '
                                          'marker frame'),
        DeclareLaunchArgument('use_robot_state_publisher', default_value='true',
                              description='Start the human and the robot '
                                          'robot_state_publisher and the static transform '
                                          'between them (true/false)'),
        DeclareLaunchArgument('use_rviz', default_value='true',
                              description='Start rviz2 with config/teleop.rviz'),
        DeclareLaunchArgument('rviz_config',
                              default_value=os.path.join(share, 'config', 'teleop.rviz'),
                              description='rviz2 configuration file'),
        OpaqueFunction(function=_launch_setup),
    ])
