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
OpenSim export without OpenSim: the .osim document, the .trc/.mot/IK-setup files, bad input.

The model's forward kinematics is computed here from the XML alone (its own Euler angles and
pin rotations) and compared with ``pipeline.model_forward``; the motion files are read back
by small readers of the formats. ``benchmarks/opensim/verify_export.py`` runs the same files
through OpenSim itself (its own venv; not part of this suite).
"""

import dataclasses
import math
import os
import xml.etree.ElementTree as ET

from hand_kinematics.calibration import save_calibration
from hand_kinematics.identification import identify
from hand_kinematics.io.opensim_files import (
    IKSetup, JointMotion, MarkerTrajectories, write_ik_setup, write_mot, write_trc)
from hand_kinematics.io.opensim_model import (
    base_coordinates, BH_CLUSTER, NOMINAL_MARKERS, osim_model, write_osim)
from hand_kinematics.model.names import (
    DIGIT_CHAINS, DIGITS, JOINTS, landmark_index, LANDMARKS, prefixed_joint_names)
from hand_kinematics.pipeline import HandPipeline, model_forward, RECONSTRUCTED
from hand_kinematics.simulator import DEFAULT_HAND_LENGTH, simulate
from hand_kinematics.tools import cli
from hand_kinematics.urdf import joint_limits
import numpy as np
import pytest
import yaml

SIDES = ('right', 'left')
PREFIX = {'right': 'rh_', 'left': 'lh_'}
FK_TOL = 1e-9   # m


@pytest.fixture(scope='module')
def cals():
    """Calibrations from a simulated S1 per side, and a right hand with tilted joint axes."""
    out = {}
    for side in SIDES:
        trial = simulate('S1', side=side, duration=0.2, rate=20.0, seed=11)
        out[side] = identify(trial.markers, DEFAULT_HAND_LENGTH, side=side)
    rng = np.random.default_rng(5)
    cal = out['right']
    digits = {d: dataclasses.replace(
        dc, axis_tilts=rng.uniform(-0.1, 0.1, (len(dc.skeletal_theta_offset), 2)))
        for d, dc in cal.digits.items()}
    out['tilted'] = dataclasses.replace(cal, digits=digits)
    return out


# ---------------------------------------------------------------- an independent .osim FK

def _vec(text):
    return np.array([float(v) for v in text.split()])


def _rot(axis, a):
    c, s = math.cos(a), math.sin(a)
    i, j = {'x': (1, 2), 'y': (2, 0), 'z': (0, 1)}[axis]
    R = np.eye(3)
    R[i, i], R[i, j], R[j, i], R[j, j] = c, -s, s, c
    return R


def _frame(el):
    """Return the (4, 4) pose of a PhysicalOffsetFrame in its parent (body-fixed X-Y-Z)."""
    a, b, c = _vec(el.find('orientation').text)
    T = np.eye(4)
    T[:3, :3] = _rot('x', a) @ _rot('y', b) @ _rot('z', c)
    T[:3, 3] = _vec(el.find('translation').text)
    return T


class OsimFK:
    """Forward kinematics of an exported .osim, read from its XML (base at ground)."""

    def __init__(self, text):
        root = ET.fromstring(text)
        self.model = root.find('Model')
        self.pins = {}   # child body -> (parent body, in_parent, in_child, coordinate)
        for pin in self.model.find('JointSet/objects').findall('PinJoint'):
            frames = {f.get('name'): f for f in pin.find('frames')}
            parent = frames[pin.find('socket_parent_frame').text]
            child = frames[pin.find('socket_child_frame').text]
            body = lambda f: f.find('socket_parent').text.split('/')[-1]  # noqa: E731
            coord = pin.find('coordinates/Coordinate').get('name')
            self.pins[body(child)] = (body(parent), _frame(parent), _frame(child), coord)
        self.markers = {m.get('name'): (m.find('socket_parent_frame').text.split('/')[-1],
                                        _vec(m.find('location').text))
                        for m in self.model.find('MarkerSet/objects')}

    def body_pose(self, body, q):
        if body not in self.pins:
            return np.eye(4)   # the root {BH}, at ground
        parent, in_parent, in_child, coord = self.pins[body]
        Rz = np.eye(4)
        Rz[:3, :3] = _rot('z', q[coord])
        return self.body_pose(parent, q) @ in_parent @ Rz @ np.linalg.inv(in_child)

    def marker(self, label, q):
        body, location = self.markers[label]
        T = self.body_pose(body, q)
        return T[:3, :3] @ location + T[:3, 3]


def _random_q(rng, n):
    limits = joint_limits()
    return np.array([[rng.uniform(*limits[j]) for j in JOINTS] for _ in range(n)])


# -------------------------------------------------------------------------------- model

@pytest.mark.parametrize('side', SIDES)
def test_osim_structure(cals, side):
    cal = cals[side]
    model = osim_model(cal)
    root = ET.fromstring(model.text)
    assert root.tag == 'OpenSimDocument' and root.get('Version') == '40000'
    m = root.find('Model')
    assert m.find('length_units').text == 'meters'
    pins = m.find('JointSet/objects').findall('PinJoint')
    names = [p.find('coordinates/Coordinate').get('name') for p in pins]
    assert tuple(names) == prefixed_joint_names(PREFIX[side])   # the URDF's joint names
    limits = joint_limits()
    for pin, joint in zip(pins, JOINTS):
        coord = pin.find('coordinates/Coordinate')
        np.testing.assert_allclose(_vec(coord.find('range').text), limits[joint], atol=1e-15)
        assert coord.find('clamped').text == 'false'
    free = m.find('JointSet/objects/CustomJoint')
    assert [c.get('name') for c in free.find('coordinates')] == [
        PREFIX[side] + n for n in ('bh_rx', 'bh_ry', 'bh_rz', 'bh_tx', 'bh_ty', 'bh_tz')]
    assert model.coordinates == tuple(names) + tuple(
        c.get('name') for c in free.find('coordinates'))
    bodies = [b.get('name') for b in m.find('BodySet/objects')]
    assert len(bodies) == 27 and bodies[0] == PREFIX[side] + 'bh'
    for b in m.find('BodySet/objects'):
        assert float(b.find('mass').text) > 0
    markers = m.find('MarkerSet/objects')
    assert [mk.get('name') for mk in markers] == list(LANDMARKS)
    for mk in markers:
        assert mk.find('socket_parent_frame').text.split('/')[-1] in bodies
    fixed = ET.fromstring(osim_model(cal, base='fixed').text)
    assert fixed.find('Model/JointSet/objects/WeldJoint') is not None
    assert fixed.find('Model/JointSet/objects/CustomJoint') is None


def test_osim_locked_variant(cals):
    cal = dataclasses.replace(cals['right'], thumb_dof=5, palm_arc='static')
    m = ET.fromstring(osim_model(cal).text).find('Model')
    locked = {c.get('name') for c in m.iter('Coordinate') if c.find('locked').text == 'true'}
    assert locked == {'rh_thumb_ip_pron', 'rh_ring_cmc_abd', 'rh_ring_cmc_flex',
                      'rh_little_cmc_abd', 'rh_little_cmc_flex'}


@pytest.mark.parametrize('which', ('right', 'left', 'tilted'))
def test_osim_markers_follow_the_model(cals, which):
    """The .osim's markers at random q (read from its XML) are ``model_forward``'s."""
    cal = cals[which]
    fk = OsimFK(osim_model(cal).text)
    prefix = PREFIX[cal.side]
    q = _random_q(np.random.default_rng(3), 8)
    ours = model_forward(cal, q)[3]
    template = np.asarray(cal.palm_template)
    for n in range(len(q)):
        qn = {prefix + j: q[n, k] for k, j in enumerate(JOINTS)}
        for label in RECONSTRUCTED:
            np.testing.assert_allclose(fk.marker(label, qn), ours[n, landmark_index(label)],
                                       atol=FK_TOL, err_msg=label)
        for k, label in enumerate(BH_CLUSTER):
            np.testing.assert_allclose(fk.marker(label, qn), template[k], atol=FK_TOL)
    # BTx/BTy: on the thumb metacarpal, along {BT}'s axes from BT0 in S1 (q = 0).
    zero = {prefix + j: 0.0 for j in JOINTS}
    bt0 = fk.marker('BT0', zero)
    for label, axis in zip(NOMINAL_MARKERS, (0, 1)):
        assert fk.markers[label][0] == fk.markers['BT0'][0] == prefix + 'thumb_mc'
        d = fk.marker(label, zero) - bt0
        assert np.linalg.norm(d) > 0.01
        np.testing.assert_allclose(d / np.linalg.norm(d), np.asarray(cal.bt2bh)[:3, axis],
                                   atol=1e-12)


@pytest.mark.parametrize('side', SIDES)
def test_osim_bones_have_the_calibration_lengths(cals, side):
    cal = cals[side]
    model = osim_model(cal)
    fk = OsimFK(model.text)
    prefix = PREFIX[side]
    for digit in DIGITS:
        chain = DIGIT_CHAINS[digit]
        for k, bone in enumerate(chain.bones):
            body = f'{prefix}{digit}_{bone}'
            length = float(cal.digits[digit].bone_lengths[k])
            assert model.bone_lengths[body] == pytest.approx(length, abs=1e-15)
            # The bone runs along its body's x axis to the next joint (or the tip).
            if k + 1 < len(chain.bones):
                nxt = [c for c, (p, *_) in fk.pins.items() if p == body][0]
                x = fk.pins[nxt][1][0, 3]
            else:
                x = fk.markers[chain.markers[-1]][1][0]
            assert x == pytest.approx(length, abs=1e-12), body


# ------------------------------------------------------------------------ motion files

def read_trc(path):
    """Return ``(header dict, labels, time (N,), positions (N, M, 3))`` of a .trc file."""
    with open(path, encoding='utf-8') as stream:
        lines = stream.read().split('\n')
    assert lines[0].split('\t')[:3] == ['PathFileType', '4', '(X/Y/Z)']
    header = dict(zip(lines[1].split('\t'), lines[2].split('\t')))
    labels = [v for v in lines[3].split('\t')[2:] if v]
    assert lines[4].split('\t')[2:5] == ['X1', 'Y1', 'Z1'] and lines[5] == ''
    rows = [ln.split('\t') for ln in lines[6:] if ln]
    time = np.array([float(r[1]) for r in rows])
    pos = np.array([[float(v) if v else np.nan for v in r[2:]] for r in rows])
    assert [int(r[0]) for r in rows] == list(range(1, len(rows) + 1))
    return header, labels, time, pos.reshape(len(rows), len(labels), 3)


def read_mot(path):
    """Return ``(header dict, column names, values (N, C))`` of a .mot file."""
    with open(path, encoding='utf-8') as stream:
        lines = stream.read().split('\n')
    end = lines.index('endheader')
    header = dict(ln.split('=', 1) for ln in lines[1:end] if '=' in ln)
    names = lines[end + 1].split('\t')
    values = np.array([[float(v) for v in ln.split('\t')] for ln in lines[end + 2:] if ln])
    return header, names, values


def _trial():
    trial = simulate('D2', duration=0.3, rate=50.0, noise=0.0003, seed=2)
    markers = np.array(trial.markers)
    markers[3, landmark_index('Tip2')] = np.nan
    return trial, markers


@pytest.mark.parametrize('units', ('mm', 'm'))
def test_trc_round_trip(tmp_path, units):
    trial, markers = _trial()
    path = tmp_path / 'trial.trc'
    write_trc(path, MarkerTrajectories(trial.time, markers), units=units)
    header, labels, time, pos = read_trc(path)
    assert header['Units'] == units and float(header['DataRate']) == pytest.approx(50.0)
    assert int(header['NumFrames']) == len(trial.time) and int(header['NumMarkers']) == 25
    assert labels == list(LANDMARKS)
    np.testing.assert_allclose(time, trial.time, atol=1e-12)
    scale = 1000.0 if units == 'mm' else 1.0
    np.testing.assert_allclose(pos / scale, markers, rtol=1e-9, atol=1e-12)
    assert np.isnan(pos[3, landmark_index('Tip2')]).all()   # blank fields
    assert np.isfinite(np.delete(pos, 3, axis=0)).all()


def test_mot_round_trip(cals, tmp_path):
    trial, _ = _trial()
    result = HandPipeline(cals['right']).process(trial.markers)
    path = tmp_path / 'q.mot'
    assert write_mot(path, JointMotion(trial.time, result.q, result.bh2w)) == 0
    header, names, values = read_mot(path)
    assert header['inDegrees'] == 'yes' and int(header['nRows']) == len(trial.time)
    assert int(header['nColumns']) == len(names) == 1 + 26 + 6
    assert names[0] == 'time'
    assert tuple(names[1:]) == osim_model(cals['right']).coordinates
    np.testing.assert_allclose(values[:, 0], trial.time, atol=1e-12)
    np.testing.assert_allclose(np.radians(values[:, 1:27]), result.q, rtol=1e-8, atol=1e-10)
    # The base coordinates give back {BH}: body-fixed X-Y-Z degrees, then metres.
    for n in range(len(values)):
        a, b, c = np.radians(values[n, 27:30])
        R = _rot('x', a) @ _rot('y', b) @ _rot('z', c)
        np.testing.assert_allclose(R, result.bh2w[n, :3, :3], atol=1e-8)
        np.testing.assert_allclose(values[n, 30:], result.bh2w[n, :3, 3], atol=1e-10)
    # Radians, no base; a frame with an unknown digit dropped, or kept as NaN.
    q = np.array(result.q)
    q[2, :6] = np.nan
    assert write_mot(path, JointMotion(trial.time, q), in_degrees=False) == 1
    header, names, values = read_mot(path)
    assert header['inDegrees'] == 'no' and len(names) == 27 and len(values) == len(q) - 1
    np.testing.assert_allclose(values[:, 1:], np.delete(q, 2, axis=0), rtol=1e-8, atol=1e-10)
    assert write_mot(path, JointMotion(trial.time, q), missing='nan') == 0
    _, _, values = read_mot(path)
    assert np.isnan(values[2, 1:7]).all() and len(values) == len(q)


def test_base_coordinates_of_a_left_hand_pose():
    R = _rot('z', 0.3) @ _rot('x', -1.1) @ _rot('y', 0.4)
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = R, (0.1, -0.2, 0.3)
    bad = np.full((4, 4), np.nan)
    out = base_coordinates(np.stack([T, bad]))
    a, b, c = out[0, :3]
    np.testing.assert_allclose(_rot('x', a) @ _rot('y', b) @ _rot('z', c), R, atol=1e-12)
    assert np.isnan(out[1]).all()


def test_ik_setup(tmp_path):
    path = tmp_path / 'setup.xml'
    write_ik_setup(path, IKSetup('subject.osim', 'trial.trc', 'ik.mot', (0.0, 2.0)))
    tool = ET.parse(path).getroot().find('InverseKinematicsTool')
    assert tool.find('model_file').text == 'subject.osim'
    assert tool.find('marker_file').text == 'trial.trc'
    assert _vec(tool.find('time_range').text).tolist() == [0.0, 2.0]
    assert float(tool.find('accuracy').text) == 1e-8
    tasks = {t.get('name'): (t.find('apply').text, float(t.find('weight').text))
             for t in tool.find('IKTaskSet/objects')}
    assert set(tasks) == set(LANDMARKS)
    assert tasks['BTx'] == tasks['BTy'] == ('false', 0.0) and tasks['Tip2'] == ('true', 1.0)


# ----------------------------------------------------------------------- tool, bad input

def test_tool_writes_model_and_setup(cals, tmp_path, capsys):
    cal_path = tmp_path / 'calib.yaml'
    save_calibration(cals['left'], cal_path)
    out = tmp_path / 'model' / 'subject.osim'
    out.parent.mkdir()
    setup = tmp_path / 'setup.xml'
    assert cli.main(['opensim', '--calibration', str(cal_path), '--output', str(out),
                     '--ik-setup', str(setup), '--trc', str(tmp_path / 'd2.trc')]) == 0
    assert 'wrote' in capsys.readouterr().out
    text = out.read_text()
    assert text == osim_model(cals['left'], source=str(cal_path)).text
    assert 'lh_index_mcp_flex' in text
    tool = ET.parse(setup).getroot().find('InverseKinematicsTool')
    assert tool.find('model_file').text == os.path.join('model', 'subject.osim')
    assert tool.find('output_motion_file').text == os.path.join('model', 'subject_ik.mot')


def test_older_schema_is_refused_without_overwriting(cals, tmp_path, capsys):
    path = tmp_path / 'v1.yaml'
    save_calibration(cals['right'], path)
    data = yaml.safe_load(path.read_text())
    data['schema_version'] = 1
    del data['identification']
    path.write_text(yaml.safe_dump(data))
    out = tmp_path / 'subject.osim'
    out.write_text('previous model')
    assert cli.main(['opensim', '--calibration', str(path), '--output', str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1
    assert 'schema 1 is older than schema 2' in err and str(path) in err
    assert out.read_text() == 'previous model'
    assert sorted(os.listdir(tmp_path)) == ['subject.osim', 'v1.yaml']   # no temporary left
    # A broken field of a current file: one line, the output untouched too.
    data['schema_version'] = 2
    data['digits']['index']['bone_lengths'] = [0.04, -0.02, 0.02]
    path.write_text(yaml.safe_dump(data))
    assert cli.main(['opensim', '--calibration', str(path), '--output', str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and 'digits.index.bone_lengths' in err
    assert out.read_text() == 'previous model'


def test_bad_motion_input_leaves_files(cals, tmp_path):
    trial, markers = _trial()
    trc, mot = tmp_path / 'a.trc', tmp_path / 'a.mot'
    trc.write_text('previous')
    mot.write_text('previous')
    with pytest.raises(ValueError, match='positions must have shape'):
        write_trc(trc, MarkerTrajectories(trial.time, markers[:, :24]))
    with pytest.raises(ValueError, match='units'):
        write_trc(trc, MarkerTrajectories(trial.time, markers), units='cm')
    with pytest.raises(ValueError, match='strictly increasing'):
        write_mot(mot, JointMotion(trial.time[::-1], np.zeros((len(trial.time), 26))))
    with pytest.raises(ValueError, match='q must have shape'):
        write_mot(mot, JointMotion(trial.time, np.zeros((len(trial.time), 25))))
    assert trc.read_text() == mot.read_text() == 'previous'
    with pytest.raises(FileNotFoundError):
        write_osim(tmp_path / 'missing' / 'x.osim', osim_model(cals['right']))
