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
Denavit-Hartenberg tables A1 (surface) and A2 (skeletal) as data.

Source: Ma'touq, Hu, Haddadin (2018), Appendix 1, Tables A1 and A2, as transcribed cleanly in
the project's model notes. Classical (distal) D-H:
``T_k = Rz(theta_k) . Tz(d_k) . Tx(a_k) . Rx(alpha_k)``.

Each row is ``(joint_dof_name, d, a, alpha)``:

- ``joint_dof_name``: the DoF whose angle is ``theta_k`` (Q on the surface, q on the skeleton);
- ``d``: ``None`` for a structural zero, or the D-H offset symbol (``'D'`` on the surface,
  ``'d'`` on the skeleton), which the model measures (D) or fits (d);
- ``a``: ``None`` for a structural zero, or the bone key (``'mc'``, ``'pp'``, ``'mp'``,
  ``'dp'``); the surface table uses the measured surface length L of that segment, the
  skeletal table the bone length l;
- ``alpha``: the link twist in radians.

Tables A1 and A2 have the same form, so one table serves both levels; the level decides what
the symbols stand for. Units: lengths in metres, angles in radians.
"""

from math import pi
from types import MappingProxyType

DH_CITATION = ("Ma'touq J, Hu T, Haddadin S (2018). Sub-millimetre accurate human hand "
               'kinematics: from surface to skeleton. Comput Methods Biomech Biomed Eng '
               '21(2):113-128, Appendix 1, Tables A1-A2.')

_FINGER = (  # index, middle
    ('mcp_abd', None, None, pi / 2),
    ('mcp_flex', None, 'pp', 0.0),
    ('pip_flex', 'd', 'mp', 0.0),
    ('dip_flex', 'd', 'dp', 0.0),
)
_PALM_FINGER = (  # ring, little (the palm arc at the CMC)
    ('cmc_abd', None, None, pi / 2),
    ('cmc_flex', None, 'mc', -pi / 2),
    ('mcp_abd', None, None, pi / 2),
    ('mcp_flex', None, 'pp', 0.0),
    ('pip_flex', 'd', 'mp', 0.0),
    ('dip_flex', 'd', 'dp', 0.0),
)
_THUMB = (
    ('cmc_abd', None, None, pi / 2),
    ('cmc_flex', None, 'mc', -pi / 2),
    ('mcp_abd', None, None, pi / 2),
    ('mcp_flex', None, 'pp', -pi / 2),
    ('ip_pron', None, None, pi / 2),
    ('ip_flex', None, 'dp', 0.0),
)

#: digit -> tuple of D-H rows (see module docstring); DoF names lack the digit prefix.
DH_TABLE = MappingProxyType({
    'thumb': _THUMB, 'index': _FINGER, 'middle': _FINGER,
    'ring': _PALM_FINGER, 'little': _PALM_FINGER,
})
