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
Serialised-message templates (``hand_kinematics.ros.templates``) and the node's fast publish.

The node publishes its JointState and TFMessage as CDR bytes patched into cached templates.
These tests check that those bytes are the ones rclpy's ``serialize_message`` produces for
the equivalent message objects (every byte but alignment padding, which rclpy leaves
uninitialised), that they deserialise to the same fields, and that the node's bytes equal
the messages of ``conversions.joint_state_from_result`` / ``transforms_from_result``.
"""

import random

from geometry_msgs.msg import TransformStamped
from hand_kinematics.calibration import save_calibration
from hand_kinematics.identification import identify_reference
from hand_kinematics.model.names import JOINTS, LANDMARKS, prefixed_joint_names
from hand_kinematics.ros import conversions as cv
from hand_kinematics.ros.templates import JointStateTemplate, TemplateCache, TFMessageTemplate
from hand_kinematics.ros.tf import serialized_sender, StandInTransformBroadcaster
from hand_kinematics.simulator import simulate
import numpy as np
import pytest
import rclpy
from rclpy.context import Context
from rclpy.parameter import Parameter
from rclpy.serialization import deserialize_message, serialize_message
from sensor_msgs.msg import JointState
from tf2_msgs.msg import TFMessage

_ALPHABET = 'abcXYZ019_:/- .' + 'äöüßé' + 'λΩж' + '漢字' + '🖐'


def _name(rng, max_len=20):
    if rng.random() < 0.1:
        return ''
    return ''.join(rng.choice(_ALPHABET) for _ in range(rng.randrange(1, max_len)))


def _stamp(rng):
    return rng.randrange(-2**31, 2**31), rng.randrange(0, 2**32)


def _value(rng):
    r = rng.random()
    if r < 0.05:
        return -0.0
    if r < 0.1:
        return rng.choice([0.0, 1e300, -5e-324, float('inf'), -float('inf')])
    return rng.uniform(-10.0, 10.0)


def _assert_bytes_match(data, expected, padding):
    """Assert equal length and equal bytes everywhere except at the padding offsets."""
    assert isinstance(data, bytes)
    assert len(data) == len(expected)
    got = np.frombuffer(data, dtype=np.uint8).copy()
    want = np.frombuffer(expected, dtype=np.uint8).copy()
    assert (got[padding] == 0).all()
    got[padding] = want[padding] = 0
    assert np.array_equal(got, want)


def test_joint_state_template_matches_rclpy():
    rng = random.Random(20260701)
    for _ in range(200):
        names = [_name(rng) for _ in range(rng.randrange(0, 30))]
        template = JointStateTemplate(names)
        for _ in range(3):
            (sec, nanosec), positions = _stamp(rng), [_value(rng) for _ in names]
            data = template.fill(sec, nanosec, np.array(positions))
            msg = JointState(name=names, position=positions)
            msg.header.stamp.sec, msg.header.stamp.nanosec = sec, nanosec
            _assert_bytes_match(data, serialize_message(msg), template.padding)
            assert deserialize_message(data, JointState) == msg


def test_tf_message_template_matches_rclpy():
    rng = random.Random(20260702)
    for _ in range(150):
        frames = [(_name(rng), _name(rng)) for _ in range(rng.randrange(1, 18))]
        template = TFMessageTemplate(frames)
        assert template.frames == tuple(frames)
        for _ in range(3):
            (sec, nanosec) = _stamp(rng)
            poses = np.array([[_value(rng) for _ in range(7)] for _ in frames])
            data = template.fill(sec, nanosec, poses)
            msg = TFMessage()
            for (parent, child), pose in zip(frames, poses):
                t = TransformStamped()
                t.header.stamp.sec, t.header.stamp.nanosec = sec, nanosec
                t.header.frame_id, t.child_frame_id = parent, child
                tr, rot = t.transform.translation, t.transform.rotation
                tr.x, tr.y, tr.z, rot.x, rot.y, rot.z, rot.w = pose.tolist()
                msg.transforms.append(t)
            _assert_bytes_match(data, serialize_message(msg), template.padding)
            assert deserialize_message(data, TFMessage) == msg


def test_template_fill_returns_independent_bytes():
    template = JointStateTemplate(['a', 'b'])
    first = template.fill(1, 2, np.array([0.5, 0.25]))
    second = template.fill(3, 4, np.array([-1.0, 2.0]))
    assert deserialize_message(first, JointState).position.tolist() == [0.5, 0.25]
    assert deserialize_message(second, JointState).header.stamp.sec == 3


def test_tf_template_needs_a_transform():
    with pytest.raises(ValueError):
        TFMessageTemplate([])


def test_template_cache_is_bounded():
    made = []
    cache = TemplateCache(lambda key: made.append(key) or key * 2, max_size=4)
    assert [cache(k) for k in (1, 2, 1, 3)] == [2, 4, 2, 6]
    assert made == [1, 2, 3] and len(cache) == 3
    for k in range(10, 20):
        cache(k)
    assert len(cache) <= 4


class _FakeTf2RosBroadcaster:
    """Shaped like tf2_ros.TransformBroadcaster: its /tf publisher is ``pub_tf``."""

    def __init__(self, node):
        self.pub_tf = node.create_publisher(TFMessage, '/tf', 10)


@pytest.fixture()
def ros_context():
    context = Context()
    rclpy.init(context=context)
    yield context
    rclpy.try_shutdown(context=context)


def test_serialized_sender(ros_context):
    node = rclpy.create_node('fast_publish_sender', context=ros_context)
    try:
        stand_in = StandInTransformBroadcaster(node)
        assert serialized_sender(stand_in) == stand_in.send_serialized
        fake = _FakeTf2RosBroadcaster(node)
        assert serialized_sender(fake) == fake.pub_tf.publish
        assert serialized_sender(object()) is None
        stand_in.send_serialized(TFMessageTemplate([('a', 'b')]).fill(1, 2, np.zeros((1, 7))))
    finally:
        node.destroy_node()


class _Capture:
    def __init__(self):
        self.sent = []

    def publish(self, data):
        self.sent.append(data)


def _frames(seed):
    """Yield (markers, stamp, frame_id): D2 frames with missing markers, frame changes."""
    rng = np.random.default_rng(seed)
    trial = simulate('D2', duration=0.6, rate=100.0, noise=0.0005, seed=seed)
    for k, markers in enumerate(trial.markers):
        markers = markers.copy()
        if k % 3 == 1:
            markers[rng.integers(6, len(LANDMARKS), size=rng.integers(1, 6))] = np.nan
        frame_id = 'mocap' if k < 30 else ('wörld' if k < 45 else 'mocap2')
        yield markers, (int(rng.integers(0, 2**31)), int(rng.integers(0, 10**9))), frame_id


@pytest.mark.parametrize('prefix', ['', 'my/hand_'])
def test_node_fast_publish_equals_message_path(ros_context, tmp_path, prefix):
    """The node's published bytes are the messages of the conversions' message path."""
    from hand_kinematics.ros.node import HandKinematicsNode
    s1 = simulate('S1', duration=0.5, seed=11)
    path = tmp_path / 'calibration.yaml'
    save_calibration(identify_reference(s1.markers, s1.hand_length, 'right'), str(path))
    node = HandKinematicsNode(context=ros_context, parameter_overrides=[
        Parameter('calibration_file', value=str(path)), Parameter('prefix', value=prefix),
        Parameter('publish_markers_estimated', value=False)])
    try:
        joints, tf = _Capture(), _Capture()
        publisher = node._publisher
        publisher._joints = joints
        publisher._tf_send_serialized = tf.publish
        pipeline = node._model.pipeline
        active = prefix or 'rh_'
        assert publisher.prefix == active
        names = prefixed_joint_names(active)
        partial = 0
        for markers, stamp, frame_id in _frames(3):
            n_joints, n_tf = len(joints.sent), len(tf.sent)
            node.on_frame(markers, stamp, 0.0, frame_id)
            result = pipeline.process(markers[None])
            expected = cv.joint_state_from_result(result, stamp, active, names=names)
            if expected is None:
                assert len(joints.sent) == n_joints
            else:
                assert deserialize_message(joints.sent[-1], JointState) == expected
                assert len(joints.sent[-1]) == len(serialize_message(expected))
                partial += len(expected.name) < len(JOINTS)
            if not result.bh_valid[0]:
                assert len(tf.sent) == n_tf
                continue
            transforms = cv.transforms_from_result(result, stamp, frame_id, active,
                                                   cor2bh=publisher.model_frames(result))
            expected_tf = TFMessage(transforms=transforms)
            assert deserialize_message(tf.sent[-1], TFMessage) == expected_tf
            assert len(tf.sent[-1]) == len(serialize_message(expected_tf))
        assert partial > 0  # some frames had invalid digits
    finally:
        node.destroy_node()


@pytest.mark.parametrize('side', ['right', 'left'])
def test_tf_cor_frames_equal_model_forward(ros_context, tmp_path, side):
    """The publisher's TF CoR frames (the URDF's joint tree) equal model_forward's, d(0)."""
    from hand_kinematics.pipeline import model_forward
    from hand_kinematics.ros.node import HandKinematicsNode
    from hand_kinematics.urdf import joint_limits
    s1 = simulate('S1', duration=0.5, seed=12, side=side)
    cal = identify_reference(s1.markers, s1.hand_length, side)
    path = tmp_path / 'calibration.yaml'
    save_calibration(cal, str(path))
    node = HandKinematicsNode(context=ros_context, parameter_overrides=[
        Parameter('calibration_file', value=str(path)), Parameter('side', value=side),
        Parameter('publish_markers_estimated', value=False)])
    try:
        publisher = node._publisher
        assert publisher._fk is not None
        limits = joint_limits()
        lo = np.array([limits[j][0] for j in JOINTS])
        hi = np.array([limits[j][1] for j in JOINTS])

        class _Result:
            pass

        for q in np.random.default_rng(3).uniform(lo, hi, (20, len(JOINTS))):
            result = _Result()
            result.q = q[None]
            expected = model_forward(publisher._cal, q[None], constant_offsets=True)[2]
            np.testing.assert_allclose(publisher.model_frames(result), expected, atol=1e-9)
    finally:
        node.destroy_node()
