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
"""The interface shared by the retargeting methods."""

from hand_kinematics.model.names import DIGITS
from hand_kinematics.retargeting.keypoints import HumanHand
import numpy as np


class Retargeter:
    """
    Human hand in, robot joint command out, one frame at a time (state: warm start).

    Parameters
    ----------
    robot : hand_kinematics.retargeting.config.RobotHand

    Attributes
    ----------
    robot : RobotHand
    q : ndarray, shape (n,)
        The last command (rad), ``robot.joint_names`` order; the rest posture after
        :meth:`reset`.

    """

    method = ''

    def __init__(self, robot):
        self.robot = robot
        self.q = robot.rest.copy()

    @property
    def joint_names(self):
        """Return the commanded (independent) robot joints, the order of every output."""
        return self.robot.joint_names

    def reset(self):
        """Forget the warm-start state: the next frame starts from the rest posture."""
        self.q = self.robot.rest.copy()

    def valid_fingers(self, valid):
        """Return ``{robot_finger: bool}`` from the human digit validity ``valid`` (5,)."""
        return {f.name: bool(valid[DIGITS.index(f.human)]) for f in self.robot.fingers}

    def retarget(self, human):
        """
        Retarget one frame, or each frame of a sequence in turn.

        Parameters
        ----------
        human : HumanHand
            One or N frames (:func:`hand_kinematics.retargeting.keypoints.human_from_q`).

        Returns
        -------
        ndarray, shape (n,) for one frame or (N, n)
            Robot joint command (rad), within the URDF's position limits, never NaN. The
            joints moving a robot finger whose human digit is unknown hold their last value.

        """
        if not isinstance(human, HumanHand):
            raise TypeError(f'retarget expects a HumanHand, got {type(human).__name__}')
        out = np.empty((len(human), self.robot.model.n))
        for i in range(len(human)):
            out[i] = self._step(human.frame(i))
        return out[0] if len(human) == 1 else out

    def _step(self, frame):
        raise NotImplementedError


__all__ = ['Retargeter']
