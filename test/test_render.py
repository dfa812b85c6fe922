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
"""Headless rendering: the render subcommand writes PNG pictures for every input mode."""

from hand_kinematics.calibration import save_calibration
from hand_kinematics.identification import identify
from hand_kinematics.io.markers_csv import write_marker_csv
from hand_kinematics.io.results_csv import write_result_csv
from hand_kinematics.model.names import JOINTS
from hand_kinematics.pipeline import HandPipeline
from hand_kinematics.render import load_urdf, markers_in_bh, render_urdf, set_joints
from hand_kinematics.simulator import simulate
from hand_kinematics.tools import cli
from hand_kinematics.urdf import urdf_from_calibration, write_urdf
import numpy as np
import pytest

PNG_SIGNATURE = b'\x89PNG\r\n\x1a\n'


@pytest.fixture(scope='module')
def files(tmp_path_factory):
    """Write a calibration, its URDF, a short grasp trial and its result CSV (seeded)."""
    folder = tmp_path_factory.mktemp('render')
    s1 = simulate('S1', side='right', duration=0.2, rate=20.0, seed=2)
    cal = identify(s1.markers, s1.hand_length, 'right', offsets=s1.offsets)
    out = {'calibration': folder / 'cal.yaml', 'urdf': folder / 'cal.urdf',
           'markers': folder / 'd3.csv', 'joints': folder / 'result.csv', 'folder': folder}
    save_calibration(cal, out['calibration'])
    write_urdf(out['urdf'], urdf_from_calibration(cal))
    trial = simulate('D3', side='right', duration=4.0, rate=10.0, seed=2)
    write_marker_csv(out['markers'], trial.time, trial.markers)
    write_result_csv(out['joints'], trial.time, HandPipeline(cal).process(trial.markers))
    return out


def _assert_png(path):
    data = path.read_bytes()
    assert data.startswith(PNG_SIGNATURE)
    assert len(data) > 10_000


@pytest.mark.parametrize('args', [
    ['--calibration', '{calibration}'],
    ['--urdf', '{urdf}'],
    ['--calibration', '{calibration}', '--joints', '{joints}', '--markers', '{markers}',
     '--time', '2.0'],
    ['--urdf', '{urdf}', '--joints', '{joints}', '--markers', '{markers}', '--time', '1.5'],
    ['--calibration', '{calibration}', '--markers', '{markers}', '--time', '2.0'],
], ids=['calibration', 'urdf', 'calibration-joints-markers', 'urdf-joints-markers',
        'calibration-markers'])
def test_render_writes_png(files, args):
    out = files['folder'] / ('_'.join(a.strip('-{}') for a in args[::2]) + '.png')
    argv = ['render'] + [a.format(**files) for a in args] + ['--output', str(out)]
    assert cli.main(argv) == 0
    _assert_png(out)


def test_render_user_errors(files, capsys):
    out = str(files['folder'] / 'x.png')
    assert cli.main(['render', '--urdf', str(files['folder'] / 'none.urdf'), '-o', out]) == 2
    assert cli.main(['render', '--urdf', str(files['urdf']), '-o',
                     str(files['folder'] / 'no' / 'x.png')]) == 2
    assert 'does not exist' in capsys.readouterr().err


def test_render_api_left_hand_flexed(tmp_path):
    s1 = simulate('S1', side='left', duration=0.2, rate=20.0, seed=4)
    cal = identify(s1.markers, s1.hand_length, 'left', offsets=s1.offsets)
    q = np.where([j.endswith('flex') for j in JOINTS], 0.6, 0.0)
    render_urdf(tmp_path / 'left.png', urdf_from_calibration(cal), q, title='left, flexed')
    _assert_png(tmp_path / 'left.png')


def test_markers_in_bh_and_bad_inputs():
    trial = simulate('S1', side='right', duration=0.1, rate=10.0, seed=1)
    X = markers_in_bh(trial.markers[0])
    np.testing.assert_allclose(X[0], 0.0, atol=1e-12)   # BH0 is the origin of {BH}
    assert abs(X[1, 1]) < 1e-12 and abs(X[1, 2]) < 1e-12  # BHx on the x axis
    bad = trial.markers[0].copy()
    bad[1] = np.nan
    with pytest.raises(ValueError, match='BH cluster'):
        markers_in_bh(bad)
    other = ('<robot name="r"><link name="a"/><link name="b"/><joint name="j" '
             'type="revolute"><parent link="a"/><child link="b"/><axis xyz="0 0 1"/>'
             '<limit lower="-1" upper="1" effort="1" velocity="1"/></joint></robot>')
    with pytest.raises(ValueError, match='not a hand_kinematics URDF'):
        set_joints(load_urdf(other), None)
