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
"""The mocap simulator node over real (loopback) DDS, with an in-process executor."""

import time

from hand_kinematics.model import CORS, JOINTS, LANDMARKS
from hand_kinematics.ros.marker_reader import parse_marker_array
from hand_kinematics.ros.simulator_node import MocapSimulatorNode
from hand_kinematics.simulator import random_subject
import numpy as np
import pytest
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, QoSProfile
from sensor_msgs.msg import JointState
from std_msgs.msg import String
from std_srvs.srv import Trigger
from visualization_msgs.msg import Marker, MarkerArray
import yaml

pytestmark = pytest.mark.ros

RATE = 200.0


def _overrides(**values):
    return [Parameter(name, value=value) for name, value in values.items()]


@pytest.fixture
def received(ros_context):
    """Run a short simulated trial and collect what a subscriber in the same process gets."""
    listener = Node('listener', context=ros_context)
    out = {'raw': [], 'msgs': [], 'truth': [], 'phase': []}
    listener.create_subscription(
        MarkerArray, 'markers', lambda b: out['raw'].append((time.monotonic(), b)), 500,
        raw=True)
    listener.create_subscription(MarkerArray, 'markers', out['msgs'].append, 500)
    listener.create_subscription(
        JointState, '/mocap_simulator/truth/joint_states', out['truth'].append, 500)
    latched = QoSProfile(depth=5, durability=DurabilityPolicy.TRANSIENT_LOCAL)
    listener.create_subscription(
        String, '/mocap_simulator/phase', lambda m: out['phase'].append(m.data), latched)
    executor = SingleThreadedExecutor(context=ros_context)
    executor.add_node(listener)
    # Let discovery settle before the simulator starts its thread.
    end = time.monotonic() + 0.3
    while time.monotonic() < end:
        executor.spin_once(timeout_sec=0.05)
    sim = MocapSimulatorNode(context=ros_context, parameter_overrides=_overrides(
        rate=RATE, tasks=['S1', 'D1'], durations=[0.5, 1.0], label_format='RHand:{label}',
        seed=3))
    executor.add_node(sim)
    out['n_frames'] = sim.n_frames
    start = time.monotonic()
    deadline = start + 10.0
    while time.monotonic() < deadline and 'done' not in out['phase']:
        executor.spin_once(timeout_sec=0.05)
    end = time.monotonic() + 0.3  # drain
    while time.monotonic() < end:
        executor.spin_once(timeout_sec=0.05)
    out['elapsed'] = time.monotonic() - start
    executor.shutdown()
    sim.destroy_node()
    listener.destroy_node()
    return out


def test_markers_labels_stamps_truth_and_rate(received):
    n_frames = received['n_frames']
    assert n_frames == round(1.5 * RATE) + 1
    raw = received['raw']
    # Most frames arrive (DDS may drop a few at start-up); generous bound.
    assert len(raw) >= 0.5 * n_frames
    assert len(raw) <= n_frames
    labels = ['RHand:' + label for label in LANDMARKS]
    stamps = []
    for _, buf in raw:
        parsed = parse_marker_array(buf)
        assert parsed.ns == labels and parsed.text == labels
        assert parsed.frame_ids == ['mocap'] * 25
        assert parsed.positions.shape == (25, 3)
        assert np.all(np.isfinite(parsed.positions))
        assert np.all(np.abs(parsed.positions) < 3.0)  # metres, not mm
        stamps.append(parsed.stamp_sec * 1_000_000_000 + parsed.stamp_nanosec)
    assert np.all(np.diff(stamps) > 0), 'stamps must increase strictly'
    # Deserialised messages: one stamp per frame, SPHERE markers of 12 mm, ids = index.
    for msg in received['msgs'][:20]:
        assert len(msg.markers) == 25
        assert len({(m.header.stamp.sec, m.header.stamp.nanosec) for m in msg.markers}) == 1
        assert [m.id for m in msg.markers] == list(range(25))
        assert all(m.type == Marker.SPHERE for m in msg.markers)
        assert all(abs(m.scale.x - 0.012) < 1e-12 for m in msg.markers)
    # Truth: 26 prefixed names, stamped like the markers.
    truth = received['truth']
    assert len(truth) >= 0.5 * n_frames
    assert list(truth[0].name) == ['rh_' + j for j in JOINTS]
    assert len(truth[0].position) == 26
    marker_stamps = set(stamps)
    truth_stamps = {t.header.stamp.sec * 1_000_000_000 + t.header.stamp.nanosec for t in truth}
    assert len(marker_stamps & truth_stamps) >= 0.5 * len(marker_stamps)
    # Phases in order, then done.
    assert received['phase'][-1] == 'done'
    assert [p for p in received['phase'] if p != 'done'][-1] == 'D1'
    # Rate roughly as asked: the 1.5 s trial took between 1.2 s and 6 s.
    receipt = np.array([t for t, _ in raw])
    span = receipt[-1] - receipt[0]
    assert 0.8 * (len(raw) - 1) / RATE < span < 6.0


def test_bad_parameters_rejected(ros_context):
    for bad in ({'rate': 0.0}, {'tasks': ['S9']}, {'label_format': 'RHand'},
                {'hand_length': 183.8}, {'side': 'middle'}, {'durations': [1.0]},
                {'subject': 'person'}):
        with pytest.raises(ValueError, match=next(iter(bad))):
            MocapSimulatorNode(context=ros_context, parameter_overrides=_overrides(**bad))


def test_loop_is_settable_and_trial_parameters_read_only(ros_context):
    sim = MocapSimulatorNode(context=ros_context, parameter_overrides=_overrides(
        tasks=['S1'], durations=[0.2], rate=50.0))
    try:
        assert sim.set_parameters([Parameter('loop', value=True)])[0].successful
        assert not sim.set_parameters([Parameter('rate', value=10.0)])[0].successful
        assert sim.get_parameter('rate').value == 50.0
        descriptor = sim.describe_parameter('noise')
        assert '(m)' in descriptor.description
        assert descriptor.floating_point_range[0].to_value == pytest.approx(0.01)
    finally:
        sim.destroy_node()


def _spin(executor, seconds, until=None):
    end = time.monotonic() + seconds
    while time.monotonic() < end and not (until and until()):
        executor.spin_once(timeout_sec=0.02)


def test_random_subject_truth_and_hold_until_advance(ros_context):
    """A random subject's truth topics; HOLD repeats S1 until ~/advance, then the trial goes on."""
    listener = Node('listener', context=ros_context)
    out = {'markers': [], 'cors': [], 'phase': [], 'subject': []}
    listener.create_subscription(
        MarkerArray, 'markers', lambda b: out['markers'].append(parse_marker_array(b)), 500,
        raw=True)
    listener.create_subscription(
        MarkerArray, '/mocap_simulator/truth/cors',
        lambda b: out['cors'].append(parse_marker_array(b)), 500, raw=True)
    latched = QoSProfile(depth=5, durability=DurabilityPolicy.TRANSIENT_LOCAL)
    listener.create_subscription(
        String, '/mocap_simulator/phase', lambda m: out['phase'].append(m.data), latched)
    listener.create_subscription(
        String, '/mocap_simulator/truth/subject', lambda m: out['subject'].append(m.data),
        latched)
    advance = listener.create_client(Trigger, '/mocap_simulator/advance')
    executor = SingleThreadedExecutor(context=ros_context)
    executor.add_node(listener)
    _spin(executor, 0.3)
    sim = MocapSimulatorNode(context=ros_context, parameter_overrides=_overrides(
        rate=RATE, tasks=['S1', 'HOLD', 'D1'], durations=[0.2, 0.2, 0.5], noise=0.0,
        subject='random', subject_seed=4, bone_sd=0.06, wait_for_subscribers=1))
    executor.add_node(sim)

    def call_advance():
        future = advance.call_async(Trigger.Request())
        executor.spin_until_future_complete(future, timeout_sec=5.0)
        return future.result()

    try:
        assert advance.wait_for_service(timeout_sec=5.0)
        _spin(executor, 10.0, until=lambda: 'HOLD' in out['phase'])
        assert out['phase'] == ['S1', 'HOLD']
        n_held = len(out['markers'])
        # Held well beyond its least duration (0.2 s): frames keep coming, the phase stays.
        _spin(executor, 0.8)
        assert out['phase'] == ['S1', 'HOLD']
        assert len(out['markers']) - n_held > 0.5 * 0.8 * RATE
        held = np.array([m.positions for m in out['markers'][n_held:]])
        assert np.ptp(held, axis=0).max() < 1e-12, 'a held frame repeats S1 (noise 0)'
        answer = call_advance()
        assert answer.success and 'D1 follows' in answer.message, answer.message
        assert not call_advance().success  # released already (or D1 started)
        _spin(executor, 10.0, until=lambda: 'done' in out['phase'])
        _spin(executor, 0.2)
        assert out['phase'] == ['S1', 'HOLD', 'D1', 'done']
        answer = call_advance()
        assert not answer.success and 'not holding' in answer.message, answer.message
    finally:
        executor.shutdown()
        sim.destroy_node()
        listener.destroy_node()

    # ~/truth/subject: the random subject's parameters.
    truth = yaml.safe_load(out['subject'][0])
    subject = random_subject(4, hand_length=0.1838, bone_sd=0.06)
    assert truth['subject'] == 'random' and truth['subject_seed'] == 4
    for digit, bones in subject.bone_lengths.items():
        for bone, length in bones.items():
            assert truth['bone_lengths'][digit][bone] == pytest.approx(length, abs=1e-12)
    assert truth['offsets'] == pytest.approx(dict(subject.offsets), abs=1e-12)
    # ~/truth/cors: the 15 true CoRs with the markers' stamps; a marker sits ||h|| from its CoR.
    stamps = {(m.stamp_sec, m.stamp_nanosec): m for m in out['markers']}
    matched = [(stamps[(c.stamp_sec, c.stamp_nanosec)], c) for c in out['cors']
               if (c.stamp_sec, c.stamp_nanosec) in stamps]
    assert len(matched) >= 0.5 * len(out['cors']) > 0
    for markers, cors in matched[::20]:
        assert cors.ns == list(CORS)
        for cor, landmark in (('index_mcp', 'MCP2'), ('little_pip', 'PIP5'),
                              ('thumb_ip', 'IP1')):
            distance = np.linalg.norm(markers.positions[LANDMARKS.index(landmark)]
                                      - cors.positions[CORS.index(cor)])
            assert distance == pytest.approx(subject.offsets[cor], abs=1e-9)
