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
Demo on a ROS 2 distro: the mocap simulator feeding hand_kinematics (+ rviz2).

    ros2 launch hand_kinematics demo.launch.py use_rviz:=true

Includes ``hand_kinematics.launch.py`` (robot_state_publisher, then the node; rviz2 with
``use_rviz``), adds ``mocap_simulator`` (S1, D1, D2, D3) and calls
``/hand_kinematics_node/identify`` once, ``identify_delay`` seconds after start (inside S1:
the simulator waits for the node's subscription, then holds S1 for 8 s). Without a distro,
use ``bash scripts/demo.sh`` instead (or, where ros2launch is installed in the venv,
``use_rviz:=false use_robot_state_publisher:=false``).
"""

import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import (
    DeclareLaunchArgument, ExecuteProcess, IncludeLaunchDescription, TimerAction)
from launch.launch_description_sources import PythonLaunchDescriptionSource
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node


def generate_launch_description():
    """Declare the arguments, include the main launch file, add the simulator and identify."""
    share = get_package_share_directory('hand_kinematics')
    main_launch = IncludeLaunchDescription(
        PythonLaunchDescriptionSource(os.path.join(share, 'launch',
                                                   'hand_kinematics.launch.py')),
        launch_arguments={
            'side': LaunchConfiguration('side'),
            'use_rviz': LaunchConfiguration('use_rviz'),
            'use_robot_state_publisher': LaunchConfiguration('use_robot_state_publisher'),
            'calibration_file': LaunchConfiguration('calibration_file'),
        }.items())
    simulator = Node(
        package='hand_kinematics', executable='mocap_simulator', name='mocap_simulator',
        output='screen',
        parameters=[{
            'side': LaunchConfiguration('side'),
            'rate': LaunchConfiguration('rate'),
            'loop': LaunchConfiguration('loop'),
            'tasks': ['S1', 'D1', 'D2', 'D3'],
            'durations': [8.0, 6.0, 8.0, 8.0],
            'wait_for_subscribers': 1,
        }])
    identify = TimerAction(
        period=LaunchConfiguration('identify_delay'),
        actions=[ExecuteProcess(
            cmd=['ros2', 'service', 'call', '/hand_kinematics_node/identify',
                 'std_srvs/srv/Trigger'],
            output='screen')])
    return LaunchDescription([
        DeclareLaunchArgument('side', default_value='right',
                              description="Simulated hand side: 'right' or 'left'"),
        DeclareLaunchArgument('rate', default_value='100.0',
                              description='Mocap frame rate (Hz)'),
        DeclareLaunchArgument('loop', default_value='true',
                              description='Replay the simulated trial forever (true/false)'),
        DeclareLaunchArgument('use_rviz', default_value='true',
                              description='Start rviz2 (true/false)'),
        DeclareLaunchArgument('use_robot_state_publisher', default_value='true',
                              description='Start robot_state_publisher with the hand URDF '
                                          '(true/false)'),
        DeclareLaunchArgument('calibration_file', default_value='/tmp/hand_kinematics_demo_'
                                                                'calibration.yaml',
                              description='Calibration YAML the demo writes (kept out of '
                                          '~/.ros)'),
        DeclareLaunchArgument('identify_delay', default_value='6.0',
                              description='Seconds after start to call ~/identify (within '
                                          'the 8 s S1 phase, counted from the node start)'),
        main_launch,
        simulator,
        identify,
    ])
