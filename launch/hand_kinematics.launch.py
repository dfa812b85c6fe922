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
"""
Launch robot_state_publisher (hand URDF), hand_kinematics_node and optionally rviz2.

For ROS 2 distros (Humble, Jazzy, Kilted), and the plain-Python venv where ros2launch is
installed (there without robot_state_publisher and rviz2)::

    ros2 launch hand_kinematics hand_kinematics.launch.py side:=right use_rviz:=true
    ros2 launch hand_kinematics hand_kinematics.launch.py use_robot_state_publisher:=false

The URDF given to robot_state_publisher is generated at launch time from the calibration file
if it exists (``hand_kinematics.urdf.urdf_from_calibration``), otherwise from the default
hand (``hand_kinematics.identification.default_calibration``). After ``~/identify`` the node
pushes the identified hand's URDF to robot_state_publisher itself.

robot_state_publisher starts first, and every package an enabled action needs
(robot_state_publisher, rviz2) is looked up before anything starts: a missing one stops the
launch with a message naming it and the argument that turns it off, and no
hand_kinematics_node is left running without it.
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


def _robot_description(context):
    """Return the URDF text for the launch arguments (calibration file or default hand)."""
    from hand_kinematics.calibration import load_calibration
    from hand_kinematics.identification import default_calibration
    from hand_kinematics.urdf import urdf_from_calibration

    side = LaunchConfiguration('side').perform(context)
    prefix = LaunchConfiguration('prefix').perform(context) or (
        'rh_' if side == 'right' else 'lh_')
    hand_length = float(LaunchConfiguration('hand_length').perform(context))
    path = LaunchConfiguration('calibration_file').perform(context) or \
        _default_calibration_path(side)
    path = os.path.expanduser(path)
    if os.path.isfile(path):
        calibration = load_calibration(path)
    else:
        calibration = default_calibration(hand_length, side)
    return urdf_from_calibration(calibration, prefix)


def _is_true(context, name):
    """Evaluate a true/false launch argument the way ``IfCondition`` does (else an error)."""
    return IfCondition(LaunchConfiguration(name)).evaluate(context)


def _launch_setup(context, *args, **kwargs):
    use_state_publisher = _is_true(context, 'use_robot_state_publisher')
    use_rviz = _is_true(context, 'use_rviz')
    _require_packages(
        ([('robot_state_publisher', 'pass use_robot_state_publisher:=false')]
         if use_state_publisher else [])
        + ([('rviz2', 'pass use_rviz:=false')] if use_rviz else []))
    side = LaunchConfiguration('side')
    node_parameters = [
        LaunchConfiguration('params_file'),
        {'side': side,
         'prefix': LaunchConfiguration('prefix'),
         'hand_length': LaunchConfiguration('hand_length'),
         'calibration_file': LaunchConfiguration('calibration_file')},
    ]
    hand_node = Node(
        package='hand_kinematics', executable='hand_kinematics_node',
        name='hand_kinematics_node', output='screen', parameters=node_parameters,
        remappings=[('markers', LaunchConfiguration('markers_topic'))])
    actions = []
    if use_state_publisher:  # first: it must be running before the node pushes a URDF to it
        actions.append(Node(
            package='robot_state_publisher', executable='robot_state_publisher',
            name='robot_state_publisher', output='screen',
            parameters=[{'robot_description': _robot_description(context)}]))
    actions.append(hand_node)
    if use_rviz:
        actions.append(Node(
            package='rviz2', executable='rviz2', name='rviz2', output='screen',
            arguments=['-d', LaunchConfiguration('rviz_config')]))
    return actions


def generate_launch_description():
    """Declare the arguments and the set-up function."""
    share = get_package_share_directory('hand_kinematics')
    return LaunchDescription([
        DeclareLaunchArgument('side', default_value='right',
                              description="Hand that wears the markers: 'right' or 'left'"),
        DeclareLaunchArgument('prefix', default_value='',
                              description="Joint/TF name prefix; '' = rh_ or lh_ by side"),
        DeclareLaunchArgument('hand_length', default_value='0.1838',
                              description='Hand length HL (m), wrist crease to middle '
                                          'fingertip'),
        DeclareLaunchArgument('calibration_file', default_value='',
                              description="Calibration YAML; '' = "
                                          '$ROS_HOME/hand_kinematics/calibration_<side>.yaml'),
        DeclareLaunchArgument('markers_topic', default_value='markers',
                              description='MarkerArray topic of the mocap system (remaps '
                                          'the node input "markers")'),
        DeclareLaunchArgument('params_file',
                              default_value=os.path.join(share, 'config',
                                                         'hand_kinematics.yaml'),
                              description='Parameters file of hand_kinematics_node'),
        DeclareLaunchArgument('use_robot_state_publisher', default_value='true',
                              description='Start robot_state_publisher with the hand URDF '
                                          '(true/false; false where it is not installed or '
                                          'another one already runs)'),
        DeclareLaunchArgument('use_rviz', default_value='false',
                              description='Start rviz2 with config/hand_kinematics.rviz '
                                          '(true/false)'),
        DeclareLaunchArgument('rviz_config',
                              default_value=os.path.join(share, 'config',
                                                         'hand_kinematics.rviz'),
                              description='rviz2 configuration file'),
        OpaqueFunction(function=_launch_setup),
    ])
