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
Teleoperation retargeting: a human hand (the core model) to robot hand joint commands.

Two methods behind one interface (:class:`Retargeter`: ``retarget(human) -> q``, ``reset()``):

* ``joint_mapping`` (:class:`JointMappingRetargeter`): per robot joint a linear map of human
  joints, from the configuration;
* ``task_space`` (:class:`TaskSpaceRetargeter`): robot joints that best reproduce the human
  fingertip and thumb-to-fingertip vectors, scaled to the robot, through the URDF's FK.

Pure numpy/scipy/yaml (no ROS); see docs/retargeting.md.
"""

from hand_kinematics.retargeting.base import Retargeter
from hand_kinematics.retargeting.config import (
    ConfigError, load_config, load_robot_hand, METHODS, RobotHand, shipped_configs)
from hand_kinematics.retargeting.joint_mapping import JointMappingRetargeter
from hand_kinematics.retargeting.keypoints import human_from_q, HumanHand, mano21
from hand_kinematics.retargeting.robot_model import RobotModel
from hand_kinematics.retargeting.task_space import TaskSpaceRetargeter


def make_retargeter(robot, method, calibration):
    """
    Return a retargeter.

    Parameters
    ----------
    robot : RobotHand
        The robot model and its configuration.
    method : str
        ``'task_space'`` or ``'joint_mapping'``.
    calibration : hand_kinematics.calibration.Calibration
        The subject (the task-space method aligns the hands with its S1 posture).

    Raises
    ------
    ValueError
        For an unknown method, or a calibration of the other side than the robot's.

    """
    import numpy as np
    if method not in METHODS:
        raise ValueError(f'unknown retargeting method {method!r} (one of {list(METHODS)})')
    if calibration.side != robot.config.side:
        raise ValueError(f'the human hand is a {calibration.side} hand but the robot '
                         f'{robot.config.name!r} is a {robot.config.side} hand')
    if method == 'joint_mapping':
        return JointMappingRetargeter(robot)
    return TaskSpaceRetargeter(robot, human_from_q(calibration, np.zeros(26)))


__all__ = ['ConfigError', 'human_from_q', 'HumanHand', 'JointMappingRetargeter',
           'load_config', 'load_robot_hand', 'make_retargeter', 'mano21', 'METHODS',
           'Retargeter', 'RobotHand', 'RobotModel', 'shipped_configs', 'TaskSpaceRetargeter']
