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
Marker trials as CSV files, and the numeric-table helpers the other CSV formats share.

Format: a header row, then one row per frame. Column ``time`` (s), then
``<Label>_x, <Label>_y, <Label>_z`` for the 25 canonical labels in ``LANDMARKS`` order, in
metres (as written). A missing marker is an empty cell (or ``nan``). When reading, the
column order may differ from the canonical one, and the ``<Label>`` of each column triple
resolves to a canonical label by the package's one rule (``hand_kinematics.labels``: label
map, label prefix or ``Subject:`` prefix). Columns that resolve to no canonical label are
ignored with a warning; a canonical label without its three columns is NaN in every frame,
with one warning line per digit (only a missing palm cluster BH0, BHx, BHy is an error).

Reading uses ``numpy.loadtxt`` (C parser) on the file with empty cells replaced by ``nan``,
so 100k-frame trials load in about a second; only when that fails is the file re-read cell
by cell with the ``csv`` module, to name the offending row and column. Writing is atomic: the
text goes to a temporary file in the target folder, which is then renamed over the target.
"""

import csv
import io
import logging
import os
from typing import Mapping, Optional, Tuple, Union

from hand_kinematics.io.atomic import atomic_write_text
from hand_kinematics.labels import match_labels, parse_label_map, resolve_label
from hand_kinematics.model.names import LANDMARKS
import numpy as np

_LOG = logging.getLogger(__name__)

#: A file name: ``str`` or ``os.PathLike``.
PathLike = Union[str, os.PathLike]

AXES = ('x', 'y', 'z')

#: The marker CSV columns in their canonical order: ``time``, ``BH0_x`` ... ``Tip5_z``.
MARKER_COLUMNS = ('time',) + tuple(f'{label}_{a}' for label in LANDMARKS for a in AXES)

#: Number format of written cells: 10 significant digits (0.1 nm at 1 m).
CELL_FORMAT = '%.10g'


def format_table(columns, data):
    """
    Return CSV text: a header row and one row per line of ``data`` (NaN -> empty cell).

    Parameters
    ----------
    columns : sequence of str, length K
        Column names.
    data : ndarray, shape (N, K)
        Numbers; NaN is written as an empty cell.

    """
    data = np.asarray(data, dtype=float)
    if data.ndim != 2 or data.shape[1] != len(columns):
        raise ValueError(f'table: expected data of shape (N, {len(columns)}), got {data.shape}')
    row = ','.join([CELL_FORMAT] * len(columns))
    body = '\n'.join([row % tuple(values) for values in data.tolist()])
    # '%g' writes NaN (of either sign) as 'nan' and nothing else contains those letters.
    body = body.replace('nan', '')
    return ','.join(columns) + '\n' + body + ('\n' if body else '')


def _read_table_slow(path, columns):
    """Parse ``path`` cell by cell with the csv module; name the first bad cell."""
    rows = []
    with open(path, newline='', encoding='utf-8') as stream:
        reader = csv.reader(stream)
        next(reader, None)
        for line_no, row in enumerate(reader, start=2):
            if not row or (len(row) == 1 and not row[0].strip()):
                continue
            if row[0].lstrip().startswith('#'):
                continue
            if len(row) != len(columns):
                raise ValueError(f'{path}: row {line_no} has {len(row)} cells, the header has '
                                 f'{len(columns)}')
            values = []
            for name, cell in zip(columns, row):
                cell = cell.strip()
                if not cell:
                    values.append(np.nan)
                    continue
                try:
                    values.append(float(cell))
                except ValueError:
                    raise ValueError(f'{path}: non-numeric cell {cell!r} at row {line_no} '
                                     f'(line {line_no} of the file), column {name!r}') from None
            rows.append(values)
    return np.array(rows, dtype=float).reshape(len(rows), len(columns))


def _fill_empty_cells(body):
    """Return CSV text with every empty cell written as ``nan`` (fast string replaces)."""
    body = body.replace('\r', '')
    body = body.replace(',,', ',nan,').replace(',,', ',nan,')
    body = body.replace('\n,', '\nnan,').replace(',\n', ',nan\n')
    if body.startswith(','):
        body = 'nan' + body
    if body.endswith(','):
        body += 'nan'
    return body


def read_table(path, what='table'):
    """
    Read a numeric CSV table with a header row.

    Parameters
    ----------
    path : str or os.PathLike
        The CSV file.
    what : str
        What the table holds, for error messages.

    Returns
    -------
    columns : list of str, length K
        Header names (stripped).
    data : ndarray, shape (N, K)
        The cells as floats; empty cells and ``nan`` are NaN.

    Raises
    ------
    FileNotFoundError
        If the file does not exist.
    ValueError
        If the header is missing or repeats a name, or a cell is not a number (the message
        names its row and column), or a row has the wrong number of cells.

    """
    path = os.fspath(path)
    with open(path, encoding='utf-8', newline='') as stream:
        text = stream.read()
    header_end = text.find('\n')
    header = text if header_end < 0 else text[:header_end]
    body = '' if header_end < 0 else text[header_end + 1:]
    columns = [c.strip() for c in next(csv.reader([header.strip('\r')]), [])]
    if not columns or not any(columns):
        raise ValueError(f'{path}: empty file or no header row ({what})')
    dupes = sorted({c for c in columns if columns.count(c) > 1})
    if dupes:
        raise ValueError(f'{path}: repeated column(s) {dupes}')
    data = None
    if body.strip():
        try:
            data = np.loadtxt(io.StringIO(_fill_empty_cells(body)), delimiter=',',
                              dtype=float, ndmin=2, comments='#')
        except ValueError:
            data = None
        if data is None or data.shape[1] != len(columns):
            data = _read_table_slow(path, columns)
    else:
        data = np.zeros((0, len(columns)))
    return columns, data


def _group_axes(names):
    """Shorten ``['A_x', 'A_y', 'A_z', 'b']`` to ``['A_x/_y/_z', 'b']`` (order kept)."""
    present = set(names)
    out = []
    for name in names:
        base, sep, axis = name.rpartition('_')
        triple = [f'{base}_{a}' for a in AXES]
        if sep and axis in AXES and all(t in present for t in triple):
            if axis == AXES[0]:
                out.append(f'{base}_x/_y/_z')
            continue
        out.append(name)
    return out


def select_columns(path, columns, data, wanted, what):
    """
    Return the columns ``wanted`` of a table, shape (N, len(wanted)).

    Missing columns raise ``ValueError`` naming all of them; unknown extra columns are
    ignored with one warning.
    """
    lookup = {c: i for i, c in enumerate(columns)}
    missing = [c for c in wanted if c not in lookup]
    if missing:
        raise ValueError(f'{path}: {what} is missing column(s) {_group_axes(missing)}')
    wanted_set = set(wanted)
    extra = [c for c in columns if c not in wanted_set]
    if extra:
        _LOG.warning('%s: ignoring unknown column(s) %s', path, extra)
    return data[:, [lookup[c] for c in wanted]]


def _column_triples(columns):
    """Return ``{label: {axis: column index}}`` of the ``<label>_<axis>`` columns, in order."""
    triples = {}
    for i, name in enumerate(columns):
        base, sep, axis = name.rpartition('_')
        if sep and base and axis in AXES:
            triples.setdefault(base, {})[axis] = i
    return triples


def read_marker_csv(path: PathLike, label_map: Optional[Mapping] = None,
                    label_prefix: str = '') -> Tuple[np.ndarray, np.ndarray]:
    """
    Read a marker trial.

    Parameters
    ----------
    path : str or os.PathLike
        The CSV file (format in the module docstring).
    label_map : dict, optional
        ``{their_label: canonical_label}`` for files whose columns use other labels.
    label_prefix : str
        Subject prefix of the column labels (e.g. ``'RHand:'``); empty: a ``Subject:``
        prefix is stripped from any label that has one.

    Returns
    -------
    time : ndarray, shape (N,)
        Sample times (s).
    markers : ndarray, shape (N, 25, 3)
        Marker positions (m), ``LANDMARKS`` order; NaN where a marker is missing, and in
        every frame for a canonical label without columns (logged, by digit).

    Raises
    ------
    FileNotFoundError
        If the file does not exist.
    ValueError
        No ``time`` column, a marker with some of its three columns only (named), no columns
        for a label of the palm cluster (BH0, BHx, BHy), a non-numeric cell (row and column
        named), or a missing or non-finite time.

    """
    columns, data = read_table(path, 'marker CSV')
    if 'time' not in columns:
        raise ValueError(f"{path}: the marker CSV is missing column(s) ['time']")
    label_map = parse_label_map(label_map)
    triples = _column_triples(columns)
    complete = [base for base, axes in triples.items() if len(axes) == len(AXES)]
    match = match_labels(complete, label_map, label_prefix)
    partial = [f'{base}_{a}' for base, axes in triples.items() if len(axes) < len(AXES)
               and resolve_label(base, label_map, label_prefix) is not None
               for a in AXES if a not in axes]
    if partial:
        raise ValueError(f'{path}: the marker CSV is missing column(s) {_group_axes(partial)} '
                         '(a marker needs all three of its _x, _y and _z columns)')
    for line in match.check(os.fspath(path)):
        _LOG.warning('%s', line)
    used = {columns.index('time')}
    markers = np.full((data.shape[0], len(LANDMARKS), 3), np.nan)
    for k, i in enumerate(match.index):
        if i >= 0:
            cols = [triples[complete[i]][a] for a in AXES]
            markers[:, k] = data[:, cols]
            used.update(cols)
    extra = [c for j, c in enumerate(columns) if j not in used]
    if extra:
        _LOG.warning('%s: ignoring unknown column(s) %s', path, extra)
    time = data[:, columns.index('time')].copy()
    bad = np.flatnonzero(~np.isfinite(time))
    if len(bad):
        raise ValueError(f"{path}: column 'time' is empty or not finite in {len(bad)} "
                         f'row(s), first at row {bad[0] + 2}')
    return time, np.ascontiguousarray(markers)


def write_marker_csv(path, time, markers):
    """
    Write a marker trial atomically (NaN markers as empty cells).

    Parameters
    ----------
    path : str or os.PathLike
        Target CSV file.
    time : ndarray, shape (N,)
        Sample times (s).
    markers : ndarray, shape (N, 25, 3)
        Marker positions (m), ``LANDMARKS`` order.

    """
    time = np.asarray(time, dtype=float).reshape(-1)
    markers = np.asarray(markers, dtype=float)
    if markers.shape != (len(time), len(LANDMARKS), 3):
        raise ValueError(f'markers: expected shape ({len(time)}, {len(LANDMARKS)}, 3), '
                         f'got {markers.shape}')
    data = np.column_stack([time, markers.reshape(len(time), -1)])
    atomic_write_text(path, format_table(MARKER_COLUMNS, data))


__all__ = ['MARKER_COLUMNS', 'atomic_write_text', 'format_table', 'read_marker_csv',
           'read_table', 'select_columns', 'write_marker_csv']
