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
Launch hand_kinematics_node, robot_state_publisher (hand URDF) and optionally rviz2.

For ROS 2 distros (Humble, Jazzy, Kilted)::

    ros2 launch hand_kinematics hand_kinematics.launch.py side:=right use_rviz:=true

The URDF given to robot_state_publisher is generated at launch time from the calibration file
if it exists (``hand_kinematics.urdf.urdf_from_calibration``), otherwise from the default
hand (``hand_kinematics.identification.default_calibration``). After ``~/identify`` the node
pushes the identified hand's URDF to robot_state_publisher itself.
"""

import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, OpaqueFunction
from launch.conditions import IfCondition
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node


def _default_calibration_path(side):
    ros_home = os.environ.get('ROS_HOME') or os.path.join(os.path.expanduser('~'), '.ros')
    return os.path.join(ros_home, 'hand_kinematics', f'calibration_{side}.yaml')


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


def _launch_setup(context, *args, **kwargs):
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
    state_publisher = Node(
        package='robot_state_publisher', executable='robot_state_publisher',
        name='robot_state_publisher', output='screen',
        parameters=[{'robot_description': _robot_description(context)}])
    rviz = Node(
        package='rviz2', executable='rviz2', name='rviz2', output='screen',
        arguments=['-d', LaunchConfiguration('rviz_config')],
        condition=IfCondition(LaunchConfiguration('use_rviz')))
    return [hand_node, state_publisher, rviz]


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
        DeclareLaunchArgument('use_rviz', default_value='false',
                              description='Start rviz2 with config/hand_kinematics.rviz '
                                          '(true/false)'),
        DeclareLaunchArgument('rviz_config',
                              default_value=os.path.join(share, 'config',
                                                         'hand_kinematics.rviz'),
                              description='rviz2 configuration file'),
        OpaqueFunction(function=_launch_setup),
    ])
