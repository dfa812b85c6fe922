# Copyright 2026 hand_kinematics contributors  # noqa: A005 (the package name is fixed)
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
File input and output: marker trials (CSV, C3D, rosbag2), label maps, results and ground truth.

All arrays are SI (m, s, rad) and use the canonical orders of ``hand_kinematics.model``.
"""

import os
from typing import Dict, Mapping, NamedTuple, Optional, Tuple, Union

from hand_kinematics.model.names import LANDMARKS
import numpy as np
import yaml

#: A file name: ``str`` or ``os.PathLike``.
PathLike = Union[str, os.PathLike]

#: File name extensions of the marker trial formats, and their reader's name. A folder is
#: read as a rosbag2 (its ``metadata.yaml`` names the storage files).
MARKER_FORMATS = {'.csv': 'csv', '.c3d': 'c3d', '.db3': 'rosbag2', '.mcap': 'rosbag2'}


class LabelFile(NamedTuple):
    """
    A label-map file: the map and, if the file sets one, the subject prefix.

    Attributes
    ----------
    label_map : dict
        ``{their_label: canonical_label}``.
    label_prefix : str or None
        The file's ``label_prefix`` (a ROS 2 parameter file may set it); None if it sets
        none.
    index_map : dict or None
        ``{marker_index: label}``, the file's ``marker_index_map`` (a ROS 2 parameter file may
        set it; used for ``mocap4r2_msgs/Markers`` bags); None if it sets none.

    """

    label_map: Dict[str, str]
    label_prefix: Optional[str] = None
    index_map: Optional[Dict[int, str]] = None


def load_label_file(path: PathLike) -> LabelFile:
    """
    Load a label-map file: a YAML mapping, or the node's ROS 2 parameter file.

    Two forms are read (``config/label_maps/*.yaml`` are of the second, so that one file
    serves ``hand_kinematics_node --ros-args --params-file`` and the tool's ``--label-map``):

    * ``{their_label: canonical_label}``;
    * ``{<node name>: {ros__parameters: {label_map: ['their=canonical', ...],
      label_prefix: 'RHand:', marker_index_map: ['index=label', ...]}}}`` (any node name,
      e.g. ``/**``; one node; ``marker_index_map`` optional).

    Parameters
    ----------
    path : str or os.PathLike
        The YAML file.

    Returns
    -------
    LabelFile

    Raises
    ------
    FileNotFoundError
        If the file does not exist.
    ValueError
        If it is neither form, or a label is not canonical (the bad entries are named).

    """
    from hand_kinematics.labels import parse_label_map
    with open(path, encoding='utf-8') as stream:
        try:
            data = yaml.safe_load(stream)
        except yaml.YAMLError as exc:
            raise ValueError(f'{path}: not valid YAML ({exc})') from None
    if not isinstance(data, dict):
        raise ValueError(f'{path}: expected a mapping {{their_label: canonical_label}} or a '
                         'ROS 2 parameter file')
    nodes = [v for v in data.values() if isinstance(v, dict) and 'ros__parameters' in v]
    if nodes:
        if len(nodes) != 1:
            raise ValueError(f'{path}: a parameter file of {len(nodes)} nodes; expected one')
        params = nodes[0]['ros__parameters'] or {}
        entries = [e for e in (params.get('label_map') or []) if e]
        try:
            label_map = parse_label_map(entries)
        except ValueError as exc:
            raise ValueError(f'{path}: {exc}') from None
        prefix = params.get('label_prefix')
        index_map = None
        if params.get('marker_index_map') is not None:
            from hand_kinematics.mocap_labels import parse_index_map
            try:
                index_map = parse_index_map(params['marker_index_map'])
            except ValueError as exc:
                raise ValueError(f'{path}: {exc}') from None
        return LabelFile(label_map, None if prefix is None else str(prefix), index_map)
    bad = {k: v for k, v in data.items() if str(v) not in LANDMARKS}
    if bad:
        raise ValueError(f'{path}: not canonical label(s) {bad}; expected one of '
                         f'{list(LANDMARKS)}')
    return LabelFile({str(k): str(v) for k, v in data.items()})


def load_label_map(path: PathLike) -> Dict[str, str]:
    """Return the ``{their_label: canonical_label}`` of a file (:func:`load_label_file`)."""
    return load_label_file(path).label_map


def read_markers(path: PathLike, label_map: Optional[Mapping] = None,
                 topic: Optional[str] = None, label_prefix: str = '',
                 index_map: Optional[Mapping] = None) -> Tuple[np.ndarray, np.ndarray]:
    """
    Read a marker trial: CSV or C3D by file name extension, or a rosbag2.

    Parameters
    ----------
    path : str or os.PathLike
        ``*.csv`` (see ``markers_csv``), ``*.c3d`` (see ``c3d``), or a rosbag2 folder or
        its ``*.db3`` / ``*.mcap`` storage file of MarkerArray or mocap4r2 Markers messages
        (see ``rosbag``).
    label_map : dict, optional
        ``{their_label: canonical_label}``.
    topic : str, optional
        rosbag2 only: the MarkerArray topic; default the only one in the bag.
    label_prefix : str
        Subject prefix of the labels (e.g. ``'RHand:'``); empty: a ``Subject:`` prefix is
        stripped from any label that has one. Labels resolve by ``hand_kinematics.labels``,
        the live node's rule, in every format.
    index_map : dict, optional
        rosbag2 of ``mocap4r2_msgs/Markers`` only: ``{marker_index: label}`` (the node's
        ``marker_index_map``).

    Returns
    -------
    time : ndarray, shape (N,)
        Sample times (s).
    markers : ndarray, shape (N, 25, 3)
        Marker positions (m), ``LANDMARKS`` order; NaN where missing, and in every frame
        for a canonical label the file does not have (one warning line per digit).

    Raises
    ------
    ValueError
        For an unknown extension, a file that does not parse, or a file without the palm
        cluster BH0, BHx, BHy.
    FileNotFoundError
        If the file does not exist.

    """
    if os.path.isdir(path):
        from hand_kinematics.io.rosbag import read_rosbag
        return read_rosbag(path, topic=topic, label_map=label_map, label_prefix=label_prefix,
                           index_map=index_map)
    ext = os.path.splitext(os.fspath(path))[1].lower()
    if not ext and not os.path.exists(path):
        raise FileNotFoundError(f'no such file or rosbag2 folder: {path}')
    if ext not in MARKER_FORMATS:
        raise ValueError(f'{path}: unknown marker file type {ext!r}; expected one of '
                         f'{sorted(MARKER_FORMATS)} or a rosbag2 folder')
    if not os.path.exists(path):
        raise FileNotFoundError(f'no such file: {path}')
    if MARKER_FORMATS[ext] == 'rosbag2':
        from hand_kinematics.io.rosbag import read_rosbag
        return read_rosbag(path, topic=topic, label_map=label_map, label_prefix=label_prefix,
                           index_map=index_map)
    if ext == '.c3d':
        from hand_kinematics.io.c3d import read_c3d
        return read_c3d(path, label_map, label_prefix)
    from hand_kinematics.io.markers_csv import read_marker_csv
    return read_marker_csv(path, label_map, label_prefix)


__all__ = ['LabelFile', 'load_label_file', 'load_label_map', 'MARKER_FORMATS', 'read_markers']
