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
Marker trials from C3D files (through ezc3d), matched to the canonical labels.

Point labels resolve to the canonical labels by the package's one rule
(``hand_kinematics.labels``: the label map on the whole label, the canonical label itself,
then the same after stripping the ``label_prefix`` or, with none, a ``Subject:`` prefix). A
canonical label that no point resolves to (or that several do) is NaN, with one warning line
per digit; only a missing palm cluster (BH0, BHx, BHy) is an error.

Units come from ``POINT:UNITS`` (``mm``, ``cm`` or ``m``); the result is always metres. A
sample whose ezc3d residual is negative, or whose three coordinates are exactly zero (the
C3D convention of older writers for an invalid point), is missing (NaN). Time is
``(first_frame + k) / POINT:RATE`` seconds.

``ezc3d`` is imported only when a C3D file is read or written.
"""

import logging
import os
from typing import Mapping, Optional, Tuple, Union

from hand_kinematics.io.atomic import atomic_target
from hand_kinematics.labels import match_labels
from hand_kinematics.model.names import LANDMARKS
import numpy as np

_LOG = logging.getLogger(__name__)

#: A file name: ``str`` or ``os.PathLike``.
PathLike = Union[str, os.PathLike]

#: POINT:UNITS values understood, and their factor to metres.
UNIT_FACTORS = {'mm': 0.001, 'cm': 0.01, 'm': 1.0}


def _ezc3d():
    try:
        import ezc3d
    except ImportError:  # pragma: no cover - ezc3d is a declared dependency of the tool
        raise ValueError('reading C3D files needs the ezc3d package '
                         '(pip install ezc3d)') from None
    return ezc3d


def _param(point, name, default=None):
    entry = point.get(name)
    if entry is None:
        return default
    return entry.get('value', default)


def _file_labels(point):
    """Return POINT:LABELS (and LABELS2, LABELS3, ... for files with > 255 points)."""
    labels = list(_param(point, 'LABELS', []) or [])
    k = 2
    while f'LABELS{k}' in point:
        labels += list(_param(point, f'LABELS{k}', []) or [])
        k += 1
    return [str(label).strip() for label in labels]


def read_c3d(path: PathLike, label_map: Optional[Mapping] = None,
             label_prefix: str = '') -> Tuple[np.ndarray, np.ndarray]:
    """
    Read the 25 canonical markers from a C3D file.

    Parameters
    ----------
    path : str or os.PathLike
        The C3D file.
    label_map : dict, optional
        ``{their_label: canonical_label}`` (``hand_kinematics.labels`` for the rule).
    label_prefix : str
        Subject prefix of the point labels (e.g. ``'RHand:'``); empty: a ``Subject:``
        prefix is stripped from any label that has one.

    Returns
    -------
    time : ndarray, shape (N,)
        Sample times (s).
    markers : ndarray, shape (N, 25, 3)
        Marker positions (m), ``LANDMARKS`` order; NaN where a marker is missing, and for
        every frame of a canonical label the file has no (unique) point for (logged).

    Raises
    ------
    FileNotFoundError
        If the file does not exist.
    ValueError
        If the file cannot be read as C3D, its units are unknown, or it has no point for a
        label of the palm cluster BH0, BHx, BHy.

    """
    path = os.fspath(path)
    if not os.path.isfile(path):
        raise FileNotFoundError(f'no such C3D file: {path}')
    ezc3d = _ezc3d()
    try:
        c3d = ezc3d.c3d(path)
    except Exception as exc:  # noqa: BLE001 - ezc3d raises plain RuntimeError/IOError
        raise ValueError(f'{path}: cannot read as C3D ({exc})') from None
    point = c3d['parameters']['POINT']
    match = match_labels(_file_labels(point), label_map, label_prefix)
    for line in match.check(path):
        _LOG.warning('%s', line)
    slots = [k for k, i in enumerate(match.index) if i >= 0]
    index = [match.index[k] for k in slots]
    units = _param(point, 'UNITS', ['mm']) or ['mm']
    unit = str(units[0]).strip().lower() if len(units) else 'mm'
    if unit not in UNIT_FACTORS:
        raise ValueError(f'{path}: POINT:UNITS is {unit!r}; expected one of '
                         f'{sorted(UNIT_FACTORS)}')
    points = np.asarray(c3d['data']['points'], dtype=float)  # (4, n_points, n_frames)
    found = points[:3][:, index].transpose(2, 1, 0) * UNIT_FACTORS[unit]  # (N, K, 3)
    meta = c3d['data'].get('meta_points') or {}
    residuals = meta.get('residuals')
    invalid = np.all(found == 0.0, axis=-1)
    if residuals is not None and np.size(residuals):
        res = np.asarray(residuals, dtype=float)[0][index].T  # (N, K)
        invalid |= res < 0
    xyz = np.full((found.shape[0], len(LANDMARKS), 3), np.nan)
    xyz[:, slots] = np.where(invalid[..., None], np.nan, found)
    rate = float(np.ravel(_param(point, 'RATE', [0.0]) or [0.0])[0])
    if not np.isfinite(rate) or rate <= 0:
        rate = float(c3d['header']['points'].get('frame_rate', 0.0))
    if not np.isfinite(rate) or rate <= 0:
        raise ValueError(f'{path}: POINT:RATE is missing or not positive')
    first = int(c3d['header']['points'].get('first_frame', 0))
    time = (first + np.arange(xyz.shape[0])) / rate
    return time, np.ascontiguousarray(xyz)


def write_c3d(path, time, markers, units='mm', labels=None, residuals=None):
    """
    Write markers to a C3D file with ezc3d (used by tests and for exporting trials).

    Parameters
    ----------
    path : str or os.PathLike
        Target file (written to a temporary name in the same folder, then renamed).
    time : ndarray, shape (N,)
        Sample times (s), uniformly spaced; the rate is ``1 / median(diff(time))``.
    markers : ndarray, shape (N, K, 3)
        Marker positions (m); NaN is written as a missing point (residual -1).
    units : {'mm', 'cm', 'm'}
        POINT:UNITS of the file; coordinates are scaled from metres accordingly.
    labels : sequence of str, length K, optional
        Point labels; default ``LANDMARKS`` (then K must be 25).
    residuals : ndarray, shape (N, K), optional
        Residuals to store; negative marks a point invalid. Default 0 (-1 where NaN).

    """
    if units not in UNIT_FACTORS:
        raise ValueError(f'units must be one of {sorted(UNIT_FACTORS)}, got {units!r}')
    time = np.asarray(time, dtype=float).reshape(-1)
    markers = np.asarray(markers, dtype=float)
    labels = list(LANDMARKS if labels is None else labels)
    if markers.shape != (len(time), len(labels), 3):
        raise ValueError(f'markers: expected shape ({len(time)}, {len(labels)}, 3), '
                         f'got {markers.shape}')
    rate = 1.0 / float(np.median(np.diff(time))) if len(time) > 1 else 100.0
    ezc3d = _ezc3d()
    c3d = ezc3d.c3d()
    point = c3d['parameters']['POINT']
    point['RATE']['value'] = [rate]
    point['LABELS']['value'] = tuple(labels)
    point['UNITS']['value'] = [units]
    data = np.ones((4, len(labels), len(time)))
    data[:3] = markers.transpose(2, 1, 0) / UNIT_FACTORS[units]
    missing = ~np.isfinite(markers).all(axis=-1)  # (N, K)
    res = np.zeros((len(time), len(labels))) if residuals is None else np.array(
        residuals, dtype=float).reshape(len(time), len(labels))
    res[missing] = -1.0
    data[:3][:, missing.T] = 0.0
    c3d['data']['points'] = data
    c3d['data']['meta_points'] = {
        'residuals': res.T[None].copy(),
        'camera_masks': np.zeros((7, len(labels), len(time)), dtype=bool)}
    with atomic_target(path, suffix='.c3d') as tmp:
        c3d.write(tmp)


__all__ = ['UNIT_FACTORS', 'read_c3d', 'write_c3d']
