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
What the node makes of its input, over real DDS (issue 11, defects 7, 8 and 12).

One calibrated node process (reliable markers subscription, deep queue: nothing is dropped)
serves the module:

* DELETE and DELETEALL markers are not measurements: a DELETE without its ADD does not make
  a marker, a DELETEALL removes what came before it in the array (the common "DELETEALL,
  then the markers" array works);
* fuzzed and huge messages are refused with a counted reason, the largest accepted message is
  ``MAX_MESSAGE_BYTES``, and the node's memory stays bounded: three rounds of the same fuzz
  (new labels and frame ids every round) do not make it grow, and valid frames are answered
  exactly as before;
* a digit whose markers do not fit the hand is left out of joint_states and named in the
  diagnostics; ``plausibility_limit`` 0 turns the gate off.
"""

import struct
import subprocess
import sys
import time

from geometry_msgs.msg import Point
from hand_kinematics.calibration import load_calibration, save_calibration
from hand_kinematics.identification import identify_reference
from hand_kinematics.model.names import JOINTS, LANDMARKS, prefixed_joint_names
from hand_kinematics.pipeline import HandPipeline
from hand_kinematics.ros.conversions import marker_array_from_positions
from hand_kinematics.ros.marker_reader import MAX_MESSAGE_BYTES
from hand_kinematics.simulator import simulate
from node_helpers import (
    dynamic_reader_history_env, latest_status, NodeProcess, Probe, stamp_seconds, StampClock,
    values)
import numpy as np
import pytest
from rclpy.serialization import serialize_message
from visualization_msgs.msg import Marker

pytestmark = pytest.mark.ros

SEED = 5
RATE = 100.0
NAMES = list(prefixed_joint_names('rh_'))
#: Fuzz rounds; the first warms the node up. After it, the node (its DDS readers with the
#: DYNAMIC history policy that docs/node.md recommends for untrusted publishers) may grow by
#: at most this (MB). A plain subscriber with rmw_fastrtps' default policy is reported beside:
#: it grows by 33-53 MB, and one round's oversized messages alone are 15 MB. The node runs
#: with glibc's mmap threshold fixed (``MALLOC_MMAP_THRESHOLD_``, docs/node.md): by default
#: glibc raises it after freeing a large block, so later multi-MB messages come from the heap
#: and their freed memory stays in the RSS. That moved the node's RSS by -2 to +20 MB between
#: rounds with no leak; with the threshold fixed it grows by 0.2 MB (five runs).
FUZZ_ROUNDS = 4
RSS_GROWTH_LIMIT = 3.0
#: The node's environment besides the DYNAMIC reader history: glibc's mmap threshold fixed
#: at its default (128 KiB), so that RSS measures what the node holds.
FIXED_MMAP_THRESHOLD = {'MALLOC_MMAP_THRESHOLD_': '131072'}


@pytest.fixture(scope='module')
def trials():
    """S1 (for the calibration) and a D2 grasp of the same simulated hand, noise-free."""
    return {'S1': simulate('S1', duration=0.5, rate=RATE, seed=SEED),
            'D2': simulate('D2', duration=1.0, rate=RATE, seed=SEED)}


@pytest.fixture(scope='module')
def calibration_file(tmp_path_factory, trials):
    """Return the calibration file the node loads at start."""
    s1 = trials['S1']
    path = tmp_path_factory.mktemp('input') / 'calibration.yaml'
    save_calibration(identify_reference(s1.markers, s1.hand_length, 'right'), str(path))
    return path


@pytest.fixture(scope='module')
def probe():
    """Yield the probe node shared by the module."""
    p = Probe()
    yield p
    p.close()


@pytest.fixture(scope='module')
def node(calibration_file, probe):
    """Yield the calibrated node process."""
    params = {'calibration_file': str(calibration_file), 'diagnostics_period': 0.3,
              'qos_reliability': 'reliable', 'qos_depth': 1000,
              'publish_markers_estimated': False}
    proc = NodeProcess(calibration_file.parent / 'node.log', params)
    try:
        probe.wait_for_node(timeout=30.0)
        proc.wait_for_log('loaded calibration', 30.0)
    except AssertionError:
        proc.stop()
        raise
    yield proc
    proc.stop()


#: Marker stamps that keep increasing across this module's tests (s).
Clock = StampClock(RATE)


def expected_q(calibration_file, markers):
    """Return the joint angles (N, 26) the node's pipeline gives for ``markers``."""
    return HandPipeline(load_calibration(calibration_file)).process(markers).q


def arrays(frames, t0, edit=None):
    """Return MarkerArrays of ``frames`` stamped from ``t0``, each passed through ``edit``."""
    out = []
    for i, frame in enumerate(frames):
        msg = marker_array_from_positions(frame, LANDMARKS, t0 + i / RATE, 'mocap')
        out.append(edit(msg) if edit is not None else msg)
    return out


def send(probe, msgs, t0, pub=None):
    """Publish messages (paced at RATE); wait until the last one's TF arrived."""
    pub = probe.pub if pub is None else pub
    start = time.monotonic()
    for i, msg in enumerate(msgs):
        pub.publish(msg)
        delay = start + (i + 1) / RATE - time.monotonic()
        if delay > 0:
            time.sleep(delay)
    probe.wait_for_tf_stamp(t0 + (len(msgs) - 1) / RATE, timeout=20.0)


def states_by_frame(probe, t0, n):
    """Return ``{frame index: JointState}`` of the messages stamped ``t0 + i / RATE``."""
    out = {}
    for msg in probe.snapshot('joint_states'):
        i = int(round((stamp_seconds(msg.header.stamp) - t0) * RATE))
        if 0 <= i < n:
            out[i] = msg
    return out


def rss_mb(pid):
    """Return the resident set size of process ``pid`` (MB)."""
    with open(f'/proc/{pid}/status') as stream:
        for line in stream:
            if line.startswith('VmRSS:'):
                return int(line.split()[1]) / 1024.0
    raise AssertionError('no VmRSS')


# ----------------------------------------------------------------------- defect 7

def test_delete_and_deleteall_are_not_measurements(node, probe, trials, calibration_file):
    frames = trials['D2'].markers[:30]
    truth_q = expected_q(calibration_file, frames)
    tip2, tip3 = LANDMARKS.index('Tip2'), LANDMARKS.index('Tip3')

    def deleteall_first(msg):
        # The common idiom: clear, then the markers (the DELETEALL has no frame, no stamp).
        msg.markers.insert(0, Marker(action=Marker.DELETEALL))
        return msg

    def delete_without_add(msg):
        # Tip2 is not measured; a DELETE of it sits where the marker was.
        msg.markers[tip2].action = Marker.DELETE
        return msg

    def garbage_then_deleteall(msg):
        # Stale markers 10 cm off, a DELETEALL, then the real ones.
        stale = [Marker(header=m.header, ns=m.ns, text=m.text, id=m.id, type=m.type,
                        pose=m.pose, scale=m.scale, color=m.color) for m in msg.markers]
        for m in stale:
            m.pose.position.x += 0.1
        msg.markers = stale + [Marker(action=Marker.DELETEALL)] + list(msg.markers)
        return msg

    def add_then_delete(msg):
        # Tip3 added, then deleted by ns and id later in the same array.
        gone = Marker(ns='Tip3', id=msg.markers[tip3].id, action=Marker.DELETE)
        gone.header = msg.markers[tip3].header
        msg.markers.append(gone)
        return msg

    cases = {'DELETEALL first': (deleteall_first, None),
             'DELETE without its ADD': (delete_without_add, 'index'),
             'stale markers, DELETEALL, markers': (garbage_then_deleteall, None),
             'ADD then DELETE': (add_then_delete, 'middle')}
    for what, (edit, missing_digit) in cases.items():
        probe.clear()
        t0 = Clock.take(len(frames))
        send(probe, arrays(frames, t0, edit), t0)
        states = states_by_frame(probe, t0, len(frames))
        assert len(states) == len(frames), (what, len(states))
        for i, msg in states.items():
            expected = [n for n in NAMES
                        if missing_digit is None or f'_{missing_digit}_' not in n]
            assert list(msg.name) == expected, what
            rows = [NAMES.index(n) for n in msg.name]
            np.testing.assert_allclose(msg.position, truth_q[i, rows], atol=1e-9,
                                       err_msg=what)
        if missing_digit is not None:
            status = latest_status(probe, f'hand_kinematics: {missing_digit}',
                                   lambda s: 'missing markers' in s.message)
            assert ('Tip2' if missing_digit == 'index' else 'Tip3') in status.message
    status = latest_status(probe, 'hand_kinematics: node',
                           lambda s: values(s)['markers deleted (DELETE/DELETEALL)'] != '0')
    assert int(values(status)['markers deleted (DELETE/DELETEALL)']) > 0


def test_only_deletes_is_refused_with_a_reason(node, probe, trials):
    msg = marker_array_from_positions(trials['D2'].markers[0], LANDMARKS, Clock.take(1),
                                      'mocap')
    for m in msg.markers:
        m.action = Marker.DELETE
    probe.pub.publish(msg)
    status = latest_status(probe, 'hand_kinematics: node',
                           lambda s: 'no live markers' in s.message)
    assert status.level == b'\x01'


# ----------------------------------------------------------------------- defect 8

def _fuzz(round_index, base, t0):
    """Return one round of hostile messages (bytes); labels and frame ids new every round."""
    rng = np.random.default_rng(1000 + round_index)
    valid = serialize_message(marker_array_from_positions(base, LANDMARKS, t0, 'mocap'))
    out = []
    out += [rng.bytes(int(rng.integers(1, 4096))) for _ in range(40)]
    out += [valid[:int(rng.integers(0, len(valid)))] for _ in range(40)]
    for _ in range(20):
        absurd = bytearray(valid)
        at = 4 + 4 * int(rng.integers(0, (len(valid) - 8) // 4))
        absurd[at:at + 4] = struct.pack('<I', int(rng.choice([2**32 - 1, 2**31, 2**24])))
        out.append(bytes(absurd))
    # Larger than the largest accepted message (a 3 MB points array).
    big = marker_array_from_positions(base, LANDMARKS, t0, 'mocap')
    big.markers[3].points = [Point(x=1.0)] * 125000
    out += [serialize_message(big)] * 5
    # Too many markers (2000, ~0.5 MB).
    many = marker_array_from_positions(np.tile(base, (80, 1)), LANDMARKS * 80, t0, 'mocap')
    out += [serialize_message(many)] * 5
    # New long labels every message (each 1000 characters, 200 markers).
    for k in range(30):
        labels = [f'{round_index}:{k}:{j}:' + 'L' * 1000 for j in range(200)]
        out.append(serialize_message(marker_array_from_positions(
            np.tile(base, (8, 1)), labels, t0, 'mocap')))
    # A new 20 kB frame id every message, on an otherwise valid frame.
    for k in range(30):
        frame_id = f'{round_index}_{k}_' + 'f' * 20000
        out.append(serialize_message(marker_array_from_positions(base, LANDMARKS, t0,
                                                                 frame_id)))
    return out


#: A plain raw MarkerArray subscriber with the fuzzed node's markers QoS (reliable, so that
#: the huge messages arrive at all; depth 100), doing nothing: the control that measures
#: what DDS itself keeps of the same messages.
SINK = """
import rclpy
from rclpy.qos import QoSProfile, ReliabilityPolicy
from visualization_msgs.msg import MarkerArray
rclpy.init()
node = rclpy.create_node('fuzz_control_sink')
node.create_subscription(MarkerArray, 'fuzz/markers', lambda data: None,
                         QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE),
                         raw=True)
print('ready', flush=True)
while rclpy.ok():
    rclpy.spin_once(node, timeout_sec=0.1)
"""
FUZZED = 'fuzzed_node'


def fuzzed_status(probe, predicate, timeout=20.0):
    """Wait for the fuzzed node's own status that satisfies ``predicate``; return it."""
    def found():
        for arr in reversed(probe.snapshot('diagnostics')):
            for status in arr.status:
                if (status.name == 'hand_kinematics: node'
                        and status.hardware_id == f'/{FUZZED}' and predicate(status)):
                    return status
        return None
    return probe.wait_until(found, timeout, 'a status of the fuzzed node')


def test_fuzz_is_refused_with_reasons_and_memory_stays_bounded(tmp_path, probe, trials,
                                                               calibration_file):
    # A node of its own, on a topic of its own, next to the control sink.
    frames = trials['D2'].markers[:20]
    fuzzed = NodeProcess(tmp_path / 'fuzzed.log', {
        'calibration_file': str(calibration_file), 'diagnostics_period': 0.3,
        'publish_markers_estimated': False, 'qos_reliability': 'reliable'},
        extra_args=['-r', f'__node:={FUZZED}', '-r', 'markers:=fuzz/markers'],
        env={**dynamic_reader_history_env(tmp_path), **FIXED_MMAP_THRESHOLD})
    sink = subprocess.Popen([sys.executable, '-c', SINK], stdout=subprocess.PIPE, text=True)
    pub = probe.node.create_publisher(type(marker_array_from_positions(
        frames[0], LANDMARKS, 0.0, 'mocap')), 'fuzz/markers', 1000)
    try:
        assert sink.stdout.readline().strip() == 'ready'
        probe.wait_until(lambda: pub.get_subscription_count() >= 2, 30.0,
                         'the fuzzed node and the control sink')
        fuzzed.wait_for_log('loaded calibration', 30.0)
        t0 = Clock.take(len(frames))
        probe.clear()
        send(probe, arrays(frames, t0), t0, pub)
        before = states_by_frame(probe, t0, len(frames))
        assert len(before) == len(frames)
        rss = []
        for round_index in range(FUZZ_ROUNDS):
            payloads = _fuzz(round_index, frames[0], Clock.take(1))
            for k, payload in enumerate(payloads):
                pub.publish(payload)
                if k % 10 == 9:
                    time.sleep(0.01)
            # The node has worked through the round once a valid frame after it is answered.
            t_mark = Clock.take(1)
            pub.publish(marker_array_from_positions(frames[0], LANDMARKS, t_mark, 'mocap'))
            probe.wait_for_tf_stamp(t_mark, timeout=60.0)
            time.sleep(1.0)
            rss.append((rss_mb(fuzzed.proc.pid), rss_mb(sink.pid)))
        assert fuzzed.alive
        status = fuzzed_status(probe, lambda s: 'message too large' in s.message)
        refused = values(status)['largest message refused (bytes)']
        for reason in ('too many markers', 'frame_id too long', 'malformed message'):
            fuzzed_status(probe, lambda s: reason in s.message)
        # Valid frames are answered exactly as before.
        t1 = Clock.take(len(frames))
        probe.clear()
        send(probe, arrays(frames, t1), t1, pub)
        after = states_by_frame(probe, t1, len(frames))
    finally:
        probe.node.destroy_publisher(pub)
        sink.kill()
        sink.wait(10.0)
        fuzzed.stop()
    assert len(after) == len(frames)
    for i in range(len(frames)):
        assert list(after[i].name) == list(before[i].name)
        assert list(after[i].position) == list(before[i].position)
    node_growth = rss[-1][0] - rss[0][0]
    dds_growth = rss[-1][1] - rss[0][1]
    print(f'\nRSS after each fuzz round ({len(payloads)} messages), node / control sink: '
          f'{", ".join(f"{a:.1f}/{b:.1f}" for a, b in rss)} MB; growth after the first round: '
          f'node {node_growth:+.1f} MB (DYNAMIC reader history), a plain subscriber with the '
          f'default policy {dds_growth:+.1f} MB; largest '
          f'message refused {refused} bytes (the largest accepted is {MAX_MESSAGE_BYTES})')
    assert int(refused) > MAX_MESSAGE_BYTES
    assert node_growth < RSS_GROWTH_LIMIT


# ----------------------------------------------------------------------- defect 12

def test_implausible_digit_is_left_out_and_named(node, probe, trials, calibration_file):
    frames = trials['D2'].markers[:40].copy()
    index = [LANDMARKS.index(n) for n in ('MCP2', 'PIP2', 'DIP2', 'Tip2')]
    frames[:, index] = frames[:, index[::-1]]   # a wrong label map: the index labels reversed
    t0 = Clock.take(len(frames))
    probe.clear()
    send(probe, arrays(frames, t0), t0)
    states = states_by_frame(probe, t0, len(frames))
    assert len(states) == len(frames)
    for msg in states.values():
        assert not any('_index_' in n for n in msg.name)
        assert 'rh_middle_dip_flex' in msg.name and 'rh_thumb_ip_flex' in msg.name
        assert np.isfinite(msg.position).all()
    status = latest_status(probe, 'hand_kinematics: index',
                           lambda s: 'do not fit' in s.message)
    assert status.level == b'\x01'
    assert status.message.startswith('index: markers do not fit this hand: check the label map')
    assert int(values(status)['frames implausible']) > 0
    node_status = latest_status(probe, 'hand_kinematics: node',
                                lambda s: 'do not fit' in s.message)
    assert '(index)' in node_status.message
    # plausibility_limit 0: no gate, the index joints are published again.
    [result] = probe.set_parameters(plausibility_limit=0.0)
    assert result.successful, result.reason
    try:
        t1 = Clock.take(len(frames))
        probe.clear()
        send(probe, arrays(frames, t1), t1)
        states = states_by_frame(probe, t1, len(frames))
        assert any('rh_index_pip_flex' in m.name for m in states.values()), (
            len(states), [list(m.name) for m in list(states.values())[:2]])
        [result] = probe.set_parameters(plausibility_limit=-0.1)
        assert not result.successful
    finally:
        [result] = probe.set_parameters(plausibility_limit=0.05)
        assert result.successful
    assert len(JOINTS) == len(NAMES)
