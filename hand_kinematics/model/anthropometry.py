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
Anthropometric segment lengths as fractions of hand length.

Source
------
Buchholz B, Armstrong TJ, Goldstein SA (1992). Anthropometric data for describing the
kinematics of the human hand. Ergonomics 35(3):261-273. Coefficients as usually quoted from
that paper (segment length = coefficient x hand length HL); the values are those fixed in the
project's model notes (``shared/design/model.md``). This is the only place they appear.

Bone names: ``mc`` metacarpal, ``pp`` proximal phalanx, ``mp`` middle phalanx, ``dp`` distal
phalanx. For the thumb, ``pp`` runs MCP -> IP and ``dp`` IP -> tip; it has no ``mp``.
Units: the fractions are dimensionless; lengths are in metres.
"""

from types import MappingProxyType

ANTHROPOMETRIC_CITATION = (
    'Buchholz B, Armstrong TJ, Goldstein SA (1992). Anthropometric data for describing the '
    'kinematics of the human hand. Ergonomics 35(3):261-273.')

#: digit -> bone -> fraction of hand length (dimensionless).
BONE_FRACTIONS = MappingProxyType({
    'thumb': MappingProxyType({'mc': 0.251, 'pp': 0.196, 'dp': 0.158}),
    'index': MappingProxyType({'mc': 0.374, 'pp': 0.265, 'mp': 0.143, 'dp': 0.097}),
    'middle': MappingProxyType({'mc': 0.373, 'pp': 0.277, 'mp': 0.170, 'dp': 0.108}),
    'ring': MappingProxyType({'mc': 0.336, 'pp': 0.259, 'mp': 0.165, 'dp': 0.107}),
    'little': MappingProxyType({'mc': 0.295, 'pp': 0.206, 'mp': 0.117, 'dp': 0.093}),
})

#: Mean hand length of the paper's nine subjects (m), a sensible default.
DEFAULT_HAND_LENGTH = 0.1838


def bone_lengths_from_hand_length(hand_length):
    """
    Return bone lengths (m) for a hand of the given length.

    Parameters
    ----------
    hand_length : float
        Hand length HL in metres (wrist crease to the tip of the middle finger).

    Returns
    -------
    lengths : dict
        ``{digit: {bone: length_m}}`` for every digit and bone of ``BONE_FRACTIONS``.

    Raises
    ------
    ValueError
        If ``hand_length`` is not a finite length between 0.05 m and 0.40 m (a value above
        that is almost certainly millimetres given as metres).

    """
    hl = float(hand_length)
    if not 0.05 <= hl <= 0.40:
        hint = ' (millimetres? give metres)' if 50.0 <= hl <= 400.0 else ''
        raise ValueError(
            f'hand_length must be in metres within [0.05, 0.40], got {hand_length!r}{hint}')
    return {digit: {bone: frac * hl for bone, frac in bones.items()}
            for digit, bones in BONE_FRACTIONS.items()}
