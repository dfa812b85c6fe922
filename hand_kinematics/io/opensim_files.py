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
OpenSim's motion files: markers (``.trc``), joint angles (``.mot``), an IK setup (``.xml``).

Written with the standard library; see docs/opensim.md.

- ``write_trc(path, MarkerTrajectories, units)``: the tab-separated TRC format OpenSim's
  ``TRCFileAdapter`` reads (``PathFileType 4``), units ``mm`` or ``m`` in the header, the frame
  rate, one ``Frame#``/``Time`` row per sample. A missing marker (NaN) is three empty fields,
  the TRC convention OpenSim reads as NaN (its IK then leaves that marker out of the frame).
- ``write_mot(path, JointMotion)``: the ``.mot`` (Storage, version 1) format of OpenSim's IK
  results: ``nRows``, ``nColumns``, ``inDegrees``, ``endheader``, then a ``time`` column and one
  column per coordinate, named as the ``.osim`` coordinates
  (``opensim_model.coordinate_names``). Rotations in degrees (or radians), translations in m.
  OpenSim's ``Storage`` (the GUI's motion reader) cannot parse NaN: by default a frame with
  any unknown coordinate (a digit without a result) is left out (``missing='drop'``); with
  ``missing='nan'`` it is kept, written ``NaN`` (``TimeSeriesTable`` and Python read it).
- ``write_ik_setup(path, IKSetup)``: an ``InverseKinematicsTool`` setup file naming the
  model, the markers and the output, with one marker task per marker (the nominal BTx/BTy
  weighted 0).

All files are written atomically (``io.atomic``): a failed write leaves any previous file as
it was. Units in: m, rad, s.
"""

from dataclasses import dataclass, field
import math
import os
from typing import Dict, Optional, Sequence, Tuple
import xml.etree.ElementTree as ET

from hand_kinematics.io.atomic import atomic_write_text
from hand_kinematics.io.opensim_model import (
    base_coordinates, coordinate_names, NOMINAL_MARKERS)
from hand_kinematics.model.names import JOINTS, LANDMARKS
import numpy as np

#: Units a ``.trc`` may be written in, with their scale from metres.
TRC_UNITS = {'mm': 1000.0, 'm': 1.0}
#: What ``write_mot`` does with a frame that has an unknown (NaN) coordinate.
MISSING = ('drop', 'nan')
#: Default accuracy of the IK setup: converged (``IKSetup``).
IK_ACCURACY = 1e-8
#: Significant digits of the numbers written.
DIGITS = 10


def _num(x):
    v = float(x)
    return format(0.0 if v == 0.0 else v, f'.{DIGITS}g')


def _time_axis(time, name):
    time = np.asarray(time, dtype=float)
    if time.ndim != 1 or len(time) == 0:
        raise ValueError(f'{name}: time must be a non-empty 1-D array, got shape {time.shape}')
    if not np.isfinite(time).all() or (np.diff(time) <= 0).any():
        raise ValueError(f'{name}: time must be finite and strictly increasing')
    return time


@dataclass(frozen=True)
class MarkerTrajectories:
    """
    Marker positions over time, for ``write_trc``.

    Attributes
    ----------
    time : ndarray, shape (N,)
        Sample times (s), strictly increasing.
    positions : ndarray, shape (N, M, 3)
        Marker positions (m); NaN where a marker is missing.
    labels : tuple of str
        The M marker names (default the 25 ``LANDMARKS``, as the ``.osim`` names them).
    rate : float, optional
        Frame rate (Hz); default ``(N - 1) / (time[-1] - time[0])`` (required for a single
        frame).

    """

    time: np.ndarray
    positions: np.ndarray
    labels: Tuple[str, ...] = LANDMARKS
    rate: Optional[float] = None

    def checked(self):
        """Return ``(time, positions, labels, rate)`` validated (``ValueError`` naming it)."""
        time = _time_axis(self.time, 'markers')
        pos = np.asarray(self.positions, dtype=float)
        labels = tuple(self.labels)
        if pos.shape != (len(time), len(labels), 3):
            raise ValueError(f'markers: positions must have shape (N, M, 3) = '
                             f'({len(time)}, {len(labels)}, 3), got {pos.shape}')
        if len(set(labels)) != len(labels) or not all(
                isinstance(s, str) and s and not any(c.isspace() for c in s) for s in labels):
            raise ValueError('markers: labels must be unique non-empty names without spaces')
        if np.isinf(pos).any():
            raise ValueError('markers: positions contain infinite values')
        rate = self.rate
        if rate is None:
            if len(time) < 2:
                raise ValueError('markers: a single frame needs an explicit rate')
            rate = (len(time) - 1) / (time[-1] - time[0])
        rate = float(rate)
        if not math.isfinite(rate) or rate <= 0:
            raise ValueError(f'markers: rate must be a positive frequency (Hz), got {rate!r}')
        return time, pos, labels, rate


def trc_text(trajectories, units='mm', name='markers.trc'):
    """
    Return the ``.trc`` document of marker trajectories (see the module docstring).

    Parameters
    ----------
    trajectories : MarkerTrajectories
        The markers (m).
    units : {'mm', 'm'}
        Units of the numbers in the file (stated in its header).
    name : str
        File name stated in the first line.

    Returns
    -------
    str

    """
    if units not in TRC_UNITS:
        raise ValueError(f'units must be one of {tuple(TRC_UNITS)}, got {units!r}')
    time, pos, labels, rate = trajectories.checked()
    scale = TRC_UNITS[units]
    n, m = len(time), len(labels)
    lines = [f'PathFileType\t4\t(X/Y/Z)\t{name}',
             'DataRate\tCameraRate\tNumFrames\tNumMarkers\tUnits\tOrigDataRate\t'
             'OrigDataStartFrame\tOrigNumFrames',
             f'{_num(rate)}\t{_num(rate)}\t{n}\t{m}\t{units}\t{_num(rate)}\t1\t{n}',
             'Frame#\tTime\t' + '\t'.join(f'{label}\t\t' for label in labels),
             '\t\t' + '\t'.join(f'X{k}\tY{k}\tZ{k}' for k in range(1, m + 1)),
             '']
    for i in range(n):
        fields = [str(i + 1), _num(time[i])]
        for k in range(m):
            p = pos[i, k]
            if np.isnan(p).any():
                fields += ['', '', '']
            else:
                fields += [_num(v * scale) for v in p]
        lines.append('\t'.join(fields))
    return '\n'.join(lines) + '\n'


def write_trc(path, trajectories, units='mm'):
    """
    Write marker trajectories as an OpenSim ``.trc`` file, atomically.

    Parameters
    ----------
    path : str or os.PathLike
        Target file (``*.trc``).
    trajectories : MarkerTrajectories
        Times (s), positions (m, NaN = missing), labels, rate.
    units : {'mm', 'm'}
        Units written (stated in the header; OpenSim converts to the model's metres).

    Raises
    ------
    ValueError
        If the trajectories or units are invalid (nothing is written).
    FileNotFoundError
        If the folder of ``path`` does not exist.

    """
    atomic_write_text(path, trc_text(trajectories, units, os.path.basename(os.fspath(path))))


@dataclass(frozen=True)
class JointMotion:
    """
    Joint angles over time, for ``write_mot``.

    Attributes
    ----------
    time : ndarray, shape (N,)
        Sample times (s), strictly increasing.
    q : ndarray, shape (N, 26)
        Joint angles (rad), ``JOINTS`` order (``HandResult.q``); NaN where unknown.
    bh2w : ndarray, shape (N, 4, 4), optional
        {BH} in {W} (``HandResult.bh2w``): adds the free base's six coordinates, so that the
        motion places the hand in the lab as the ``.trc`` does. Without it, the file has the
        26 joint coordinates only.
    side : {'right', 'left'}
        Hand side (the default name prefix).
    prefix : str, optional
        Coordinate name prefix; default the URDF's (``'rh_'``, ``'lh_'``), as the ``.osim``.

    """

    time: np.ndarray
    q: np.ndarray
    bh2w: Optional[np.ndarray] = None
    side: str = 'right'
    prefix: Optional[str] = None

    def columns(self):
        """Return ``(time (N,), names, values (N, C))`` in radians and metres."""
        time = _time_axis(self.time, 'motion')
        q = np.asarray(self.q, dtype=float)
        if q.shape != (len(time), len(JOINTS)):
            raise ValueError(f'motion: q must have shape ({len(time)}, {len(JOINTS)}), '
                             f'got {q.shape}')
        if self.side not in ('right', 'left'):
            raise ValueError(f"motion: side must be 'right' or 'left', got {self.side!r}")
        base = 'free' if self.bh2w is not None else 'fixed'
        names = coordinate_names(self.side, self.prefix, base)
        values = q
        if self.bh2w is not None:
            bh2w = np.asarray(self.bh2w, dtype=float)
            if bh2w.shape != (len(time), 4, 4):
                raise ValueError(f'motion: bh2w must have shape ({len(time)}, 4, 4), got '
                                 f'{bh2w.shape}')
            values = np.hstack([q, base_coordinates(bh2w)])
        if np.isinf(values).any():
            raise ValueError('motion: values contain infinite numbers')
        return time, names, values


def mot_text(motion, in_degrees=True, name='hand_kinematics', missing='drop'):
    """
    Return the ``.mot`` document of a motion (see the module docstring).

    Parameters
    ----------
    motion : JointMotion
        Joint angles (rad) and optionally the base poses.
    in_degrees : bool
        Rotations in degrees (``inDegrees=yes``, OpenSim's usual) or radians.
    name : str
        The file's first line (its name).
    missing : {'drop', 'nan'}
        A frame with an unknown (NaN) coordinate is left out, or written with ``NaN``.

    Returns
    -------
    text : str
        The document.
    dropped : int
        Frames left out.

    """
    if missing not in MISSING:
        raise ValueError(f'missing must be one of {MISSING}, got {missing!r}')
    time, names, values = motion.columns()
    values = np.array(values)
    if in_degrees:   # every column but the base translations (the last three, if any)
        rotational = len(names) - (3 if len(names) > len(JOINTS) else 0)
        values[:, :rotational] = np.degrees(values[:, :rotational])
    keep = np.ones(len(time), dtype=bool)
    if missing == 'drop':
        keep = ~np.isnan(values).any(axis=1)
    lines = [name, 'version=1', f'nRows={int(keep.sum())}', f'nColumns={len(names) + 1}',
             f'inDegrees={"yes" if in_degrees else "no"}', '',
             'Joint angles of the hand_kinematics model (hand_kinematics_tool); coordinates '
             'as in the .osim export.',
             'Units are S.I. units (second, meters, Newtons, ...); angles in degrees if '
             'inDegrees=yes, otherwise radians. NaN: no result in that frame.',
             '', 'endheader', 'time\t' + '\t'.join(names)]
    for i in np.flatnonzero(keep):
        lines.append('\t'.join([_num(time[i])] + [
            'NaN' if np.isnan(v) else _num(v) for v in values[i]]))
    return '\n'.join(lines) + '\n', int(len(time) - keep.sum())


def write_mot(path, motion, in_degrees=True, missing='drop'):
    """
    Write joint angles as an OpenSim ``.mot`` file, atomically.

    Parameters
    ----------
    path : str or os.PathLike
        Target file (``*.mot`` or ``*.sto``).
    motion : JointMotion
        Times (s), q (rad, ``JOINTS`` order), optional base poses, side/prefix.
    in_degrees : bool
        Rotations in degrees (default, ``inDegrees=yes``) or radians.
    missing : {'drop', 'nan'}
        A frame with an unknown (NaN) coordinate is left out (default: the OpenSim GUI
        cannot read NaN), or written with ``NaN``.

    Returns
    -------
    int
        Frames left out (``missing='drop'``).

    Raises
    ------
    ValueError
        If the motion is invalid (nothing is written).
    FileNotFoundError
        If the folder of ``path`` does not exist.

    """
    stem = os.path.splitext(os.path.basename(os.fspath(path)))[0]
    text, dropped = mot_text(motion, in_degrees, stem or 'hand_kinematics', missing)
    atomic_write_text(path, text)
    return dropped


@dataclass(frozen=True)
class IKSetup:
    """
    An OpenSim ``InverseKinematicsTool`` setup.

    Attributes
    ----------
    model_file : str
        The ``.osim`` model (a path as OpenSim should open it: relative paths are relative to
        the setup file's folder).
    marker_file : str
        The ``.trc`` markers.
    output_motion_file : str
        The ``.mot`` OpenSim writes.
    time_range : tuple of float
        First and last time (s) to solve.
    markers : tuple of str
        Markers with a task (default the 25 ``LANDMARKS``).
    weights : dict
        ``{marker: weight}`` overriding the default 1 (default: the nominal BTx/BTy 0).
    accuracy : float
        The solver's accuracy (default ``IK_ACCURACY``, 1e-8: converged; OpenSim's own
        default 1e-5 stops about 1 deg RMS short of the least-squares solution on this model,
        docs/opensim.md).
    name : str
        The tool's name.

    """

    model_file: str
    marker_file: str
    output_motion_file: str
    time_range: Tuple[float, float]
    markers: Sequence[str] = LANDMARKS
    weights: Dict[str, float] = field(default_factory=lambda: dict.fromkeys(NOMINAL_MARKERS, 0.0))
    accuracy: float = IK_ACCURACY
    name: str = 'hand_kinematics_ik'


def ik_setup_text(setup):
    """Return the XML of an ``IKSetup`` (OpenSim 4 ``InverseKinematicsTool``)."""
    t0, t1 = (float(v) for v in setup.time_range)
    if not (math.isfinite(t0) and math.isfinite(t1) and t0 <= t1):
        raise ValueError(f'time_range must be finite with start <= end, got {setup.time_range}')
    if not (math.isfinite(setup.accuracy) and setup.accuracy > 0):
        raise ValueError(f'accuracy must be positive, got {setup.accuracy!r}')
    unknown = set(setup.weights) - set(setup.markers)
    if unknown:
        raise ValueError(f'weights name markers without a task: {sorted(unknown)}')
    root = ET.Element('OpenSimDocument', Version='40000')
    tool = ET.SubElement(root, 'InverseKinematicsTool', name=setup.name)
    for tag, text in (('model_file', setup.model_file), ('constraint_weight', 'Inf'),
                      ('accuracy', _num(setup.accuracy))):
        ET.SubElement(tool, tag).text = text
    tasks = ET.SubElement(ET.SubElement(tool, 'IKTaskSet', name='ik_tasks'), 'objects')
    for marker in setup.markers:
        weight = float(setup.weights.get(marker, 1.0))
        if not (math.isfinite(weight) and weight >= 0):
            raise ValueError(f'weight of {marker} must be >= 0, got {weight!r}')
        task = ET.SubElement(tasks, 'IKMarkerTask', name=marker)
        ET.SubElement(task, 'apply').text = 'true' if weight > 0 else 'false'
        ET.SubElement(task, 'weight').text = _num(weight)
    for tag, text in (('marker_file', setup.marker_file), ('coordinate_file', 'Unassigned'),
                      ('time_range', f'{_num(t0)} {_num(t1)}'),
                      ('report_errors', 'true'),
                      ('output_motion_file', setup.output_motion_file),
                      ('report_marker_locations', 'false')):
        ET.SubElement(tool, tag).text = text
    ET.indent(root, space='\t')
    return '<?xml version="1.0" encoding="UTF-8" ?>\n' + ET.tostring(root, encoding='unicode') \
        + '\n'


def write_ik_setup(path, setup):
    """
    Write an ``InverseKinematicsTool`` setup file, atomically.

    Parameters
    ----------
    path : str or os.PathLike
        Target file (``*.xml``); run it with ``opensim-cmd run-tool <path>`` or the GUI.
    setup : IKSetup
        The files, time range and marker weights.

    Raises
    ------
    ValueError
        If the setup is invalid (nothing is written).

    """
    atomic_write_text(path, ik_setup_text(setup))


__all__ = ['IK_ACCURACY', 'IKSetup', 'JointMotion', 'MarkerTrajectories', 'MISSING',
           'TRC_UNITS', 'ik_setup_text', 'mot_text', 'trc_text', 'write_ik_setup', 'write_mot',
           'write_trc']
