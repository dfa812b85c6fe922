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
Names of digits, landmarks, joints and centres of rotation, and each digit's chain.

The names and their order are fixed by the project's model notes (``docs/conventions.md``):
other tools (CSV columns, JointState, URDF, TF) depend on them.

A digit is a serial chain of bones. The chain starts at a *base point* P0 (the first joint)
and runs through points P1 ... Pn, each the distal end of one bone; Pn is the fingertip.
At every point but the tip sits a joint of one or two DoF (``dofs``). On the surface level
the points are markers; on the skeletal level they are centres of rotation (CoRs), except the
tip, which is the skeletal end point (no skin offset). The ring and little chains start at
their CMC joint, which carries no marker (``markers[0] is None``) and no CoR name: its
location is identified in the reference posture.
"""

from dataclasses import dataclass
from typing import Optional, Tuple

#: Digits in the order used everywhere (1 thumb ... 5 little).
DIGITS = ('thumb', 'index', 'middle', 'ring', 'little')

#: The 25 canonical marker labels, in the order used for (N, 25, 3) arrays and CSV columns.
LANDMARKS = (
    'BH0', 'BHx', 'BHy', 'BT0', 'BTx', 'BTy',
    'MCP1', 'IP1', 'Tip1',
    'MCP2', 'PIP2', 'DIP2', 'Tip2',
    'MCP3', 'PIP3', 'DIP3', 'Tip3',
    'MCP4', 'PIP4', 'DIP4', 'Tip4',
    'MCP5', 'PIP5', 'DIP5', 'Tip5',
)


@dataclass(frozen=True)
class DigitChain:
    """
    Structure of one digit's kinematic chain (names only, no numbers).

    Attributes
    ----------
    name : str
        Digit name (``'thumb'`` ... ``'little'``).
    parent : str
        Frame the chain's base is fixed in: ``'bh'`` (fingers) or ``'bt'`` (thumb).
    joints : tuple of str
        Joint name at each point P0 ... P(n-1) (``'cmc'``, ``'mcp'``, ``'pip'``, ...).
    dofs : tuple of int
        Number of DoF of each of those joints (2: ab/ad or pronation, then flexion; 1: flexion).
    bones : tuple of str
        Bone from P(k) to P(k+1), keys of the anthropometric table.
    markers : tuple of (str or None)
        Landmark at each point P0 ... Pn; ``None`` where the point carries no marker.

    """

    name: str
    parent: str
    joints: Tuple[str, ...]
    dofs: Tuple[int, ...]
    bones: Tuple[str, ...]
    markers: Tuple[Optional[str], ...]

    @property
    def joint_names(self):
        """Return the DoF names of this digit in JointState order, e.g. ``index_mcp_abd``."""
        names = []
        for joint, dof in zip(self.joints, self.dofs):
            if dof == 2:
                first = 'pron' if (self.name == 'thumb' and joint == 'ip') else 'abd'
                names.append(f'{self.name}_{joint}_{first}')
            names.append(f'{self.name}_{joint}_flex')
        return tuple(names)

    @property
    def cor_names(self):
        """Return the CoR name at each point P0 ... P(n-1), ``None`` where there is none."""
        return tuple(None if m is None else f'{self.name}_{j}'
                     for j, m in zip(self.joints, self.markers[:-1]))


DIGIT_CHAINS = {
    'thumb': DigitChain('thumb', 'bt', ('cmc', 'mcp', 'ip'), (2, 2, 2), ('mc', 'pp', 'dp'),
                        ('BT0', 'MCP1', 'IP1', 'Tip1')),
    'index': DigitChain('index', 'bh', ('mcp', 'pip', 'dip'), (2, 1, 1), ('pp', 'mp', 'dp'),
                        ('MCP2', 'PIP2', 'DIP2', 'Tip2')),
    'middle': DigitChain('middle', 'bh', ('mcp', 'pip', 'dip'), (2, 1, 1), ('pp', 'mp', 'dp'),
                         ('MCP3', 'PIP3', 'DIP3', 'Tip3')),
    'ring': DigitChain('ring', 'bh', ('cmc', 'mcp', 'pip', 'dip'), (2, 2, 1, 1),
                       ('mc', 'pp', 'mp', 'dp'), (None, 'MCP4', 'PIP4', 'DIP4', 'Tip4')),
    'little': DigitChain('little', 'bh', ('cmc', 'mcp', 'pip', 'dip'), (2, 2, 1, 1),
                         ('mc', 'pp', 'mp', 'dp'), (None, 'MCP5', 'PIP5', 'DIP5', 'Tip5')),
}

#: The 26 joint coordinates q (and surface angles Q) in the fixed order.
JOINTS = tuple(n for d in DIGITS for n in DIGIT_CHAINS[d].joint_names)

#: The 15 centres of rotation in the fixed order.
CORS = tuple(c for d in DIGITS for c in DIGIT_CHAINS[d].cor_names if c is not None)

#: Joints that no muscle drives (the thumb IP pronation of the 6-DoF thumb).
PASSIVE_JOINTS = ('thumb_ip_pron',)

assert len(JOINTS) == 26 and len(CORS) == 15 and len(LANDMARKS) == 25


def _indexer(names, what):
    lookup = {n: i for i, n in enumerate(names)}

    def index(name):
        try:
            return lookup[name]
        except KeyError:
            raise ValueError(f'unknown {what} {name!r}; expected one of {names}') from None
    return index


landmark_index = _indexer(LANDMARKS, 'landmark')
joint_index = _indexer(JOINTS, 'joint')
cor_index = _indexer(CORS, 'centre of rotation')


def prefixed_joint_names(prefix):
    """Return the 26 JointState/URDF joint names with a side prefix (e.g. ``'rh_'``)."""
    return tuple(prefix + n for n in JOINTS)
