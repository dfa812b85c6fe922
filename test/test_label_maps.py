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
"""The example label maps of config/label_maps: one file for the node and for the tool."""

from pathlib import Path

from hand_kinematics.io import load_label_file, read_markers
from hand_kinematics.io.markers_csv import format_table
from hand_kinematics.labels import parse_label_map
from hand_kinematics.model.names import LANDMARKS
from hand_kinematics.simulator import simulate
import numpy as np
import pytest
import yaml

FOLDER = Path(__file__).resolve().parents[1] / 'config' / 'label_maps'
#: Each file, and the prefix its lab would write before every label.
FILES = {'subject_prefix.yaml': 'RHand:', 'vicon_style.yaml': 'Subject01:',
         'optitrack_numbered.yaml': ''}


def test_every_shipped_label_map_is_tested():
    assert sorted(p.name for p in FOLDER.glob('*.yaml')) == sorted(FILES)


@pytest.mark.parametrize('name', sorted(FILES))
def test_label_map_reads_a_trial_named_the_labs_way(name, tmp_path):
    labels = load_label_file(FOLDER / name)
    their = {canonical: theirs for theirs, canonical in labels.label_map.items()}
    prefix = FILES[name]
    # A trial whose columns carry the lab's names (with its prefix), in a shuffled order,
    # plus a marker of another body that must be ignored.
    trial = simulate('D1', duration=0.2, rate=50.0, seed=8)
    order = np.random.default_rng(8).permutation(len(LANDMARKS))
    columns, data = ['time'], [trial.time]
    for i in order:
        label = prefix + their.get(LANDMARKS[i], LANDMARKS[i])
        columns += [f'{label}_{a}' for a in 'xyz']
        data += list(trial.markers[:, i].T)
    columns += ['LHand:Elbow_x', 'LHand:Elbow_y', 'LHand:Elbow_z']
    data += [np.ones(len(trial.time))] * 3
    path = tmp_path / 'trial.csv'
    path.write_text(format_table(columns, np.column_stack(data)), encoding='utf-8')
    # The tool's reading: the file's map and (when it sets one) its prefix.
    _, markers = read_markers(path, labels.label_map, label_prefix=labels.label_prefix or '')
    np.testing.assert_allclose(markers, trial.markers, atol=1e-6)


@pytest.mark.parametrize('name', sorted(FILES))
def test_label_map_is_a_valid_node_parameter_file(name):
    data = yaml.safe_load((FOLDER / name).read_text(encoding='utf-8'))
    params = data['/**']['ros__parameters']
    assert set(params) == {'label_prefix', 'label_map'}
    assert isinstance(params['label_prefix'], str)
    entries = [e for e in params['label_map'] if e]
    assert len(parse_label_map(entries)) == len(entries)
    from hand_kinematics.ros.node_parameters import validate_parameter
    assert validate_parameter('label_map', params['label_map']) is None
    assert validate_parameter('label_prefix', params['label_prefix']) is None
