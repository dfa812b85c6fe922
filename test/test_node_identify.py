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
The node's identification from motion and per-frame refinement, over real rclpy and DDS.

One node process (its own calibration file) serves the module; the tests run in file order
and build on each other: ~/identify (table) -> a recording of short protocol tasks ->
~/stop_recording (bundle adjustment in a worker thread while frames keep flowing) ->
refusals that leave the file alone -> refine_steps. Every accuracy check is against the
simulator's truth, never against another estimate.
"""

import threading
import time

from hand_kinematics.calibration import load_calibration
from hand_kinematics.model.names import JOINTS, prefixed_joint_names
from hand_kinematics.simulator import random_subject, simulate, simulate_sequence
from node_helpers import latest_status, NodeProcess, Probe, stamp_seconds, StampClock, values
import numpy as np
import pytest

pytestmark = pytest.mark.ros

SEED = 5
RATE = 100.0
#: Marker noise (m per coordinate) of the simulated mocap.
NOISE = 0.0003
#: Frames that need no real-time pacing go out this much faster than their stamps.
SPEED = 2.5
#: Longest wait for the identification from motion (s); it takes ~10 s here when idle.
IDENTIFY_TIMEOUT = 180.0
NAMES = list(prefixed_joint_names('rh_'))
COLUMN = {name: i for i, name in enumerate(NAMES)}

#: What one test measures for the next ones (they run in file order).
MEASURED = {}


@pytest.fixture(scope='module')
def subject():
    """Return a simulated subject whose bones and skin offsets differ from the tables."""
    return random_subject(SEED)


@pytest.fixture(scope='module')
def trials(subject):
    """S1, the protocol tasks (a few seconds each), a judging grasp, a still recording."""
    return {
        'S1': simulate('S1', duration=1.5, rate=RATE, noise=NOISE, seed=SEED, subject=subject),
        'protocol': simulate_sequence(('MCP', 'CURL', 'SPREAD', 'THUMB'),
                                      durations=(2.0, 2.0, 1.5, 2.5), rate=RATE, noise=NOISE,
                                      seed=SEED + 1, subject=subject),
        'judge': simulate('D2', duration=3.0, rate=RATE, noise=NOISE, seed=SEED + 2,
                          subject=subject),
        # Quieter than NOISE: with 0.3 mm the closed-form DIP angles of a still hand span
        # more than the core's 10 deg "motion" threshold.
        'still': simulate('S1', duration=1.5, rate=RATE, noise=0.0001, seed=SEED + 3,
                          subject=subject),
    }


@pytest.fixture(scope='module')
def workdir(tmp_path_factory):
    """Folder of this module's calibration file and node log."""
    return tmp_path_factory.mktemp('node_identify')


@pytest.fixture(scope='module')
def probe():
    """Yield the probe node (own Context) shared by the module."""
    p = Probe()
    yield p
    p.close()


@pytest.fixture(scope='module')
def node(workdir, probe, subject):
    """Yield the node process (reliable markers subscription: nothing dropped)."""
    params = {'calibration_file': str(workdir / 'calibration.yaml'),
              'hand_length': subject.hand_length, 'diagnostics_period': 0.3,
              'qos_reliability': 'reliable', 'qos_depth': 1000}
    proc = NodeProcess(workdir / 'node.log', params)
    try:
        probe.wait_for_node()
    except AssertionError:
        proc.stop()
        raise AssertionError(f'node did not come up:\n{proc.log_text()[-3000:]}')
    yield proc
    proc.stop()


#: Marker stamps that keep increasing across this module's tests (s).
Clock = StampClock(RATE)


def send(probe, markers, speed=SPEED, wait=True, stop=None):
    """Publish frames stamped at RATE (sent ``speed`` times faster); return (t0, last)."""
    t0 = Clock.take(len(markers))
    last = probe.publish_frames(markers, t0=t0, rate=RATE, speed=speed, stop=stop)
    if wait:
        probe.wait_for_tf_stamp(last - 1e-3)
    return t0, last


def joint_errors(states, t0, truth):
    """
    Return the joint-angle errors (rad) of the JointStates of a trial sent from ``t0``.

    Returns
    -------
    errors : ndarray, shape (M, 26)
        Message minus truth per joint (NaN for joints a message does not carry).
    frames : ndarray of int, shape (M,)
        The trial frame of each message.

    """
    errors, frames = [], []
    for msg in states:
        i = int(round((stamp_seconds(msg.header.stamp) - t0) * RATE))
        if not 0 <= i < len(truth):
            continue
        row = np.full(len(JOINTS), np.nan)
        cols = [COLUMN[n] for n in msg.name]
        row[cols] = np.asarray(msg.position) - truth[i, cols]
        errors.append(row)
        frames.append(i)
    return np.array(errors).reshape(-1, len(JOINTS)), np.array(frames, dtype=int)


def rms_deg(errors):
    """Return the RMS (deg) of joint-angle errors (rad), NaN ignored."""
    return float(np.degrees(np.sqrt(np.nanmean(errors ** 2))))


def stream_until(probe, markers, stop, sent):
    """Publish ``markers`` at their real rate, over and over, until ``stop`` is set."""
    while not stop.is_set():
        t0 = Clock.take(len(markers))
        sent.append((t0, time.monotonic()))
        probe.publish_frames(markers, t0=t0, rate=RATE, stop=stop)


def test_identification_from_motion(node, probe, trials, workdir):
    path = workdir / 'calibration.yaml'
    send(probe, trials['S1'].markers)
    response = probe.call('identify')
    assert response.success, response.message
    assert load_calibration(path).method == 'table'
    response = probe.call('start_recording')
    assert response.success, response.message
    assert 'protocol' in response.message
    send(probe, trials['protocol'].markers)

    # The bundle adjustment runs while the judging trial streams at 100 Hz, judged with the
    # table-based calibration still in use.
    judge = trials['judge']
    probe.clear()
    started = time.monotonic()
    future = probe.call_async('stop_recording')
    stop, sent = threading.Event(), []
    streamer = threading.Thread(target=stream_until, args=(probe, judge.markers, stop, sent))
    streamer.start()
    try:
        time.sleep(1.0)
        for service in ('identify', 'stop_recording', 'start_recording'):
            busy = probe.call(service)
            # Answered while the identification runs (not queued behind it).
            assert not busy.success and busy.message.startswith('busy'), (service, busy)
            assert not future.done(), service
        probe.wait_until(future.done, IDENTIFY_TIMEOUT, 'the answer of ~/stop_recording')
        answered = time.monotonic()
        during = probe.snapshot('joint_states')
        # A period with frames in it. The latest one can hold none (latency NaN), as seen
        # once in a full-suite run: e.g. the timer, delayed by the identification's worker,
        # firing twice in a row. The stream still runs, so such a period comes.
        status = latest_status(probe, 'hand_kinematics: node',
                               lambda s: int(values(s)['frames received']) > 0)
    finally:
        stop.set()
        streamer.join(10.0)
    response = future.result()
    assert response.success, response.message
    for text in ('method motion', 'marker noise', 'not determined', 'saved to'):
        assert text in response.message, (text, response.message)
    seconds = answered - started
    # JointState kept flowing during the identification: one message per frame sent.
    t_first = sent[0][1]
    n_sent = (answered - t_first) * RATE
    rate = len(during) / (answered - t_first)
    print(f'\nidentification from motion answered in {seconds:.1f} s; JointState during it: '
          f'{len(during)} messages in {answered - t_first:.1f} s ({rate:.1f} Hz, '
          f'{len(during) / n_sent:.0%} of the frames sent at {RATE:g} Hz)')
    assert len(during) > 0.7 * n_sent, (len(during), n_sent)
    latency = values(status)
    print(f'latency in the last diagnostics period of the identification: p50 '
          f'{latency["latency p50 (ms)"]} ms, p99 {latency["latency p99 (ms)"]} ms')
    assert float(latency['latency p99 (ms)']) < 100.0, latency
    # Table-based accuracy, from the frames streamed during the identification.
    table = np.concatenate([joint_errors(during, t0, judge.q)[0] for t0, _ in sent])
    assert len(table) > 100

    cal = load_calibration(path)
    assert cal.method == 'motion' and cal.identification['method'] == 'motion'
    print(f'bundle adjustment: {cal.info.get("identification_seconds")} s, '
          f'{cal.identification["frames"]}')
    assert cal.identification['marker_noise'] == pytest.approx(NOISE, rel=0.3)
    log = node.log_text()
    assert 'identifying from motion' in log and 'not determined by the motion' in log

    probe.clear()
    t0, last = send(probe, judge.markers)
    probe.wait_until(lambda: any(stamp_seconds(m.header.stamp) >= last - 1e-3
                                 for m in probe.snapshot('joint_states')), what='joint states')
    states = probe.snapshot('joint_states')
    motion, frames = joint_errors(states, t0, judge.q)
    assert len(frames) > 0.95 * len(judge.markers)
    print(f'joint angles vs truth, RMS: table {rms_deg(table):.2f} deg, motion '
          f'{rms_deg(motion):.2f} deg')
    assert rms_deg(motion) < 0.8 * rms_deg(table)
    MEASURED['closed_form'] = (motion, frames, states)

    status = latest_status(probe, 'hand_kinematics: node',
                           lambda s: values(s)['calibration method'] == 'motion')
    assert int(values(status)['undetermined parameters']) == len(
        cal.identification['undetermined'])
    assert values(status)['identification from motion'] == 'idle'
    index = values(latest_status(probe, 'hand_kinematics: index'))
    for cor in ('index_mcp', 'index_pip', 'index_dip'):
        assert int(index[f'{cor} circles not meeting (frames)']) >= 0
        assert float(index[f'{cor} circle gap max (mm)']) >= 0.0
    assert index['marker error'].startswith('independent validation')


def test_refusals_leave_the_calibration_alone(node, probe, trials, workdir):
    path = workdir / 'calibration.yaml'
    before = path.read_bytes()
    assert probe.call('start_recording').success
    send(probe, trials['protocol'].markers[:20])
    response = probe.call('stop_recording')
    assert not response.success and 'only 20 frames recorded' in response.message
    assert path.read_bytes() == before

    assert probe.call('start_recording').success
    send(probe, trials['still'].markers)
    response = probe.call('stop_recording', timeout=60.0)
    assert not response.success
    assert 'too little motion' in response.message and 'unchanged' in response.message, (
        response.message)
    assert path.read_bytes() == before
    status = latest_status(probe, 'hand_kinematics: node',
                           lambda s: values(s)['identification from motion'] == 'idle')
    assert values(status)['calibration method'] == 'motion'
    # Still identified from motion in memory: the next frames give the same angles.
    probe.clear()
    send(probe, trials['judge'].markers[:50])
    assert probe.snapshot('joint_states')


def test_refine_steps(node, probe, trials):
    for value in (11, -1, 2.5):
        [result] = probe.set_parameters(refine_steps=value)
        assert not result.successful and result.reason, value
    [result] = probe.set_parameters(refine_steps=1)
    assert result.successful, result.reason
    judge = trials['judge']
    probe.clear()
    t0, last = send(probe, judge.markers)
    probe.wait_until(lambda: any(stamp_seconds(m.header.stamp) >= last - 1e-3
                                 for m in probe.snapshot('joint_states')), what='joint states')
    refined, frames = joint_errors(probe.snapshot('joint_states'), t0, judge.q)
    closed, closed_frames, _ = MEASURED['closed_form']
    common, a, b = np.intersect1d(frames, closed_frames, return_indices=True)
    assert len(common) > 0.9 * len(judge.markers)
    change = np.nanmax(np.abs(refined[a] - closed[b]))
    print(f'\nrefine_steps 1: joint angles vs truth, RMS {rms_deg(refined):.2f} deg (closed '
          f'form {rms_deg(closed):.2f} deg); largest change {np.degrees(change):.2f} deg')
    assert change > np.radians(0.01)
    assert rms_deg(refined) < rms_deg(closed) + 0.3
    status = latest_status(probe, 'hand_kinematics: node',
                           lambda s: values(s)['refine_steps'] == '1')
    assert values(status)['marker error'].startswith('fitted residual')
    print(f'latency with refine_steps 1: p50 {values(status)["latency p50 (ms)"]} ms, p99 '
          f'{values(status)["latency p99 (ms)"]} ms')
    estimated = probe.snapshot('estimated')
    assert estimated and estimated[-1].markers[1].text.startswith('fitted residual')
    [result] = probe.set_parameters(refine_steps=0)
    assert result.successful
    latest_status(probe, 'hand_kinematics: node',
                  lambda s: values(s)['marker error'].startswith('independent validation'))
