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
Model definition: names, D-H tables and anthropometric data (data only, no code paths).

Everything that names a landmark, a joint, a centre of rotation or a digit, and every
numeric table of the method, lives in this sub-package and nowhere else.
"""

from hand_kinematics.model.anthropometry import (
    ANTHROPOMETRIC_CITATION, BONE_FRACTIONS, bone_lengths_from_hand_length)
from hand_kinematics.model.names import (
    cor_index, CORS, DIGIT_CHAINS, DigitChain, DIGITS, joint_index, JOINTS, landmark_index,
    LANDMARKS, PASSIVE_JOINTS, prefixed_joint_names)

__all__ = [
    'ANTHROPOMETRIC_CITATION', 'BONE_FRACTIONS', 'CORS', 'DIGITS', 'DIGIT_CHAINS',
    'DigitChain', 'JOINTS', 'LANDMARKS', 'PASSIVE_JOINTS', 'bone_lengths_from_hand_length',
    'cor_index', 'joint_index', 'landmark_index', 'prefixed_joint_names',
]
