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
The node's services under load, over real DDS (issue 11, defects 4, 5 and 14).

* Many ``~/identify`` calls at once, each from a client of its own (as many ``ros2 service
  call`` processes would): every one gets an answer, a result or "busy".
* ``~/identify`` runs off the marker path: while a still hand streams at 100 Hz and
  ``~/identify`` is called again and again, JointState and TF keep coming for every frame
  and never pause.
* A ``calibration_file`` in a folder that does not exist is refused when it is set (at run
  time and at start), with the reason.
"""

import os
import threading
import time

from hand_kinematics.model.names import CORS
from hand_kinematics.ros.calibration_services import SERVICE_QOS
from hand_kinematics.simulator import simulate
from node_helpers import NodeProcess, Probe, stamp_seconds
import numpy as np
import pytest
from std_srvs.srv import Trigger

pytestmark = pytest.mark.ros

RATE = 100.0
#: Simultaneous ~/identify calls.
CONCURRENT_CALLS = 50
#: ~/identify calls in a row while the stream is measured.
REPEATED_CALLS = 20
#: A JointState that arrives more than this (s) after its frame was sent is late (reported,
#: not asserted: latency depends on the machine's load).
LATE = 0.04


@pytest.fixture(scope='module')
def still_hand():
    """Marker frames of a hand held still and flat (S1), 2 s at 100 Hz, light noise."""
    return simulate('S1', duration=2.0, rate=RATE, noise=0.0002, seed=21).markers


@pytest.fixture(scope='module')
def probe():
    """Yield the probe node shared by the module."""
    p = Probe()
    yield p
    p.close()


class Stream:
    """Publish the still hand at RATE (stamps keep increasing) until stopped."""

    def __init__(self, probe, frames, t0=1.0):
        self._probe = probe
        self._frames = frames
        self._stop = threading.Event()
        self.t0 = t0
        self.sent = []     # (stamp, monotonic time) of every frame
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self):
        from hand_kinematics.model.names import LANDMARKS
        from hand_kinematics.ros.conversions import marker_array_from_positions
        start = time.monotonic()
        k = 0
        while not self._stop.is_set():
            t = self.t0 + k / RATE
            self._probe.pub.publish(marker_array_from_positions(
                self._frames[k % len(self._frames)], LANDMARKS, t, 'mocap'))
            self.sent.append((t, time.monotonic()))
            k += 1
            delay = start + k / RATE - time.monotonic()
            if delay > 0:
                time.sleep(delay)

    def close(self):
        self._stop.set()
        self._thread.join(5.0)


def start_node(tmp_path, probe, name='node', **params):
    """Start a node with its calibration in ``tmp_path``; wait until it is up."""
    params.setdefault('calibration_file', str(tmp_path / 'calibration.yaml'))
    params.setdefault('diagnostics_period', 0.5)
    node = NodeProcess(tmp_path / f'{name}.log', params)
    try:
        probe.wait_for_node(timeout=30.0)
    except AssertionError:
        node.stop()
        raise AssertionError(f'node did not come up:\n{node.log_text()[-3000:]}')
    return node


def _warm_up(probe, clients, timeout=30.0):
    """
    Make one quick call on every client until each has had an answer.

    Before the stream starts, ``~/identify`` answers "no marker data received yet" at once.
    A client's first call can be lost in DDS discovery (``service_is_ready`` sees the
    request path matched; the node's reply writer may not have matched the client's reply
    reader yet), and that is not the node's doing: a client that has had an answer has both
    paths matched, so the burst that follows measures the node alone.
    """
    pending = list(clients)
    deadline = time.monotonic() + timeout
    while pending and time.monotonic() < deadline:
        futures = [(c, c.call_async(Trigger.Request())) for c in pending]
        retry = time.monotonic() + 2.0
        while time.monotonic() < retry and not all(f.done() for _, f in futures):
            time.sleep(0.02)
        for _, f in futures:
            if f.done():
                assert f.result().message.startswith('no marker data'), f.result().message
        pending = [c for c, f in futures if not f.done()]
    assert not pending, f'{len(pending)} clients never had an answer to a quick call'


def test_every_concurrent_identify_call_is_answered(tmp_path, probe, still_hand):
    node = start_node(tmp_path, probe)
    # Each client's reply reader has the node's deep service QoS: with rclpy's default (keep
    # last 10) a client that is slow to take can lose its reply behind the others' replies
    # (the replies of one service share a topic), and that is not the node's doing.
    clients = [probe.node.create_client(Trigger, '/hand_kinematics_node/identify',
                                        qos_profile=SERVICE_QOS)
               for _ in range(CONCURRENT_CALLS)]
    stream = None
    try:
        for client in clients:
            probe.wait_until(client.service_is_ready, 20.0, 'every ~/identify client')
        _warm_up(probe, clients)
        stream = Stream(probe, still_hand)
        time.sleep(1.5)  # a full reference window of still frames
        futures = [client.call_async(Trigger.Request()) for client in clients]
        deadline = time.monotonic() + 60.0
        while time.monotonic() < deadline and not all(f.done() for f in futures):
            time.sleep(0.05)
        answers = [f.result() for f in futures if f.done()]
    finally:
        if stream is not None:
            stream.close()
        for client in clients:
            probe.node.destroy_client(client)
        node.stop()
    log = node.log_text()
    succeeded = [a for a in answers if a.success]
    busy = [a for a in answers if not a.success and a.message.startswith('busy')]
    print(f'\n{CONCURRENT_CALLS} simultaneous ~/identify calls: {len(answers)} answered '
          f'({len(succeeded)} identified, {len(busy)} busy, '
          f'{len(answers) - len(succeeded) - len(busy)} other)')
    # The node logs every answer it sends (the defect was requests it never took: 10 of 50
    # answered); rclpy warns when a reply cannot be sent.
    sent = log.count('~/identify: identified') + log.count('~/identify: busy')
    print(f'the node answered {sent}; {CONCURRENT_CALLS - len(answers)} answers did not arrive')
    assert sent == CONCURRENT_CALLS, log[-3000:]
    assert 'failed to send response' not in log, log[-3000:]
    assert len(answers) == CONCURRENT_CALLS
    assert len(succeeded) >= 1
    assert len(succeeded) + len(busy) == len(answers), [a.message for a in answers]


def test_identify_runs_off_the_marker_path(tmp_path, probe, still_hand):
    node = start_node(tmp_path, probe)
    stream = Stream(probe, still_hand, t0=100.0)
    try:
        time.sleep(1.5)
        assert probe.call('identify').success  # calibrated: JointState from now on
        time.sleep(0.5)
        probe.clear()
        started = time.monotonic()
        answers, calls = [], []
        for _ in range(REPEATED_CALLS):
            called = time.monotonic()
            answers.append(probe.call('identify', timeout=30.0))
            calls.append((called, time.monotonic()))
        ended = time.monotonic()
        time.sleep(0.5)  # the last frames of the window arrive
    finally:
        stream.close()
        node.stop()
    assert all(a.success for a in answers), [a.message for a in answers if not a.success]
    sent = [t for t, when in stream.sent if started <= when <= ended]
    states = {round(stamp_seconds(m.header.stamp), 6): m
              for m in probe.snapshot('joint_states')}
    tf = {}
    for msg in probe.snapshot('tf'):
        stamp = round(stamp_seconds(msg.transforms[0].header.stamp), 6)
        tf[stamp] = {t.child_frame_id for t in msg.transforms}
    got = [t for t in sent if round(t, 6) in states]
    got_tf = [t for t in sent if tf.get(round(t, 6), set()) >= {f'rh_cor_{c}' for c in CORS}]
    # Latency of each frame: its JointState's arrival here minus the frame's sending.
    sent_at = {round(t, 6): when for t, when in stream.sent}
    arrival = {round(stamp, 6): when for when, stamp in probe.snapshot('joint_state_arrivals')}
    latency = np.array([arrival[round(t, 6)] - sent_at[round(t, 6)] for t in got])
    late = int((latency > LATE).sum())
    duration = ended - started
    rate = len(got) / duration
    print(f'\n{REPEATED_CALLS} ~/identify calls in {duration:.1f} s '
          f'({duration / REPEATED_CALLS * 1e3:.0f} ms each): {len(got)} of {len(sent)} frames '
          f'gave a JointState ({rate:.1f} Hz of {RATE:g} Hz sent), {len(got_tf)} a full TF; '
          f'latency median {np.median(latency) * 1e3:.1f} ms, max {latency.max() * 1e3:.0f} '
          f'ms, {late} frames later than {LATE * 1e3:.0f} ms')
    assert len(sent) > 0.5 * duration * RATE
    assert len(got) >= 0.95 * len(sent)
    assert len(got_tf) >= 0.95 * len(sent)
    # Frames are published while an identification runs: of the frames sent during the
    # calls, most have their JointState arrive before that call is answered. A node that
    # identified on the marker path would publish none then (only those already in flight).
    arrivals = np.array([when for when, _ in probe.snapshot('joint_state_arrivals')])
    sent_times = np.array([when for _, when in stream.sent])
    during_sent = during_arrived = 0
    for called, answered in calls:
        during_sent += int(((sent_times > called) & (sent_times < answered)).sum())
        during_arrived += int(((arrivals > called) & (arrivals < answered)).sum())
    print(f'during the calls: {during_sent} frames sent, {during_arrived} JointStates arrived')
    assert during_sent >= 5 * REPEATED_CALLS
    assert during_arrived >= 0.5 * during_sent


def test_calibration_file_in_a_missing_folder_is_refused(tmp_path, probe):
    missing = tmp_path / 'no' / 'such' / 'folder' / 'calibration.yaml'
    node = start_node(tmp_path, probe)
    try:
        [result] = probe.set_parameters(calibration_file=str(missing))
        assert not result.successful
        assert 'does not exist' in result.reason and str(missing.parent) in result.reason
        [result] = probe.set_parameters(calibration_file=str(tmp_path / 'other.yaml'))
        assert result.successful, result.reason
        [result] = probe.set_parameters(calibration_file=str(tmp_path))
        assert not result.successful and 'folder' in result.reason
        # The node's own folder under ROS_HOME is created when needed, named or not.
        own = os.path.join(os.environ['ROS_HOME'], 'hand_kinematics', 'named.yaml')
        [result] = probe.set_parameters(calibration_file=own)
        assert result.successful, result.reason
    finally:
        node.stop()
    assert not missing.parent.exists()
    # At start: the node refuses to run, with the reason, exit code 1.
    refused = NodeProcess(tmp_path / 'refused.log', {'calibration_file': str(missing)})
    try:
        code = refused.proc.wait(30.0)
    finally:
        refused.stop()
    log = refused.log_text()
    assert code == 1, log
    assert 'does not exist' in log and 'Traceback' not in log
    assert not missing.parent.exists()
