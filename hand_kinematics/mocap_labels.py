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
The label of a ``mocap4r2_msgs/Marker``: its name, or its index through a map.

The mocap4r2 drivers (OptiTrack, Vicon, Qualisys, Technaid) publish
``mocap4r2_msgs/msg/Markers``; each ``Marker`` carries an ``id_type`` (``USE_NAME`` 0,
``USE_INDEX`` 1, ``USE_BOTH`` 2), a ``marker_index`` (int32) and a ``marker_name``. The
label of a marker is, by one rule used by the live node and the rosbag2 reader alike:

1. its ``marker_name`` (white space stripped) when it has one and ``id_type`` is not
   ``USE_INDEX``;
2. otherwise the label that the index map gives its ``marker_index``;
3. otherwise none: an *unknown index*, and the marker is ignored (the node warns, naming
   the indices).

The label found is then resolved by the rule of every source (:mod:`hand_kinematics.labels`:
``label_map``, ``label_prefix``), so an index map may give canonical labels (``'0=BH0'``)
or the lab's own names that ``label_map`` maps.

This module is ROS-free (used by ``hand_kinematics.ros`` and ``hand_kinematics.io`` alike).
"""

from collections.abc import Mapping
from typing import Dict, Optional, Sequence, Union

__all__ = ['IndexMapEntries', 'marker_label', 'parse_index_map', 'USE_BOTH', 'USE_INDEX',
           'USE_NAME']

#: ``mocap4r2_msgs/Marker`` ``id_type`` values.
USE_NAME, USE_INDEX, USE_BOTH = 0, 1, 2

#: Range of ``marker_index`` (int32 in the message).
_INT32 = (-(1 << 31), (1 << 31) - 1)

#: ``'index=label'`` strings, or a mapping ``{index: label}``, or None (no map).
IndexMapEntries = Union[Mapping, Sequence[str], None]


def parse_index_map(entries: IndexMapEntries) -> Dict[int, str]:
    """
    Parse ``'index=label'`` entries (the node's ``marker_index_map``) into a dict.

    Parameters
    ----------
    entries : sequence of str or mapping
        ``'index=label'`` strings (empty strings are ignored, as a ROS string array
        parameter cannot be empty), or ``{index: label}``; None or empty: no map.

    Returns
    -------
    dict
        ``{marker_index: label}``.

    Raises
    ------
    ValueError
        If an entry has no ``=``, an index that is not an int32 integer, an empty label, or
        repeats an index.

    """
    if isinstance(entries, Mapping):
        items = [(str(index), str(label)) for index, label in entries.items()]
    else:
        items = []
        for entry in entries or ():
            if entry == '':
                continue
            if not isinstance(entry, str) or '=' not in entry:
                raise ValueError(f'marker_index_map entry {entry!r} must read "index=label" '
                                 "(e.g. '0=BH0')")
            index, _, label = entry.partition('=')
            items.append((index.strip(), label.strip()))
    out: Dict[int, str] = {}
    for index_text, label in items:
        try:
            index = int(index_text)
        except ValueError:
            raise ValueError(f'marker_index_map entry {index_text}={label}: {index_text!r} '
                             'is not an integer marker_index') from None
        if not _INT32[0] <= index <= _INT32[1]:
            raise ValueError(f'marker_index_map entry {index_text}={label}: the index is '
                             'outside int32')
        if not label:
            raise ValueError(f'marker_index_map entry {index_text!r} has an empty label')
        if index in out:
            raise ValueError(f'marker_index_map: index {index} is mapped twice')
        out[index] = label
    return out


def marker_label(id_type: int, index: int, name: str,
                 index_map: Mapping) -> Optional[str]:
    """
    Return the label of one ``mocap4r2_msgs/Marker`` by the module's rule.

    Parameters
    ----------
    id_type : int
        ``USE_NAME``, ``USE_INDEX`` or ``USE_BOTH`` (any other value counts as
        ``USE_NAME``).
    index : int
        ``marker_index``.
    name : str
        ``marker_name``.
    index_map : mapping
        ``{marker_index: label}`` (:func:`parse_index_map`).

    Returns
    -------
    str or None
        The label, or None when the marker has no name to use and its index is not in
        ``index_map`` (an unknown index).

    """
    if id_type != USE_INDEX:
        name = name.strip()
        if name:
            return name
    return index_map.get(index)
