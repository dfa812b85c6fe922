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

Label matching, for each canonical label of ``LANDMARKS``, first hit wins:

1. a file label equal to it;
2. a file label equal to it after stripping a ``Subject:`` prefix (text up to the last ':');
3. a file label (as is, or stripped) that the optional ``label_map`` ``{their: canonical}``
   maps to it.

Units come from ``POINT:UNITS`` (``mm``, ``cm`` or ``m``); the result is always metres. A
sample whose ezc3d residual is negative, or whose three coordinates are exactly zero (the
C3D convention of older writers for an invalid point), is missing (NaN). Time is
``(first_frame + k) / POINT:RATE`` seconds.

``ezc3d`` is imported only when a C3D file is read or written.
"""

import os

from hand_kinematics.model.names import LANDMARKS
import numpy as np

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


def _strip_prefix(label):
    return label.rsplit(':', 1)[-1].strip()


def match_labels(file_labels, label_map=None, what='C3D labels'):
    """
    Return, for each canonical label, the index of its file label.

    Parameters
    ----------
    file_labels : sequence of str
        Labels in the file, in its point order.
    label_map : dict, optional
        ``{their_label: canonical_label}``.
    what : str
        What the labels are, for the error message (the rosbag2 reader shares this).

    Returns
    -------
    index : list of int, length 25
        Position in ``file_labels`` of each label of ``LANDMARKS``.

    Raises
    ------
    ValueError
        If ``label_map`` maps to a non-canonical label, or a canonical label has no match
        (the message lists the missing ones and the labels the file has).

    """
    label_map = dict(label_map or {})
    bad = sorted(str(v) for v in label_map.values() if v not in LANDMARKS)
    if bad:
        raise ValueError(f'label map: {bad} are not canonical labels; expected {list(LANDMARKS)}')
    stripped = [_strip_prefix(label) for label in file_labels]
    index = []
    missing = []
    for canonical in LANDMARKS:
        found = None
        for i, label in enumerate(file_labels):
            if label == canonical:
                found = i
                break
        if found is None:
            for i, label in enumerate(stripped):
                if label == canonical:
                    found = i
                    break
        if found is None:
            for i, (label, short) in enumerate(zip(file_labels, stripped)):
                if label_map.get(label) == canonical or label_map.get(short) == canonical:
                    found = i
                    break
        if found is None:
            missing.append(canonical)
        index.append(found)
    if missing:
        raise ValueError(f'{what}: no point for {missing}; the file has {list(file_labels)}'
                         ' (give a label map {their_label: canonical} for other names)')
    return index


def read_c3d(path, label_map=None):
    """
    Read the 25 canonical markers from a C3D file.

    Parameters
    ----------
    path : str or os.PathLike
        The C3D file.
    label_map : dict, optional
        ``{their_label: canonical_label}`` (see the module docstring for the matching order).

    Returns
    -------
    time : ndarray, shape (N,)
        Sample times (s).
    markers : ndarray, shape (N, 25, 3)
        Marker positions (m), ``LANDMARKS`` order; NaN where a marker is missing.

    Raises
    ------
    FileNotFoundError
        If the file does not exist.
    ValueError
        If the file cannot be read as C3D, its units are unknown, or labels are missing.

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
    labels = _file_labels(point)
    index = match_labels(labels, label_map)
    units = _param(point, 'UNITS', ['mm']) or ['mm']
    unit = str(units[0]).strip().lower() if len(units) else 'mm'
    if unit not in UNIT_FACTORS:
        raise ValueError(f'{path}: POINT:UNITS is {unit!r}; expected one of '
                         f'{sorted(UNIT_FACTORS)}')
    points = np.asarray(c3d['data']['points'], dtype=float)  # (4, n_points, n_frames)
    xyz = points[:3][:, index].transpose(2, 1, 0) * UNIT_FACTORS[unit]  # (N, 25, 3)
    meta = c3d['data'].get('meta_points') or {}
    residuals = meta.get('residuals')
    invalid = np.all(xyz == 0.0, axis=-1)
    if residuals is not None and np.size(residuals):
        res = np.asarray(residuals, dtype=float)[0][index].T  # (N, 25)
        invalid |= res < 0
    xyz = np.where(invalid[..., None], np.nan, xyz)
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
    path = os.fspath(path)
    folder = os.path.dirname(os.path.abspath(path))
    if not os.path.isdir(folder):
        raise FileNotFoundError(f'output folder does not exist: {folder}')
    tmp = os.path.join(folder, f'.{os.path.basename(path)}.{os.getpid()}.tmp.c3d')
    try:
        c3d.write(tmp)
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)


__all__ = ['UNIT_FACTORS', 'match_labels', 'read_c3d', 'write_c3d']
