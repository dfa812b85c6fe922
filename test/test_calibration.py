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
"""The calibration file: round trip, atomic writes, and errors that name the field."""

import os

from hand_kinematics.calibration import CalibrationError, load_calibration, save_calibration
from hand_kinematics.identification import identify
from hand_kinematics.io import atomic
from hand_kinematics.pipeline import HandPipeline
from hand_kinematics.simulator import simulate
import numpy as np
import pytest
import yaml


@pytest.fixture(scope='module')
def cal():
    ref = simulate('S1', side='left', seed=0)
    return identify(ref.markers, ref.hand_length, side='left', offsets=ref.offsets,
                    dynamic=[simulate('D2', side='left', duration=3.0, rate=40.0).markers])


def test_round_trip_reproduces_results(cal, tmp_path):
    path = tmp_path / 'calib.yaml'
    save_calibration(cal, path)
    loaded = load_calibration(path)
    assert loaded.side == 'left' and loaded.regression.keys() == cal.regression.keys()
    trial = simulate('D3', side='left', seed=4, duration=2.0, rate=30.0)
    a = HandPipeline(cal).process(trial.markers)
    b = HandPipeline(loaded).process(trial.markers)
    np.testing.assert_allclose(a.q, b.q, atol=1e-12)
    np.testing.assert_allclose(a.errors, b.errors, atol=1e-12)
    assert os.listdir(tmp_path) == ['calib.yaml']   # no temporary files left


def test_failed_write_keeps_the_old_file(cal, tmp_path, monkeypatch):
    path = tmp_path / 'calib.yaml'
    save_calibration(cal, path)
    before = path.read_bytes()

    def boom(*args, **kwargs):
        raise OSError('disk full')
    monkeypatch.setattr(atomic.os, 'fsync', boom)
    with pytest.raises(OSError, match='disk full'):
        save_calibration(cal, path)
    assert path.read_bytes() == before
    assert os.listdir(tmp_path) == ['calib.yaml']


def _corrupt(tmp_path, cal, edit):
    path = tmp_path / 'calib.yaml'
    save_calibration(cal, path)
    data = yaml.safe_load(path.read_text())
    edit(data)
    path.write_text(yaml.safe_dump(data))
    return path


@pytest.mark.parametrize('edit, field', [
    (lambda d: d.pop('hand_length'), 'hand_length'),
    (lambda d: d.update(side='up'), 'side'),
    (lambda d: d.update(schema_version=99), 'schema_version'),
    (lambda d: d['digits']['ring'].update(skeletal_base=[[1, 0], [0, 1]]),
     'digits.ring.skeletal_base'),
    (lambda d: d['digits']['index']['bone_lengths'].__setitem__(0, 'x'),
     'digits.index.bone_lengths'),
    (lambda d: d['digits']['thumb']['skeletal_base'][0].__setitem__(0, 2.0),
     'digits.thumb.skeletal_base'),
    (lambda d: d['offsets'].update(index_pip=12.0), 'index_pip'),
    (lambda d: d['model'].update(thumb_dof=7), 'model.thumb_dof'),
    (lambda d: d['digits'].pop('little'), 'digits.little'),
])
def test_corrupt_fields_are_named(cal, tmp_path, edit, field):
    path = _corrupt(tmp_path, cal, edit)
    text = path.read_text()
    with pytest.raises(CalibrationError, match=field.replace('.', r'\.')):
        load_calibration(path)
    assert path.read_text() == text    # loading never touches the file


def test_not_yaml(tmp_path):
    path = tmp_path / 'c.yaml'
    path.write_text('a: [1, 2\n')
    with pytest.raises(CalibrationError, match='not valid YAML'):
        load_calibration(path)
    with pytest.raises(FileNotFoundError):
        load_calibration(tmp_path / 'absent.yaml')


@pytest.fixture(scope='module')
def motion_cal():
    """Return a calibration identified from motion (schema 2: tilts, estimates, noise)."""
    from hand_kinematics.simulator import PROTOCOL_TASKS, random_subject
    from hand_kinematics.subject import identify_subject
    subject = random_subject(51, bone_sd=0.05, oblique=True)
    kw = {'subject': subject, 'rate': 40.0, 'noise': 0.0002}
    s1 = simulate('S1', duration=1.0, seed=52, **kw)
    durations = {'MCP': 8.0, 'CURL': 9.0, 'SPREAD': 4.0, 'THUMB': 6.0}
    trials = [simulate(t, duration=durations[t], seed=53 + i, **kw).markers
              for i, t in enumerate(PROTOCOL_TASKS)]
    return identify_subject(s1.markers, trials, subject.hand_length,
                            max_dynamic_frames=600).calibration


def test_motion_calibration_round_trip(motion_cal, tmp_path):
    path = tmp_path / 'calib.yaml'
    save_calibration(motion_cal, path)
    data = yaml.safe_load(path.read_text())
    assert data['schema_version'] == 2 and data['identification']['method'] == 'motion'
    assert 'axis_tilts' in data['digits']['ring']
    loaded = load_calibration(path)
    assert loaded.method == 'motion' and loaded.tilted
    assert loaded.identification['parameters'].keys() == \
        motion_cal.identification['parameters'].keys()
    trial = simulate('D3', seed=5, duration=2.0, rate=30.0)
    for steps in (0, 3):
        a = HandPipeline(motion_cal, refine_steps=steps).process(trial.markers)
        b = HandPipeline(loaded, refine_steps=steps).process(trial.markers)
        np.testing.assert_allclose(a.q, b.q, atol=1e-9)
        np.testing.assert_allclose(a.errors, b.errors, atol=1e-9)


def test_schema_1_files_still_load(cal, tmp_path):
    path = tmp_path / 'v1.yaml'
    save_calibration(cal, path)
    data = yaml.safe_load(path.read_text())
    data['schema_version'] = 1
    del data['identification']
    path.write_text(yaml.safe_dump(data))
    loaded = load_calibration(path)
    assert loaded.method == 'table' and not loaded.tilted
    trial = simulate('D3', side='left', seed=4, duration=1.0, rate=30.0)
    np.testing.assert_allclose(HandPipeline(loaded).process(trial.markers).q,
                               HandPipeline(cal).process(trial.markers).q, atol=1e-12)


@pytest.mark.parametrize('edit, field', [
    (lambda d: d['digits']['ring'].update(axis_tilts=[[0.0, 0.0]] * 3), 'ring.axis_tilts'),
    (lambda d: d['digits']['ring']['axis_tilts'][0].__setitem__(0, 2.0), 'ring.axis_tilts'),
    (lambda d: d['digits']['ring'].update(axis_tilt_reference=[0.0]), 'axis_tilt_reference'),
    (lambda d: d['identification'].update(method='guess'), 'identification.method'),
    (lambda d: d['identification']['parameters']['index.l_pp'].update(sd=-1.0),
     r'identification.parameters.index.l_pp.sd'),
])
def test_corrupt_identification_fields_are_named(motion_cal, tmp_path, edit, field):
    path = _corrupt(tmp_path, motion_cal, edit)
    with pytest.raises(CalibrationError, match=field.replace('.', r'\.')):
        load_calibration(path)
