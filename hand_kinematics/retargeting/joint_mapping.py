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
Joint-space retargeting: each robot joint a linear function of human joints.

``q_robot[j] = offset_j + sum_k gain_jk * q_human[k]`` (rad), from the configuration's
``joint_mapping`` (several human joints may couple into one robot joint); then clipped to the
URDF limits. Mimic joints are never commanded: the robot model computes them from their
master (a configuration that lists one is rejected). Independent joints the configuration
does not list stay at the rest posture. A robot finger whose human digit is unknown holds,
with every joint that moves it.
"""

from hand_kinematics.model.names import JOINTS
from hand_kinematics.retargeting.base import Retargeter
import numpy as np


class JointMappingRetargeter(Retargeter):
    """
    Linear joint mapping (see the module docstring).

    Parameters
    ----------
    robot : hand_kinematics.retargeting.config.RobotHand

    Attributes
    ----------
    gains : ndarray, shape (n, 26)
        rad/rad, rows ``robot.joint_names``, columns ``JOINTS``.
    offsets : ndarray, shape (n,)
        rad.
    mapped : ndarray of bool, shape (n,)
        Joint listed in the configuration (else it stays at rest).

    """

    method = 'joint_mapping'

    def __init__(self, robot):
        super().__init__(robot)
        names = robot.joint_names
        self.gains = np.zeros((len(names), len(JOINTS)))
        self.offsets = robot.rest.copy()
        self.mapped = np.zeros(len(names), dtype=bool)
        for jm in robot.config.joint_mapping:
            i = names.index(jm.joint)
            self.mapped[i] = True
            self.offsets[i] = jm.offset
            for hj, g in jm.gains.items():
                self.gains[i, JOINTS.index(hj)] = g

    def apply(self, q_human):
        """
        Return the unclipped mapping of human joint angles.

        Parameters
        ----------
        q_human : array_like, shape (26,)
            rad, ``JOINTS`` order; NaN where unknown.

        Returns
        -------
        ndarray, shape (n,)
            rad; NaN for a robot joint that uses an unknown human joint.

        """
        q = np.asarray(q_human, dtype=float)
        known = np.isfinite(q)
        out = self.offsets + self.gains @ np.where(known, q, 0.0)
        out[(self.gains != 0.0) @ ~known] = np.nan
        return out

    def _step(self, frame):
        model = self.robot.model
        held = self.robot.held_joints(self.valid_fingers(frame.valid[0]))
        target = model.clip(self.apply(frame.q[0]))
        q = np.where(held | ~np.isfinite(target), self.q, target)
        self.q = model.clip(q)
        return self.q.copy()


__all__ = ['JointMappingRetargeter']
