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
"""URDF generation: structure, FK against the model, S1 posture, limits, rviz config, tool."""

import copy
import io
import os
from pathlib import Path
import shutil
import subprocess

from hand_kinematics.identification import default_calibration, identify
from hand_kinematics.kinematics.frames import bh_from_markers
from hand_kinematics.model.names import CORS, DIGITS, JOINTS, prefixed_joint_names
from hand_kinematics.pipeline import model_forward
from hand_kinematics.simulator import simulate
from hand_kinematics.tools import cli
from hand_kinematics.urdf import (
    bone_link_name, joint_limits, urdf_from_calibration, write_urdf)
from lxml import etree
import numpy as np
import pytest
import yaml

REPO = Path(__file__).resolve().parent.parent
SIDES = ('right', 'left')
PREFIX = {'right': 'rh_', 'left': 'lh_'}

#: Tolerances of the FK comparison against pipeline.model_forward.
POSITION_TOL = 1e-6       # m
ORIENTATION_TOL = 1e-6    # max abs difference of rotation-matrix entries
#: Default hand at q = 0 against the simulator's S1 truth CoRs in {BH}.
S1_TOL = 1e-3             # m


def _load(text):
    import yourdfpy
    return yourdfpy.URDF.load(io.BytesIO(text.encode('utf-8')), build_scene_graph=True,
                              load_meshes=False)


@pytest.fixture(scope='module')
def identified():
    """Calibrations identified from a simulated S1 trial, per side (seeded, noise-free)."""
    out = {}
    for side in SIDES:
        trial = simulate('S1', side=side, duration=0.2, rate=20.0, seed=11)
        out[side] = identify(trial.markers, trial.hand_length, side, offsets=trial.offsets)
    return out


@pytest.fixture(scope='module')
def texts(identified):
    return {side: urdf_from_calibration(identified[side]) for side in SIDES}


@pytest.mark.parametrize('side', SIDES)
def test_parses_and_lints(side, texts, tmp_path):
    urdf = _load(texts[side])
    assert urdf.base_link == PREFIX[side] + 'bh'
    assert urdf.validate()
    if shutil.which('xmllint'):
        path = tmp_path / 'hand.urdf'
        path.write_text(texts[side], encoding='utf-8')
        res = subprocess.run(['xmllint', '--noout', str(path)], capture_output=True)
        assert res.returncode == 0, res.stderr.decode()


@pytest.mark.parametrize('side', SIDES)
@pytest.mark.parametrize('prefix', [None, 'subject7_', '', 'hand/'])
def test_movable_joints_are_the_joint_state_names(side, prefix, identified):
    urdf = _load(urdf_from_calibration(identified[side], prefix=prefix))
    p = PREFIX[side] if prefix is None else prefix
    revolute = {j.name for j in urdf.robot.joints if j.type == 'revolute'}
    movable = {j.name for j in urdf.robot.joints if j.type != 'fixed'}
    assert revolute == movable == set(prefixed_joint_names(p))
    links = {link.name for link in urdf.robot.links}
    assert {p + 'bh', p + 'bt'} <= links
    assert {bone_link_name(c, p) for c in CORS} <= links
    assert not [name for name in links if 'cor_' in name]  # the node's TF frames
    assert {f'{p}{d}_tip' for d in DIGITS} <= links


def test_rejects_bad_prefix(identified):
    with pytest.raises(ValueError, match='prefix'):
        urdf_from_calibration(identified['right'], prefix='a b')


def _tilted(cal):
    """Return a copy of ``cal`` with tilted joint axes (as identified from motion)."""
    import copy
    out = copy.deepcopy(cal)
    rng = np.random.default_rng(7)
    for dc in out.digits.values():
        n = len(dc.skeletal_theta_offset)
        dc.axis_tilts = rng.normal(0.0, 0.08, (n, 2))
        dc.axis_tilt_reference = dc.skeletal_theta_offset + rng.normal(0.0, 0.1, n)
    return out


@pytest.mark.parametrize('side', SIDES)
@pytest.mark.parametrize('tilted', [False, True])
def test_fk_equals_model_forward(side, tilted, identified, texts):
    cal = _tilted(identified[side]) if tilted else identified[side]
    urdf = _load(urdf_from_calibration(cal) if tilted else texts[side])
    p = PREFIX[side]
    limits = joint_limits()
    rng = np.random.default_rng(20260)
    lo = np.array([limits[j][0] for j in JOINTS])
    hi = np.array([limits[j][1] for j in JOINTS])
    worst_p = worst_r = 0.0
    for q in rng.uniform(lo, hi, size=(20, len(JOINTS))):
        urdf.update_cfg({p + j: v for j, v in zip(JOINTS, q)})
        cors, tips, cor2bh, _ = model_forward(cal, q)
        for c, name in enumerate(CORS):
            T = urdf.get_transform(bone_link_name(name, p), p + 'bh')
            assert abs(np.linalg.det(T[:3, :3]) - 1.0) < 1e-9
            worst_p = max(worst_p, np.abs(T[:3, 3] - cor2bh[0, c, :3, 3]).max())
            worst_p = max(worst_p, np.abs(T[:3, 3] - cors[0, c]).max())
            worst_r = max(worst_r, np.abs(T[:3, :3] - cor2bh[0, c, :3, :3]).max())
        for d, name in enumerate(DIGITS):
            T = urdf.get_transform(f'{p}{name}_tip', p + 'bh')
            worst_p = max(worst_p, np.abs(T[:3, 3] - tips[0, d]).max())
    assert worst_p < POSITION_TOL
    assert worst_r < ORIENTATION_TOL
    T = urdf.get_transform(p + 'bt', p + 'bh')
    np.testing.assert_allclose(T, cal.bt2bh, atol=1e-9)


@pytest.mark.parametrize('side', SIDES)
def test_default_hand_at_zero_is_the_simulated_s1(side):
    urdf = _load(urdf_from_calibration(default_calibration(side=side)))
    p = PREFIX[side]
    urdf.update_cfg(np.zeros(len(JOINTS)))
    trial = simulate('S1', side=side, duration=0.1, rate=10.0, seed=5)
    bh2w, ok = bh_from_markers(trial.markers)
    assert ok.all()
    R, o = bh2w[0, :3, :3], bh2w[0, :3, 3]
    truth = (trial.cors[0] - o) @ R
    got = np.array([urdf.get_transform(bone_link_name(c, p), p + 'bh')[:3, 3] for c in CORS])
    assert np.linalg.norm(got - truth, axis=1).max() < S1_TOL


def test_limits_contain_zero_and_are_ordered(texts):
    names = set()
    for side in SIDES:
        root = etree.fromstring(texts[side].encode('utf-8'))
        for joint in root.iter('joint'):
            if joint.get('type') != 'revolute':
                continue
            names.add(joint.get('name')[3:])
            limit = joint.find('limit')
            lower, upper = float(limit.get('lower')), float(limit.get('upper'))
            assert lower < 0.0 < upper, joint.get('name')
            assert upper - lower < 2 * np.pi
            assert joint.find('axis').get('xyz') == '0 0 1'
    assert names == set(JOINTS)
    for name, (lower, upper) in joint_limits().items():
        assert lower < 0.0 < upper, name


def test_passive_joint_is_marked(texts):
    for side in SIDES:
        root = etree.fromstring(texts[side].encode('utf-8'))
        joint = root.find(f"joint[@name='{PREFIX[side]}thumb_ip_pron']")
        assert joint is not None
        comments = []
        node = joint.getprevious()
        while node is not None and node.tag is etree.Comment:
            comments.append(node.text)
            node = node.getprevious()
        assert any('PASSIVE' in c for c in comments)
        others = [c for c in root.iter(etree.Comment) if 'PASSIVE' in c.text]
        assert len(others) == 1


def test_non_constant_offset_uses_d_at_zero(identified):
    cal = copy.deepcopy(identified['right'])
    coeffs = [0.002, -0.001, 0.0005]  # d(q) = 2 mm q^2 - 1 mm q + 0.5 mm
    cal.digits['index'].d_poly[1] = list(coeffs)
    text = urdf_from_calibration(cal)
    assert 'largest |d(q) - d(0)|' in text
    urdf = _load(text)
    urdf.update_cfg(np.zeros(len(JOINTS)))
    cors, _, _, _ = model_forward(cal, np.zeros(len(JOINTS)))
    c = CORS.index('index_dip')
    got = urdf.get_transform('rh_index_dp', 'rh_bh')[:3, 3]
    np.testing.assert_allclose(got, cors[0, c], atol=POSITION_TOL)


def test_write_urdf_is_atomic(tmp_path, texts):
    path = tmp_path / 'hand.urdf'
    write_urdf(path, texts['right'])
    assert path.read_text(encoding='utf-8') == texts['right']
    assert os.listdir(tmp_path) == ['hand.urdf']
    with pytest.raises(FileNotFoundError):
        write_urdf(tmp_path / 'missing' / 'hand.urdf', texts['right'])


def test_checked_in_default_urdfs_are_current():
    for side in SIDES:
        path = REPO / 'urdf' / f'hand_{side}.urdf'
        shipped = _load(path.read_text(encoding='utf-8'))
        fresh = _load(urdf_from_calibration(default_calibration(side=side)))
        p = PREFIX[side]
        assert set(shipped.actuated_joint_names) == set(prefixed_joint_names(p))
        q = np.random.default_rng(3).uniform(-0.3, 0.3, len(JOINTS))
        for urdf in (shipped, fresh):
            urdf.update_cfg({p + j: v for j, v in zip(JOINTS, q)})
        for link in fresh.link_map:
            a = shipped.get_transform(link, p + 'bh')
            b = fresh.get_transform(link, p + 'bh')
            assert np.abs(a - b).max() < 1e-6, (
                f'{path} is out of date; regenerate: hand_kinematics_tool urdf --side {side} '
                f'--output urdf/hand_{side}.urdf')


def _walk(node, key=None):
    if isinstance(node, dict):
        for k, v in node.items():
            yield k, v
            yield from _walk(v, k)
    elif isinstance(node, list):
        for v in node:
            yield from _walk(v, key)


def test_rviz_config_names_existing_frames_and_topics():
    data = yaml.safe_load((REPO / 'config' / 'hand_kinematics.rviz').read_text())
    assert {'Panels', 'Visualization Manager'} <= set(data)
    manager = data['Visualization Manager']
    assert manager['Global Options']['Fixed Frame'] == 'mocap'
    displays = {d['Class']: d for d in manager['Displays']}
    assert {'rviz_default_plugins/RobotModel', 'rviz_default_plugins/TF',
            'rviz_default_plugins/MarkerArray'} <= set(displays)
    links = set(_load((REPO / 'urdf' / 'hand_right.urdf').read_text()).link_map)
    tf_frames = set(displays['rviz_default_plugins/TF']['Frames']) - {'All Enabled'}
    assert {'rh_bh', 'rh_bt'} | {f'rh_cor_{c}' for c in CORS} == tf_frames
    frames = tf_frames | {v for k, v in _walk(manager) if k in ('Target Frame', 'Fixed Frame')}
    # The node broadcasts mocap -> rh_bh -> rh_cor_* and rh_bh -> rh_bt (hand_kinematics.ros).
    node_frames = {'mocap', 'rh_bh', 'rh_bt'} | {f'rh_cor_{c}' for c in CORS}
    assert frames <= links | node_frames
    assert {'rh_bh', 'rh_bt'} <= links
    topics = {v['Value'] for k, v in _walk(manager)
              if k in ('Topic', 'Description Topic') and isinstance(v, dict)}
    assert topics == {'/robot_description', '/hand_kinematics_node/markers_estimated'}
    assert (displays['rviz_default_plugins/RobotModel']['Description Topic']['Value']
            == '/robot_description')
    assert (displays['rviz_default_plugins/MarkerArray']['Topic']['Value']
            == '/hand_kinematics_node/markers_estimated')


def test_tool_urdf(tmp_path, capsys):
    out = tmp_path / 'left.urdf'
    assert cli.main(['urdf', '--hand-length', '0.2', '--side', 'left', '--output',
                     str(out)]) == 0
    urdf = _load(out.read_text())
    assert set(urdf.actuated_joint_names) == set(prefixed_joint_names('lh_'))
    assert cli.main(['urdf', '--prefix', 'x_', '-o', str(tmp_path / 'r.urdf')]) == 0
    assert 'x_index_pip_flex' in (tmp_path / 'r.urdf').read_text()
    assert cli.main(['urdf', '--hand-length', '184', '-o', str(tmp_path / 'mm.urdf')]) == 2
    assert 'millimetres' in capsys.readouterr().err
    assert cli.main(['urdf', '--calibration', str(tmp_path / 'none.yaml'),
                     '-o', str(tmp_path / 'n.urdf')]) == 2


@pytest.mark.parametrize('side', SIDES)
def test_every_moving_link_has_mass_and_inertia(side, texts):
    # Simulators (MuJoCo, Gazebo, Isaac) refuse a moving body without mass and inertia.
    import xml.etree.ElementTree as ET
    root = ET.fromstring(texts[side])
    links = {link.get('name'): link for link in root.findall('link')}
    moving = [j.find('child').get('link') for j in root.findall('joint')
              if j.get('type') in ('revolute', 'prismatic', 'continuous')]
    assert moving
    for name in moving:
        inertial = links[name].find('inertial')
        assert inertial is not None, f'{name} has no <inertial>'
        assert float(inertial.find('mass').get('value')) > 0.0, name
        inertia = inertial.find('inertia')
        assert min(float(inertia.get(k)) for k in ('ixx', 'iyy', 'izz')) > 0.0, name
