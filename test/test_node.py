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
The hand_kinematics node over real rclpy and loopback DDS.

The node runs in its own process (:class:`node_helpers.NodeProcess`); a probe node in this
process publishes simulated marker frames and checks what comes back. One node process is
shared by most tests of this module (they run in file order and build on each other's state:
not identified -> identified -> bad input -> recording -> reset); restarts, a corrupt file and
an unwritable folder use processes of their own.
"""

import os
import subprocess
import threading

from hand_kinematics.calibration import load_calibration, save_calibration
from hand_kinematics.io import atomic as atomic_module
from hand_kinematics.model.names import CORS, DIGITS, JOINTS, LANDMARKS, prefixed_joint_names
from hand_kinematics.simulator import simulate
from node_helpers import latest_status, NodeProcess, Probe, stamp_seconds, StampClock, values
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

pytestmark = pytest.mark.ros

SEED = 5
RATE = 100.0
NAMES = list(prefixed_joint_names('rh_'))


@pytest.fixture(scope='module')
def trials():
    """Noise-free simulated trials of one right hand (same seed: same hand, same pose)."""
    return {
        'S1': simulate('S1', duration=1.3, rate=RATE, seed=SEED),
        'D1': simulate('D1', duration=1.5, rate=RATE, seed=SEED),
        'D2': simulate('D2', duration=2.0, rate=RATE, seed=SEED),
    }


@pytest.fixture(scope='module')
def workdir(tmp_path_factory):
    """Folder of this module's calibration files and node logs."""
    return tmp_path_factory.mktemp('node')


@pytest.fixture(scope='module')
def probe():
    """Yield the probe node (own Context) shared by the module."""
    p = Probe()
    yield p
    p.close()


def start_node(workdir, name, probe, **params):
    """Start a node process logging to ``<workdir>/<name>.log`` and wait until it is up."""
    params.setdefault('diagnostics_period', 0.3)
    node = NodeProcess(workdir / f'{name}.log', params)
    try:
        probe.wait_for_node()
    except AssertionError:
        node.stop()
        raise AssertionError(f'node did not come up:\n{node.log_text()[-3000:]}')
    return node


@pytest.fixture(scope='module')
def node(workdir, probe):
    """Yield the shared node process (calibration in ``workdir/main/calibration.yaml``)."""
    path = workdir / 'main' / 'calibration.yaml'
    path.parent.mkdir()  # a calibration_file must be in an existing folder
    proc = start_node(workdir, 'main', probe, calibration_file=str(path), qos_depth=50)
    yield proc
    proc.stop()


#: Marker stamps that keep increasing across this module's tests (s).
Clock = StampClock(RATE)


def send(probe, markers, wait=True, **kwargs):
    """Publish frames paced at RATE with fresh stamps; wait for the node to catch up."""
    t0 = Clock.take(len(markers))
    last = probe.publish_frames(markers, t0=t0, rate=RATE, **kwargs)
    if wait:
        probe.wait_for_tf_stamp(last - 0.05)
    return t0, last


def tf_by_stamp(probe):
    """Return ``{stamp: {child: (parent, 4x4)}}`` of every /tf message received."""
    out = {}
    for msg in probe.snapshot('tf'):
        for t in msg.transforms:
            T = np.eye(4)
            r, p = t.transform.rotation, t.transform.translation
            T[:3, :3] = Rotation.from_quat([r.x, r.y, r.z, r.w]).as_matrix()
            T[:3, 3] = (p.x, p.y, p.z)
            out.setdefault(round(stamp_seconds(t.header.stamp), 6), {})[t.child_frame_id] = (
                t.header.frame_id, T)
    return out


# ----------------------------------------------------------------------- in-process, no DDS

def test_failed_write_leaves_old_file(tmp_path, monkeypatch):
    s1 = simulate('S1', duration=0.3, seed=1)
    from hand_kinematics.identification import identify_reference
    cal = identify_reference(s1.markers, s1.hand_length, 'right')
    path = tmp_path / 'cal.yaml'
    save_calibration(cal, path)
    before = path.read_bytes()

    def failing_fsync(fd):
        raise OSError(28, 'No space left on device (simulated)')
    monkeypatch.setattr(atomic_module.os, 'fsync', failing_fsync)
    cal.hand_length = 0.2
    with pytest.raises(OSError, match='simulated'):
        save_calibration(cal, path)
    assert path.read_bytes() == before
    assert sorted(os.listdir(tmp_path)) == ['cal.yaml']  # no temporary file left behind
    assert load_calibration(path).hand_length == pytest.approx(s1.hand_length)


# ----------------------------------------------------------------------- the shared node

def test_identify_refuses_without_data(node, probe):
    response = probe.call('identify')
    assert not response.success
    assert 'no marker data' in response.message


def test_before_identification(node, probe, trials):
    probe.clear()
    t0, last = send(probe, trials['S1'].markers[:40])
    tf = tf_by_stamp(probe)
    assert round(t0, 6) in tf
    parent, T = tf[round(t0, 6)]['rh_bh']
    assert parent == 'mocap'
    # {BH} origin is BH0.
    np.testing.assert_allclose(T[:3, 3], trials['S1'].markers[0, LANDMARKS.index('BH0')],
                               atol=1e-9)
    assert all(set(children) == {'rh_bh'} for children in tf.values())
    assert probe.snapshot('joint_states') == []
    status = latest_status(probe, 'hand_kinematics: index')
    assert 'not identified: call ~/identify with the hand still and flat (S1)' in status.message
    node_status = latest_status(probe, 'hand_kinematics: node')
    assert values(node_status)['identified'] == 'no'
    names = {s.name for arr in probe.snapshot('diagnostics') for s in arr.status}
    assert {f'hand_kinematics: {d}' for d in DIGITS} <= names


def test_identify_refuses_moving_hand(node, probe, trials):
    send(probe, trials['D1'].markers)
    response = probe.call('identify')
    assert not response.success
    assert 'not still' in response.message and ' mm ' in response.message


def test_identify_and_accuracy(node, probe, trials, workdir):
    send(probe, trials['S1'].markers)
    response = probe.call('identify')
    assert response.success, response.message
    path = workdir / 'main' / 'calibration.yaml'
    assert str(path) in response.message and path.is_file()
    assert load_calibration(path).side == 'right'
    # Static {BH} -> {BT} (transient local: arrives even if it was sent before we asked).
    probe.wait_until(lambda: any(t.child_frame_id == 'rh_bt' and t.header.frame_id == 'rh_bh'
                                 for m in probe.snapshot('tf_static') for t in m.transforms),
                     what='the static rh_bh -> rh_bt transform')

    probe.clear()
    d2 = trials['D2']
    t0, last = send(probe, d2.markers)
    probe.wait_until(lambda: any(stamp_seconds(m.header.stamp) >= last - 0.05
                                 for m in probe.snapshot('joint_states')), what='joint states')
    states = probe.snapshot('joint_states')
    assert len(states) > 0.8 * len(d2.markers)
    pip_dip = [i for i, n in enumerate(JOINTS) if n.endswith(('pip_flex', 'dip_flex'))]
    worst = 0.0
    for msg in states:
        assert list(msg.name) == NAMES
        assert msg.header.frame_id == ''
        i = int(round((stamp_seconds(msg.header.stamp) - t0) * RATE))
        err = np.degrees(np.abs(np.asarray(msg.position)[pip_dip] - d2.q[i, pip_dip]))
        worst = max(worst, err.max())
    assert worst < 1.0, f'PIP/DIP error {worst:.3f} deg'

    tf = tf_by_stamp(probe)
    checked = 0
    worst = 0.0
    for stamp, children in tf.items():
        i = int(round((stamp - t0) * RATE))
        if not 0 <= i < len(d2.markers):
            continue
        parent, w_bh = children['rh_bh']
        assert parent == 'mocap'
        for k, cor in enumerate(CORS):
            p, bh_cor = children[f'rh_cor_{cor}']
            assert p == 'rh_bh'
            worst = max(worst, np.linalg.norm((w_bh @ bh_cor)[:3, 3] - d2.cors[i, k]))
        checked += 1
    assert checked > 0.8 * len(d2.markers)
    assert worst < 1e-3, f'CoR error {worst * 1e3:.3f} mm'
    assert set(next(iter(tf.values()))) == {'rh_bh'} | {f'rh_cor_{c}' for c in CORS}
    # ~/markers_estimated is throttled (30 Hz of 100 Hz input) and has three namespaces.
    estimated = probe.snapshot('estimated')
    assert 0 < len(estimated) < 0.6 * len(states)
    assert [m.ns for m in estimated[-1].markers] == ['measured', 'estimated', 'cors']
    # The latency of a diagnostics period in which frames were processed (a period without
    # frames reports nan).
    status = latest_status(probe, 'hand_kinematics: node',
                           lambda s: values(s)['identified'] == 'yes'
                           and int(values(s)['frames processed']) > 0)
    assert float(values(status)['latency p99 (ms)']) > 0.0


def test_missing_digit_nan_unknown_duplicate(node, probe, trials):
    d2 = trials['D2'].markers[:60]
    labels = list(LANDMARKS) + ['Wand1', 'MCP5']  # an unknown label, MCP5 twice
    frames = np.concatenate([d2, d2[:, :2] * 0 + 1.0], axis=1)
    frames[:, LANDMARKS.index('DIP3')] = np.nan    # middle finger invalid (NaN position)
    probe.clear()
    send(probe, frames, labels=labels)
    states = probe.wait_until(lambda: probe.snapshot('joint_states'), what='joint states')
    for msg in states:
        assert not any('middle' in n or 'little' in n for n in msg.name)
        assert 'rh_index_dip_flex' in msg.name and 'rh_ring_dip_flex' in msg.name
        assert np.isfinite(msg.position).all()
    status = latest_status(probe, 'hand_kinematics: node',
                           lambda s: 'Wand1' in s.message)
    assert 'duplicate labels: MCP5' in status.message
    assert 'NaN/inf positions: DIP3' in status.message
    middle = latest_status(probe, 'hand_kinematics: middle', lambda s: 'DIP3' in s.message)
    assert middle.level == b'\x02' and 'missing markers' in middle.message
    assert latest_status(probe, 'hand_kinematics: index',
                         lambda s: values(s)['frames valid'] != '0').level == b'\x00'


def test_empty_message_and_millimetres(node, probe, trials):
    from visualization_msgs.msg import MarkerArray
    for _ in range(5):
        probe.pub.publish(MarkerArray())
    status = latest_status(probe, 'hand_kinematics: node',
                           lambda s: 'empty MarkerArray' in s.message)
    assert status.level == b'\x01'
    # Millimetres with unit_scale 1: rejected, diagnosed.
    frames = trials['D2'].markers[:30]
    send(probe, frames, wait=False, scale=1000.0)
    status = latest_status(probe, 'hand_kinematics: node',
                           lambda s: 'millimetres?' in s.message)
    assert status.level == b'\x02' and 'unit_scale' in status.message
    assert 'millimetres?' in node.log_text()
    # unit_scale 0.001: the same data work.
    [result] = probe.set_parameters(unit_scale=0.001)
    assert result.successful
    probe.clear()
    send(probe, frames, scale=1000.0)
    probe.wait_until(lambda: probe.snapshot('joint_states'), what='joint states from mm data')
    assert list(probe.snapshot('joint_states')[-1].name) == NAMES
    [result] = probe.set_parameters(unit_scale=1.0)
    assert result.successful


def test_frame_id_change(node, probe, trials):
    probe.clear()
    send(probe, trials['D2'].markers[:20], frame_id='vicon_world')
    tf = tf_by_stamp(probe)
    assert {children['rh_bh'][0] for children in tf.values()} == {'vicon_world'}
    status = latest_status(probe, 'hand_kinematics: node',
                           lambda s: 'marker frame changed' in s.message)
    assert 'mocap -> vicon_world' in status.message
    send(probe, trials['D2'].markers[:10])  # back to 'mocap'


def test_rejects_bad_parameters(node, probe):
    cases = {'side': 'middle', 'unit_scale': 0.0, 'hand_length': 1.83, 'label_source': 'id',
             'label_map': ['Tip2'], 'offsets__index_pip': 0.5, 'thumb_dof': 3,
             'identification_method': 'guess', 'refine_steps': 11}
    for name, value in cases.items():
        [result] = probe.set_parameters(**{name: value})
        assert not result.successful, name
        assert result.reason, name
    [result] = probe.set_parameters(qos_depth=3)
    assert not result.successful  # read-only


def test_flood(node, probe, trials):
    frames = np.tile(trials['D2'].markers, (10, 1, 1))[:2000].copy()
    frames[:, LANDMARKS.index('PIP2')] = np.nan  # index invalid, the others fine
    payloads = probe.serialise(frames, t0=Clock.take(len(frames)), rate=RATE)
    probe.clear()
    flood = threading.Thread(target=probe.publish_raw, args=(payloads,))
    flood.start()
    try:
        # The node still answers a service during the flood (and refuses: the flood frames
        # lack PIP2, or too few of them have arrived yet).
        response = probe.call('identify', timeout=30.0)
        assert not response.success and response.message
    finally:
        flood.join(60.0)
    assert node.alive
    status = latest_status(probe, 'hand_kinematics: index', lambda s: 'PIP2' in s.message,
                           timeout=20.0)
    assert 'missing markers' in status.message
    states = probe.wait_until(lambda: probe.snapshot('joint_states'), what='joint states')
    assert all('rh_index_pip_flex' not in m.name and 'rh_thumb_ip_flex' in m.name
               for m in states)
    assert node.alive


def test_recording_fits_dynamic_model(node, probe, trials, workdir):
    # The table-based d_k(q_k) fits (identification from motion: test_node_identify.py).
    [result] = probe.set_parameters(identification_method='table')
    assert result.successful, result.reason
    assert probe.call('start_recording').success
    send(probe, trials['D2'].markers)
    response = probe.call('stop_recording')
    assert response.success, response.message
    assert 'degree 2' in response.message
    cal = load_calibration(workdir / 'main' / 'calibration.yaml')
    assert cal.info['dynamic_frames'] > 100
    assert probe.call('stop_recording').success is False


# ----------------------------------------------------------------------- other processes

def test_calibration_persists_across_restart(node, probe, trials, workdir):
    path = workdir / 'main' / 'calibration.yaml'
    assert path.is_file()
    node.stop()
    second = start_node(workdir, 'restart', probe, calibration_file=str(path))
    try:
        second.wait_for_log('loaded calibration')
        # A loaded calibration brings no S1 frames: no identification from motion yet.
        response = probe.call('start_recording')
        assert not response.success and 'no reference posture S1' in response.message
        probe.clear()
        send(probe, trials['D2'].markers[:40])
        states = probe.wait_until(lambda: probe.snapshot('joint_states'), what='joint states')
        assert list(states[-1].name) == NAMES
        check_unwritable_folder(second, probe, trials, path)
        # ~/reset forgets the calibration in memory only.
        before = path.read_bytes()
        response = probe.call('reset')
        assert response.success and 'left untouched' in response.message
        probe.clear()
        send(probe, trials['D2'].markers[:20])
        assert probe.snapshot('joint_states') == []
        assert path.read_bytes() == before
    finally:
        second.stop()


def _set_immutable(folder, on):
    """Make ``folder`` unwritable (chattr +i as root, chmod otherwise); False if impossible."""
    if os.geteuid() == 0:
        flag = '+i' if on else '-i'
        return subprocess.run(['chattr', flag, str(folder)], capture_output=True).returncode == 0
    os.chmod(folder, 0o555 if on else 0o755)
    return True


def check_unwritable_folder(node, probe, trials, path):
    """Identify with the calibration folder unwritable: the old file stays, the log says so."""
    before = path.read_bytes()
    assert _set_immutable(path.parent, True), 'cannot make the calibration folder unwritable'
    try:
        send(probe, trials['S1'].markers)
        response = probe.call('identify')
        assert not response.success
        assert 'NOT saved' in response.message and 'unchanged' in response.message
        node.wait_for_log('could not write the calibration')
    finally:
        _set_immutable(path.parent, False)
    assert path.read_bytes() == before
    assert os.listdir(path.parent) == [path.name] or all(
        not f.endswith('.tmp') for f in os.listdir(path.parent))
    status = latest_status(probe, 'hand_kinematics: node',
                           lambda s: 'NOT saved' in values(s)['calibration save'])
    assert status.level != b'\x00'


def test_corrupt_calibration_file(workdir, probe, trials):
    source = workdir / 'main' / 'calibration.yaml'
    text = source.read_text()
    assert 'hand_length:' in text
    bad = workdir / 'corrupt' / 'calibration.yaml'
    bad.parent.mkdir()
    lines = [('hand_length: not-a-number' if line.startswith('hand_length:') else line)
             for line in text.splitlines()]
    bad.write_text('\n'.join(lines) + '\n')
    before = bad.read_bytes()
    proc = start_node(workdir, 'corrupt', probe, calibration_file=str(bad))
    try:
        log = proc.wait_for_log('is invalid')
        assert 'hand_length' in log
        probe.clear()
        send(probe, trials['S1'].markers[:20])
        assert probe.snapshot('joint_states') == []
        status = latest_status(probe, 'hand_kinematics: node',
                               lambda s: 'INVALID' in values(s)['calibration'])
        assert 'hand_length' in values(status)['calibration']
        assert proc.alive
    finally:
        proc.stop()
    assert bad.read_bytes() == before
