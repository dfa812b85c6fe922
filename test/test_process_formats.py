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
``process --format csv trc mot``: the result CSV and OpenSim's marker and motion files.

The .trc must hold the input markers; the .mot the joint angles of the result CSV, and
those angles are checked against the simulator's true angles (an independent ground truth).
"""

from hand_kinematics.io.markers_csv import write_marker_csv
from hand_kinematics.io.results_csv import read_result_csv
from hand_kinematics.model.names import JOINTS, LANDMARKS
from hand_kinematics.simulator import simulate
from hand_kinematics.tools.cli import main
import numpy as np
import pytest
from test_opensim_export import read_mot, read_trc

RATE = 50.0


@pytest.fixture(scope='module')
def work(tmp_path_factory):
    """Return the folder, a D2 trial and its markers (frame 4 lacks the index tip)."""
    d = tmp_path_factory.mktemp('formats')
    s1 = simulate('S1', duration=0.5, rate=RATE, seed=5)
    d2 = simulate('D2', duration=1.0, rate=RATE, noise=0.0, seed=5)
    write_marker_csv(d / 's1.csv', s1.time, s1.markers)
    markers = np.array(d2.markers)
    markers[4, LANDMARKS.index('Tip2')] = np.nan
    write_marker_csv(d / 'd2.csv', d2.time, markers)
    assert main(['identify', '--reference', str(d / 's1.csv'), '--hand-length',
                 str(s1.hand_length), '--output', str(d / 'cal.yaml')]) == 0
    return d, d2, markers


def test_csv_trc_and_mot_beside_the_output(work, capsys):
    d, d2, markers = work
    out = d / 'out'
    out.mkdir()
    assert main(['process', '--calibration', str(d / 'cal.yaml'), '--input', str(d / 'd2.csv'),
                 '--output', str(out / 'd2.csv'), '--format', 'csv', 'trc', 'mot']) == 0
    printed, err = capsys.readouterr()
    assert f'trc: {out / "d2.trc"}' in printed and f'mot: {out / "d2.mot"}' in printed
    assert f'1 of {len(d2.time)} frames left out' in err    # the frame without the index tip
    result = read_result_csv(out / 'd2.csv')
    # .trc: the input markers, in mm, a missing one blank.
    header, labels, time, pos = read_trc(out / 'd2.trc')
    assert header['Units'] == 'mm' and labels == list(LANDMARKS)
    np.testing.assert_allclose(time, d2.time, atol=1e-9)
    np.testing.assert_allclose(pos / 1000.0, markers, rtol=0, atol=1e-9)
    # .mot: the result's angles in degrees, the frame with an unknown angle left out.
    header, names, values = read_mot(out / 'd2.mot')
    assert header['inDegrees'] == 'yes' and names[0] == 'time'
    assert names[1:27] == [f'rh_{j}' for j in JOINTS]
    keep = np.isfinite(result['q']).all(axis=1)
    assert keep.sum() == len(d2.time) - 1 and not keep[4]
    np.testing.assert_allclose(values[:, 0], d2.time[keep], atol=1e-9)
    np.testing.assert_allclose(np.radians(values[:, 1:27]), result['q'][keep], atol=1e-9)
    # ... and those angles are the simulator's (noise-free trial, flexion joints).
    flex = [k for k, j in enumerate(JOINTS) if j.endswith('_flex')]
    error = np.degrees(np.abs(np.radians(values[:, 1:27]) - d2.q[keep]))[:, flex]
    assert error.max() < 0.5, error.max()


def test_one_format_alone_and_a_folder(work, capsys):
    d, _, _ = work
    out = d / 'mot_only'
    out.mkdir()
    assert main(['process', '--calibration', str(d / 'cal.yaml'), '--input', str(d / 'd2.csv'),
                 '--output', str(out / 'd2.csv'), '--format', 'mot']) == 0
    assert sorted(p.name for p in out.iterdir()) == ['d2.mot']
    trials = d / 'trials'
    trials.mkdir()
    (trials / 'a.csv').write_bytes((d / 'd2.csv').read_bytes())
    (trials / 'b.csv').write_bytes((d / 'd2.csv').read_bytes())
    assert main(['process', '--calibration', str(d / 'cal.yaml'), '--input', str(trials),
                 '--output', str(d / 'folder_out'), '--format', 'trc', 'mot', '--jobs', '1']) == 0
    capsys.readouterr()
    assert sorted(p.name for p in (d / 'folder_out').iterdir()) == [
        'a.mot', 'a.trc', 'b.mot', 'b.trc', 'summary.csv']


def test_unknown_format_is_refused(work, capsys):
    d, _, _ = work
    assert main(['process', '--calibration', str(d / 'cal.yaml'), '--input', str(d / 'd2.csv'),
                 '--output', str(d / 'x.csv'), '--format', 'osim']) == 2
    assert "invalid choice: 'osim'" in capsys.readouterr().err
    assert not (d / 'x.csv').exists()
