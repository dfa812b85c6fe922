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
"""File I/O: marker CSV, C3D through real ezc3d files, result and truth CSV."""

import logging
import os

from hand_kinematics.io import load_label_map, read_markers
from hand_kinematics.io.markers_csv import MARKER_COLUMNS, read_marker_csv, write_marker_csv
from hand_kinematics.io.results_csv import (
    read_result_csv, read_truth_csv, write_result_csv, write_truth_csv)
from hand_kinematics.model.names import CORS, JOINTS, LANDMARKS
from hand_kinematics.pipeline import RECONSTRUCTED
from hand_kinematics.simulator import simulate
import numpy as np
import pytest

EZC3D_REASON = 'ezc3d is not installed (the project venv has it: scripts/setup_venv.sh)'


@pytest.fixture(scope='module')
def trial():
    """Simulate 1 s of D2 at 50 Hz: right hand, seeded, world frame, metres."""
    return simulate('D2', duration=1.0, rate=50.0, noise=0.0002, seed=3)


def _with_gaps(markers):
    m = markers.copy()
    m[2, LANDMARKS.index('PIP2')] = np.nan
    m[5:8, LANDMARKS.index('Tip5')] = np.nan
    return m


def test_csv_round_trip_with_missing_markers(tmp_path, trial):
    m = _with_gaps(trial.markers)
    path = tmp_path / 'trial.csv'
    write_marker_csv(path, trial.time, m)
    header = path.read_text().splitlines()[0].split(',')
    assert tuple(header) == MARKER_COLUMNS
    # The NaN cells are written as empty cells.
    row3 = path.read_text().splitlines()[3].split(',')
    assert row3[1 + 3 * LANDMARKS.index('PIP2')] == ''
    time, markers = read_marker_csv(path)
    assert markers.shape == (len(trial.time), 25, 3)
    np.testing.assert_allclose(time, trial.time, atol=1e-12)
    np.testing.assert_array_equal(np.isnan(markers), np.isnan(m))
    np.testing.assert_allclose(markers, m, atol=1e-9, equal_nan=True)


def test_csv_reads_nan_text_reordered_and_extra_columns(tmp_path, trial, caplog):
    cols = list(MARKER_COLUMNS)
    data = np.column_stack([trial.time[:3], trial.markers[:3].reshape(3, -1)])
    order = [0] + list(range(len(cols) - 1, 0, -1))  # time first, markers reversed
    lines = [','.join([cols[i] for i in order] + ['comment_col'])]
    for r, row in enumerate(data):
        cells = [repr(float(row[i])) for i in order] + ['1']
        if r == 1:
            cells[-2] = 'nan'  # the first canonical column, BH0_x, now last but one
        lines.append(','.join(cells))
    path = tmp_path / 'odd.csv'
    path.write_text('\n'.join(lines) + '\n')
    with caplog.at_level(logging.WARNING):
        time, markers = read_marker_csv(path)
    assert 'comment_col' in caplog.text
    assert np.isnan(markers[1, 0, 0]) and np.isfinite(markers[0, 0, 0])
    np.testing.assert_allclose(markers[2], trial.markers[2], atol=1e-12)


def _drop_columns(path, names):
    """Rewrite a CSV without the columns ``names``."""
    lines = path.read_text().splitlines()
    header = lines[0].split(',')
    drop = {header.index(n) for n in names}
    cut = [','.join(c for i, c in enumerate(line.split(',')) if i not in drop)
           for line in lines]
    path.write_text('\n'.join(cut) + '\n')


def _columns(*names):
    return [f'{n}_{a}' for n in names for a in 'xyz']


def test_csv_incomplete_marker_columns_are_named(tmp_path, trial):
    path = tmp_path / 'trial.csv'
    write_marker_csv(path, trial.time, trial.markers)
    _drop_columns(path, ['DIP3_y'] + _columns('Tip1'))
    with pytest.raises(ValueError) as err:
        read_marker_csv(path)
    msg = str(err.value)
    assert "missing column(s) ['DIP3_y']" in msg and 'Tip1' not in msg and 'MCP2' not in msg


def test_csv_missing_digit_labels_are_nan_and_named(tmp_path, trial, caplog):
    """Defect 13: a digit without columns is NaN, with a warning; the others are read."""
    path = tmp_path / 'trial.csv'
    write_marker_csv(path, trial.time, trial.markers)
    _drop_columns(path, _columns('PIP5', 'DIP5', 'Tip5', 'Tip1'))
    with caplog.at_level(logging.WARNING):
        time, markers = read_marker_csv(path)
    gone = [LANDMARKS.index(n) for n in ('PIP5', 'DIP5', 'Tip5', 'Tip1')]
    assert np.isnan(markers[:, gone]).all()
    keep = np.delete(np.arange(25), gone)
    np.testing.assert_allclose(markers[:, keep], trial.markers[:, keep], atol=1e-9)
    assert "little: no point for ['PIP5', 'DIP5', 'Tip5']: that digit is invalid (NaN)" \
        in caplog.text
    assert "thumb: no point for ['Tip1']" in caplog.text and 'ring' not in caplog.text
    # Only the palm cluster is fatal.
    _drop_columns(path, _columns('BHy'))
    with pytest.raises(ValueError, match=r"no point for the palm cluster \['BHy'\]"):
        read_marker_csv(path)


def test_csv_labels_resolve_like_the_node(tmp_path, trial):
    """Column labels follow the one rule: Subject: prefix, label prefix, label map."""
    path = tmp_path / 'prefixed.csv'
    write_marker_csv(path, trial.time, trial.markers)
    text = path.read_text().splitlines()
    header = ['time'] + [f'RHand:{c}' for c in text[0].split(',')[1:]]
    header = [c.replace('RHand:Tip2', 'RHand:IndexTip') for c in header]
    path.write_text('\n'.join([','.join(header)] + text[1:]) + '\n')
    _, markers = read_markers(path, {'IndexTip': 'Tip2'})
    np.testing.assert_allclose(markers, trial.markers, atol=1e-9)
    _, markers = read_markers(path, {'IndexTip': 'Tip2'}, label_prefix='RHand:')
    np.testing.assert_allclose(markers, trial.markers, atol=1e-9)
    with pytest.raises(ValueError, match='palm cluster'):
        read_markers(path, {'IndexTip': 'Tip2'}, label_prefix='LHand:')


def test_csv_non_numeric_cell_names_row_and_column(tmp_path, trial):
    path = tmp_path / 'trial.csv'
    write_marker_csv(path, trial.time[:5], trial.markers[:5])
    lines = path.read_text().splitlines()
    cells = lines[3].split(',')
    cells[MARKER_COLUMNS.index('MCP4_z')] = '12.5mm'
    lines[3] = ','.join(cells)
    path.write_text('\n'.join(lines) + '\n')
    with pytest.raises(ValueError) as err:
        read_marker_csv(path)
    msg = str(err.value)
    assert "'12.5mm'" in msg and 'row 4' in msg and "'MCP4_z'" in msg


def test_csv_write_is_atomic(tmp_path, trial):
    path = tmp_path / 'trial.csv'
    path.write_text('old content\n')
    write_marker_csv(path, trial.time, trial.markers)
    assert sorted(os.listdir(tmp_path)) == ['trial.csv']
    assert path.read_text().startswith('time,BH0_x')
    # A failing write (bad shape) leaves the old file and no temporary file behind.
    with pytest.raises(ValueError):
        write_marker_csv(path, trial.time, trial.markers[:, :24])
    assert sorted(os.listdir(tmp_path)) == ['trial.csv']
    with pytest.raises(FileNotFoundError):
        write_marker_csv(tmp_path / 'no' / 'x.csv', trial.time, trial.markers)
    assert sorted(os.listdir(tmp_path)) == ['trial.csv']


@pytest.mark.parametrize('units', ['mm', 'm'])
def test_c3d_round_trip_honours_units(tmp_path, trial, units):
    ezc3d = pytest.importorskip('ezc3d', reason=EZC3D_REASON)
    from hand_kinematics.io.c3d import read_c3d, write_c3d
    m = _with_gaps(trial.markers)
    path = tmp_path / f'trial_{units}.c3d'
    write_c3d(path, trial.time, m, units=units)
    raw = ezc3d.c3d(str(path))
    assert raw['parameters']['POINT']['UNITS']['value'][0] == units
    scale = 1000.0 if units == 'mm' else 1.0
    i = LANDMARKS.index('MCP3')
    np.testing.assert_allclose(raw['data']['points'][:3, i, 0], m[0, i] * scale, rtol=1e-6)
    time, markers = read_c3d(path)
    np.testing.assert_allclose(time, trial.time, atol=1e-9)
    np.testing.assert_array_equal(np.isnan(markers), np.isnan(m))
    # C3D stores float32: ~1e-7 relative.
    np.testing.assert_allclose(markers, m, atol=1e-6, equal_nan=True)


def test_c3d_subject_prefix_and_label_map(tmp_path, trial, caplog):
    pytest.importorskip('ezc3d', reason=EZC3D_REASON)
    from hand_kinematics.io.c3d import read_c3d, write_c3d
    theirs = {'RH_Index_Tip': 'Tip2', 'RH_Thumb_Tip': 'Tip1'}
    inverse = {v: k for k, v in theirs.items()}
    labels = [f'Sub01:{inverse.get(lab, lab)}' for lab in LANDMARKS]
    labels = labels[::-1] + ['Sub01:Extra']  # reordered, one unused point
    m = np.concatenate([trial.markers[:, ::-1], trial.markers[:, :1] + 0.5], axis=1)
    path = tmp_path / 'vicon.c3d'
    write_c3d(path, trial.time, m, units='mm', labels=labels)
    # Without the map, Tip1 and Tip2 are NaN and named, with the labels that resolved to
    # nothing; the rest is read.
    with caplog.at_level(logging.WARNING):
        _, markers = read_c3d(path)
    tips = [LANDMARKS.index('Tip1'), LANDMARKS.index('Tip2')]
    assert np.isnan(markers[:, tips]).all()
    keep = np.delete(np.arange(25), tips)
    np.testing.assert_allclose(markers[:, keep], trial.markers[:, keep], atol=1e-6)
    assert "thumb: no point for ['Tip1']" in caplog.text
    assert "index: no point for ['Tip2']" in caplog.text
    assert 'Sub01:RH_Index_Tip' in caplog.text and 'MCP2' not in caplog.text
    map_file = tmp_path / 'map.yaml'
    map_file.write_text('RH_Index_Tip: Tip2\nRH_Thumb_Tip: Tip1\n')
    _, markers = read_markers(path, load_label_map(map_file))
    np.testing.assert_allclose(markers, trial.markers, atol=1e-6)


def test_c3d_missing_digit_and_palm(tmp_path, trial, caplog):
    """Defect 13: a C3D file without a digit's labels is read, that digit NaN and named."""
    pytest.importorskip('ezc3d', reason=EZC3D_REASON)
    from hand_kinematics.io.c3d import read_c3d, write_c3d
    drop = [LANDMARKS.index(n) for n in ('MCP4', 'PIP4', 'DIP4', 'Tip4', 'DIP2')]
    keep = [i for i in range(25) if i not in drop]
    path = tmp_path / 'reduced.c3d'
    write_c3d(path, trial.time, trial.markers[:, keep], labels=[LANDMARKS[i] for i in keep])
    with caplog.at_level(logging.WARNING):
        _, markers = read_c3d(path)
    assert np.isnan(markers[:, drop]).all()
    np.testing.assert_allclose(markers[:, keep], trial.markers[:, keep], atol=1e-6)
    assert "ring: no point for ['MCP4', 'PIP4', 'DIP4', 'Tip4']" in caplog.text
    assert "index: no point for ['DIP2']" in caplog.text
    no_palm = [i for i in range(25) if LANDMARKS[i] != 'BH0']
    write_c3d(path, trial.time, trial.markers[:, no_palm],
              labels=[LANDMARKS[i] for i in no_palm])
    with pytest.raises(ValueError, match=r"reduced.c3d: no point for the palm cluster \['BH0'\]"):
        read_c3d(path)


def test_c3d_two_subjects_need_a_prefix(tmp_path, trial):
    pytest.importorskip('ezc3d', reason=EZC3D_REASON)
    from hand_kinematics.io.c3d import read_c3d, write_c3d
    labels = [f'RHand:{n}' for n in LANDMARKS] + [f'LHand:{n}' for n in LANDMARKS]
    m = np.concatenate([trial.markers, trial.markers + 1.0], axis=1)
    path = tmp_path / 'two.c3d'
    write_c3d(path, trial.time, m, labels=labels)
    with pytest.raises(ValueError, match=r"ambiguous: \{'BH0': \['RHand:BH0', 'LHand:BH0'\]"):
        read_c3d(path)
    _, right = read_c3d(path, label_prefix='RHand:')
    _, left = read_markers(path, label_prefix='LHand:')
    np.testing.assert_allclose(right, trial.markers, atol=1e-6)
    np.testing.assert_allclose(left, trial.markers + 1.0, atol=1e-6)


def test_label_map_values_must_be_canonical(tmp_path):
    bad = tmp_path / 'map.yaml'
    bad.write_text('foo: TIP2\n')
    with pytest.raises(ValueError, match='TIP2'):
        load_label_map(bad)


def test_c3d_negative_residual_and_zero_point_are_missing(tmp_path, trial):
    pytest.importorskip('ezc3d', reason=EZC3D_REASON)
    from hand_kinematics.io.c3d import read_c3d, write_c3d
    n = len(trial.time)
    residuals = np.full((n, 25), 0.4)
    i, j = LANDMARKS.index('DIP4'), LANDMARKS.index('PIP3')
    residuals[4, i] = -1.0
    m = trial.markers.copy()
    m[6, j] = 0.0
    path = tmp_path / 'res.c3d'
    write_c3d(path, trial.time, m, residuals=residuals)
    _, markers = read_c3d(path)
    assert np.isnan(markers[4, i]).all() and np.isnan(markers[6, j]).all()
    assert np.isfinite(np.delete(markers.reshape(n * 25, 3), [4 * 25 + i, 6 * 25 + j],
                                 axis=0)).all()


def test_read_markers_rejects_unknown_extension(tmp_path):
    with pytest.raises(ValueError, match='.trc'):
        read_markers(tmp_path / 'a.trc')


def test_result_and_truth_csv_columns(tmp_path, trial):
    from hand_kinematics.identification import identify
    from hand_kinematics.pipeline import HandPipeline
    s1 = simulate('S1', duration=0.2, rate=50.0, seed=3)
    cal = identify(s1.markers, s1.hand_length)
    m = trial.markers.copy()
    m[3, LANDMARKS.index('DIP2')] = np.nan
    result = HandPipeline(cal).process(m)
    path = tmp_path / 'result.csv'
    write_result_csv(path, trial.time, result)
    header = path.read_text().splitlines()[0].split(',')
    expected = (['time'] + list(JOINTS)
                + [f'cor_{c}_{a}' for c in CORS for a in 'xyz']
                + [f'err_{lab}' for lab in RECONSTRUCTED])
    assert header == expected
    assert len(RECONSTRUCTED) == 20 and 'err_BH0' not in header
    back = read_result_csv(path)
    np.testing.assert_allclose(back['q'], result.q, atol=1e-12, equal_nan=True)
    np.testing.assert_allclose(back['cors'], result.cors, atol=1e-9, equal_nan=True)
    assert np.isnan(back['index_pip_flex'][3]) and np.isfinite(back['middle_pip_flex'][3])
    truth_path = tmp_path / 'truth.csv'
    write_truth_csv(truth_path, trial)
    truth = read_truth_csv(truth_path)
    np.testing.assert_allclose(truth['q'], trial.q, atol=1e-12)
    np.testing.assert_allclose(truth['tips'], trial.tips, atol=1e-9)
    np.testing.assert_allclose(truth['cors'], trial.cors, atol=1e-9)
