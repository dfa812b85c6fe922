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
"""Message <-> array conversions of the node (no DDS): labels, units, quaternions, JointState."""

from pathlib import Path

from hand_kinematics.identification import identify_reference
from hand_kinematics.model.names import CORS, JOINTS, LANDMARKS, prefixed_joint_names
from hand_kinematics.pipeline import HandPipeline
from hand_kinematics.ros import conversions as cv
from hand_kinematics.ros.marker_reader import parsed_from_msg, ParsedMarkers
from hand_kinematics.ros.node import PARAMETERS
from hand_kinematics.simulator import simulate
import numpy as np
import pytest
from scipy.spatial.transform import Rotation
import yaml


def parsed(labels, positions, frame_id='mocap', frame_ids=None, field='ns'):
    """Build a ParsedMarkers record: ``labels`` in ``field``, the other label field empty."""
    labels = list(labels)
    empty = [''] * len(labels)
    return ParsedMarkers(
        3, 500, frame_id, labels if field == 'ns' else empty,
        labels if field == 'text' else empty, np.asarray(positions, dtype=float).reshape(-1, 3),
        list(frame_ids) if frame_ids is not None else [frame_id] * len(labels))


@pytest.fixture(scope='module')
def frame():
    """Return the first noise-free S1 marker set of a right hand, shape (25, 3)."""
    return simulate('S1', duration=0.1, seed=7).markers[0]


@pytest.fixture(scope='module')
def d2_result():
    """Identify on S1, then process a short D2 trial; return (trial, result)."""
    s1 = simulate('S1', duration=0.5, seed=11)
    cal = identify_reference(s1.markers, s1.hand_length, 'right')
    d2 = simulate('D2', duration=1.0, seed=11)
    return d2, HandPipeline(cal).process(d2.markers)


def test_canonical_labels_in_ns_and_text(frame):
    for field in ('ns', 'text'):
        markers, report = cv.markers_from_parsed(parsed(LANDMARKS, frame, field=field),
                                                 label_source=field)
        np.testing.assert_array_equal(markers, frame)
        assert not report.label_problems and report.missing == []
    # Labels in ns but label_source='text': nothing is found, everything reported missing.
    markers, report = cv.markers_from_parsed(parsed(LANDMARKS, frame), label_source='text')
    assert np.isnan(markers).all()
    assert report.missing == list(LANDMARKS)


def test_prefix_and_map(frame):
    labels = ['RHand:' + n for n in LANDMARKS]
    labels[LANDMARKS.index('Tip2')] = 'RHand:IndexTip'
    labels[LANDMARKS.index('BH0')] = 'HandOrigin'   # mapped by its full label
    order = np.random.default_rng(0).permutation(len(labels))  # message order is irrelevant
    msg = parsed([labels[i] for i in order], frame[order])
    markers, report = cv.markers_from_parsed(
        msg, 'ns', label_map=['IndexTip=Tip2', 'HandOrigin = BH0'], label_prefix='RHand:')
    np.testing.assert_array_equal(markers, frame)
    assert not report.label_problems


def test_unknown_duplicate_nonfinite_reported(frame):
    labels = list(LANDMARKS) + ['Wand1', 'PIP3']    # unknown, and PIP3 a second time
    positions = np.vstack([frame, [[0.0, 0.0, 0.0], [9.0, 9.0, 9.0]]])
    positions[LANDMARKS.index('DIP4')] = np.nan
    positions[LANDMARKS.index('Tip5'), 1] = np.inf
    markers, report = cv.markers_from_parsed(parsed(labels, positions))
    assert report.unknown == ['Wand1']
    assert report.duplicates == ['PIP3']
    assert sorted(report.nonfinite) == ['DIP4', 'Tip5']
    assert sorted(report.missing) == ['DIP4', 'PIP3', 'Tip5']
    for name in ('PIP3', 'DIP4', 'Tip5'):
        assert np.isnan(markers[LANDMARKS.index(name)]).all()
    keep = [i for i, n in enumerate(LANDMARKS) if n not in ('PIP3', 'DIP4', 'Tip5')]
    np.testing.assert_array_equal(markers[keep], frame[keep])
    assert report.label_problems


def test_other_frame_dropped(frame):
    frame_ids = ['mocap'] * len(LANDMARKS)
    frame_ids[LANDMARKS.index('MCP2')] = 'camera'
    markers, report = cv.markers_from_parsed(parsed(LANDMARKS, frame, frame_ids=frame_ids))
    assert report.other_frame == ['MCP2'] and report.missing == ['MCP2']
    assert np.isnan(markers[LANDMARKS.index('MCP2')]).all()


def test_unit_scale_and_out_buffer(frame):
    out = np.zeros((25, 3))
    markers, _ = cv.markers_from_parsed(parsed(LANDMARKS, frame * 1000.0), unit_scale=0.001,
                                        out=out)
    assert markers is out
    np.testing.assert_allclose(markers, frame, atol=1e-12)


def test_from_deserialised_message(frame):
    msg = cv.marker_array_from_positions(frame, LANDMARKS, (5, 20), 'world', 'text')
    markers, report = cv.markers_from_parsed(parsed_from_msg(msg), 'text')
    np.testing.assert_array_equal(markers, frame)
    assert not report.missing


@pytest.mark.parametrize('entries', [['Tip2'], ['a='], ['a=NoSuchLabel'], ['a=BH0', 'a=BHx']])
def test_bad_label_map(entries):
    with pytest.raises(ValueError):
        cv.parse_label_map(entries)


def test_quaternion_order_against_scipy():
    rotations = Rotation.random(500, random_state=np.random.default_rng(3))
    # Include the near-180-degree cases where a naive formula loses precision.
    flips = Rotation.from_rotvec(np.pi * np.eye(3) * (1 - 1e-9))
    rotations = Rotation.concatenate([rotations, flips, Rotation.identity()])
    ours = cv.quaternions_from_matrices(rotations.as_matrix())
    ref = rotations.as_quat()  # scipy order: (x, y, z, w)
    ref[ref[:, 3] < 0] *= -1.0
    sign = np.sign(np.sum(ours * ref, axis=1))
    np.testing.assert_allclose(ours, ref * sign[:, None], atol=1e-9)
    assert (ours[:, 3] >= 0).all()
    q = cv.quaternion_from_matrix(Rotation.from_euler('z', 90, degrees=True).as_matrix())
    np.testing.assert_allclose(q, (0.0, 0.0, np.sqrt(0.5), np.sqrt(0.5)), atol=1e-12)


def test_transform_message_uses_xyzw():
    T = np.eye(4)
    T[:3, :3] = Rotation.from_euler('x', 60, degrees=True).as_matrix()
    T[:3, 3] = (0.1, 0.2, 0.3)
    msg = cv.transform_from_matrix(T, (1, 2), 'mocap', 'rh_bh')
    r = msg.transform.rotation
    np.testing.assert_allclose([r.x, r.y, r.z, r.w],
                               Rotation.from_matrix(T[:3, :3]).as_quat(), atol=1e-12)
    assert (msg.header.stamp.sec, msg.header.stamp.nanosec) == (1, 2)
    assert (msg.header.frame_id, msg.child_frame_id) == ('mocap', 'rh_bh')


def test_joint_state_all_digits(d2_result):
    _, result = d2_result
    msg = cv.joint_state_from_result(result, (4, 5), 'rh_', index=10)
    assert list(msg.name) == list(prefixed_joint_names('rh_'))
    np.testing.assert_allclose(msg.position, result.q[10])
    assert (msg.header.stamp.sec, msg.header.stamp.nanosec) == (4, 5)
    assert msg.header.frame_id == '' and not msg.velocity and not msg.effort


def test_joint_state_omits_invalid_digit_and_has_no_nan():
    s1 = simulate('S1', duration=0.3, seed=2)
    cal = identify_reference(s1.markers, s1.hand_length, 'right')
    frame = simulate('D2', duration=0.5, seed=2).markers[20].copy()
    frame[LANDMARKS.index('DIP3')] = np.nan  # middle finger invalid
    result = HandPipeline(cal).process(frame)
    msg = cv.joint_state_from_result(result, (0, 0), 'rh_')
    assert not any('middle' in n for n in msg.name)
    expected = [p + n for p, n in zip(['rh_'] * 26, JOINTS) if not n.startswith('middle')]
    assert list(msg.name) == expected
    assert np.isfinite(msg.position).all()
    # No valid digit at all (BH cluster gone): no message.
    frame[LANDMARKS.index('BH0')] = np.nan
    assert cv.joint_state_from_result(HandPipeline(cal).process(frame), (0, 0), 'rh_') is None


def test_transforms_compose_to_cors(d2_result):
    trial, result = d2_result
    i = 30
    tfs = cv.transforms_from_result(result, (1, 0), 'mocap', 'rh_', index=i)
    assert (tfs[0].header.frame_id, tfs[0].child_frame_id) == ('mocap', 'rh_bh')
    assert [t.child_frame_id for t in tfs[1:]] == [f'rh_cor_{c}' for c in CORS]
    assert all(t.header.frame_id == 'rh_bh' for t in tfs[1:])

    def matrix(t):
        T = np.eye(4)
        r, p = t.transform.rotation, t.transform.translation
        T[:3, :3] = Rotation.from_quat([r.x, r.y, r.z, r.w]).as_matrix()
        T[:3, 3] = (p.x, p.y, p.z)
        return T
    w_bh = matrix(tfs[0])
    for k, t in enumerate(tfs[1:]):
        w_cor = w_bh @ matrix(t)
        assert np.linalg.norm(w_cor[:3, 3] - trial.cors[i, k]) < 1e-3
        np.testing.assert_allclose(w_cor[:3, :3], result.bh2w[i, :3, :3]
                                   @ result.cor2bh[i, k, :3, :3], atol=1e-9)


def test_marker_array_namespaces(d2_result, frame):
    trial, result = d2_result
    msg = cv.marker_array_from_result(result, trial.markers[0], (1, 0), 'mocap')
    assert [m.ns for m in msg.markers] == ['measured', 'estimated', 'cors']
    assert [len(m.points) for m in msg.markers] == [25, 20, 15]
    assert len({(m.color.r, m.color.g, m.color.b) for m in msg.markers}) == 3
    assert all(m.header.frame_id == 'mocap' for m in msg.markers)


def test_params_file_matches_declared_defaults():
    path = Path(__file__).resolve().parent.parent / 'config' / 'hand_kinematics.yaml'
    params = yaml.safe_load(path.read_text())['hand_kinematics_node']['ros__parameters']
    declared = {name: default for name, default, _, _ in PARAMETERS}
    assert params == declared
