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
Processing results and simulator ground truth as CSV files.

Result CSV (``write_result_csv``), one row per frame:

- ``time`` (s);
- the 26 ``JOINTS`` names: skeletal joint angles q (rad);
- ``cor_<cor>_x``, ``cor_<cor>_y``, ``cor_<cor>_z`` for the 15 ``CORS``: CoRs (m) in the frame
  the markers came in;
- ``err_<Label>`` for every label of ``pipeline.RECONSTRUCTED``: ``||X - X-hat||`` (m).

An empty cell is NaN: a digit invalid in that frame, because its markers were missing or did
not fit the hand (``HandResult.implausible``; its marker errors are blank too, the tool's
summary reports them).

Truth CSV (``write_truth_csv``, written by ``hand_kinematics_tool simulate --truth``): ``time``,
the 26 true joint angles (rad), the 15 true CoRs ``cor_<cor>_x/_y/_z`` (m, world) and the five
true fingertips ``tip_<digit>_x/_y/_z`` (m, world).
"""

from hand_kinematics.io.markers_csv import (
    atomic_write_text, AXES, format_table, read_table, select_columns)
from hand_kinematics.model.names import CORS, DIGITS, JOINTS, landmark_index
from hand_kinematics.pipeline import DIGIT_INDEX, RECONSTRUCTED
import numpy as np

COR_COLUMNS = tuple(f'cor_{c}_{a}' for c in CORS for a in AXES)
ERROR_COLUMNS = tuple(f'err_{label}' for label in RECONSTRUCTED)
TIP_COLUMNS = tuple(f'tip_{d}_{a}' for d in DIGITS for a in AXES)

#: Result CSV columns, in order.
RESULT_COLUMNS = ('time',) + JOINTS + COR_COLUMNS + ERROR_COLUMNS
#: Truth CSV columns, in order.
TRUTH_COLUMNS = ('time',) + JOINTS + COR_COLUMNS + TIP_COLUMNS


def _time(time, n):
    time = np.asarray(time, dtype=float).reshape(-1)
    if len(time) != n:
        raise ValueError(f'time: expected {n} samples, got {len(time)}')
    return time


def write_result_csv(path, time, result):
    """
    Write a processing result atomically.

    Parameters
    ----------
    path : str or os.PathLike
        Target CSV file.
    time : ndarray, shape (N,)
        Sample times (s).
    result : HandResult
        From ``HandPipeline.process`` (N frames): ``q`` (N, 26) rad, ``cors`` (N, 15, 3) m,
        ``errors`` (N, 25) m (written for the valid digits only, ``digit_valid`` (N, 5)).

    """
    n = result.q.shape[0]
    time = _time(time, n)
    errors = np.array(result.errors, dtype=float)
    for c, digit in enumerate(DIGITS):  # implausible digits keep errors as evidence: blank
        errors[np.ix_(~result.digit_valid[:, c], list(DIGIT_INDEX[digit].needed))] = np.nan
    err = errors[:, [landmark_index(label) for label in RECONSTRUCTED]]
    data = np.column_stack([time, result.q, result.cors.reshape(n, -1), err])
    atomic_write_text(path, format_table(RESULT_COLUMNS, data))


def read_result_csv(path):
    """
    Read a result CSV.

    Parameters
    ----------
    path : str or os.PathLike
        A file written by ``write_result_csv`` (column order may differ).

    Returns
    -------
    dict
        Every column by name, each an ndarray of shape (N,), plus the grouped arrays
        ``'q'`` (N, 26) rad in ``JOINTS`` order, ``'cors'`` (N, 15, 3) m in ``CORS`` order and
        ``'errors'`` (N, 20) m in ``RECONSTRUCTED`` order. NaN where a cell was empty.

    Raises
    ------
    ValueError
        If a column is missing (named) or a cell is not a number.

    """
    columns, data = read_table(path, 'result CSV')
    table = select_columns(path, columns, data, RESULT_COLUMNS, 'the result CSV')
    n = table.shape[0]
    out = {name: table[:, i].copy() for i, name in enumerate(RESULT_COLUMNS)}
    j0 = 1
    j1 = j0 + len(JOINTS)
    c1 = j1 + len(COR_COLUMNS)
    out['q'] = table[:, j0:j1].copy()
    out['cors'] = table[:, j1:c1].reshape(n, len(CORS), 3).copy()
    out['errors'] = table[:, c1:].copy()
    return out


def write_truth_csv(path, trial):
    """
    Write the ground truth of a ``SimulatedTrial`` atomically.

    Parameters
    ----------
    path : str or os.PathLike
        Target CSV file.
    trial : SimulatedTrial
        Needs ``time`` (N,) s, ``q`` (N, 26) rad, ``cors`` (N, 15, 3) m, ``tips`` (N, 5, 3) m.

    """
    n = len(trial.time)
    data = np.column_stack([trial.time, trial.q, trial.cors.reshape(n, -1),
                            trial.tips.reshape(n, -1)])
    atomic_write_text(path, format_table(TRUTH_COLUMNS, data))


def read_truth_csv(path):
    """
    Read a truth CSV.

    Returns
    -------
    dict
        ``'time'`` (N,) s, ``'q'`` (N, 26) rad, ``'cors'`` (N, 15, 3) m, ``'tips'`` (N, 5, 3) m.

    Raises
    ------
    ValueError
        If a column is missing (named) or a cell is not a number.

    """
    columns, data = read_table(path, 'truth CSV')
    table = select_columns(path, columns, data, TRUTH_COLUMNS, 'the truth CSV')
    n = table.shape[0]
    j1 = 1 + len(JOINTS)
    c1 = j1 + len(COR_COLUMNS)
    return {'time': table[:, 0].copy(), 'q': table[:, 1:j1].copy(),
            'cors': table[:, j1:c1].reshape(n, len(CORS), 3).copy(),
            'tips': table[:, c1:].reshape(n, len(DIGITS), 3).copy()}


__all__ = ['COR_COLUMNS', 'ERROR_COLUMNS', 'RESULT_COLUMNS', 'TIP_COLUMNS', 'TRUTH_COLUMNS',
           'read_result_csv', 'read_truth_csv', 'write_result_csv', 'write_truth_csv']
