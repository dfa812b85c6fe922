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
The node reading ``mocap4r2_msgs/Markers`` (``input_type: mocap4r2_markers``) over real DDS.

One calibrated node process (reliable markers subscription, deep queue: nothing is dropped),
with a ``marker_index_map``, serves the module. A seeded, noise-free simulated D2 grasp is
published as Markers messages, as the mocap4r2 drivers publish them:

* by name (Vicon style, ``RHand:`` prefixed): JointState agrees with the simulator's truth
  and TF is parented to the message's ``header.frame_id``;
* by index through the map: the same JointState as by name, value for value;
* with indices the map does not know: a warning names them, the node keeps running and
  still publishes, the markers it knows used as before.
"""

import time

from geometry_msgs.msg import Point
from hand_kinematics.calibration import save_calibration
from hand_kinematics.identification import identify_reference
from hand_kinematics.model.names import JOINTS, LANDMARKS, prefixed_joint_names
from hand_kinematics.simulator import simulate
from node_helpers import NodeProcess, Probe, stamp_seconds, StampClock
import numpy as np
import pytest
from rclpy.qos import QoSProfile, ReliabilityPolicy

mocap4r2_msgs = pytest.importorskip('mocap4r2_msgs.msg')

pytestmark = pytest.mark.ros

SEED = 11
RATE = 100.0
FRAMES = 40
FRAME_ID = 'vicon_world'
#: The topic of the Markers stream (the node's ``markers``, remapped).
MOCAP_TOPIC = 'mocap/markers'
NAMES = list(prefixed_joint_names('rh_'))
PIP_DIP = [i for i, n in enumerate(JOINTS) if n.endswith(('pip_flex', 'dip_flex'))]
#: The driver's marker indices of the 25 landmarks (seeded, not in LANDMARKS order).
INDICES = [int(i) for i in np.random.default_rng(SEED).permutation(200)[:len(LANDMARKS)] + 1]
#: Indices no map entry names.
UNKNOWN = (977, 4242)

Clock = StampClock(RATE)


@pytest.fixture(scope='module')
def trials():
    """S1 (for the calibration) and a D2 grasp of the same simulated hand, noise-free."""
    return {'S1': simulate('S1', duration=0.5, rate=RATE, seed=SEED),
            'D2': simulate('D2', duration=(FRAMES - 1) / RATE, rate=RATE, seed=SEED)}


@pytest.fixture(scope='module')
def probe():
    """Yield the probe node, with a reliable Markers publisher on ``MOCAP_TOPIC``."""
    p = Probe()
    # One participant cannot have two types on one topic (the probe publishes MarkerArray on
    # ``markers``): the node's markers topic is remapped to the drivers' stream.
    p.mocap_pub = p.node.create_publisher(
        mocap4r2_msgs.Markers, MOCAP_TOPIC,
        QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE))
    yield p
    p.close()


@pytest.fixture(scope='module')
def node(tmp_path_factory, trials, probe):
    """Yield the calibrated node process reading Markers."""
    s1 = trials['S1']
    folder = tmp_path_factory.mktemp('mocap')
    calibration = folder / 'calibration.yaml'
    save_calibration(identify_reference(s1.markers, s1.hand_length, 'right'), str(calibration))
    params = {'calibration_file': str(calibration), 'diagnostics_period': 0.3,
              'qos_reliability': 'reliable', 'qos_depth': 1000,
              'publish_markers_estimated': False, 'input_type': 'mocap4r2_markers',
              'marker_index_map': [f'{i}={name}' for i, name in zip(INDICES, LANDMARKS)]}
    proc = NodeProcess(folder / 'node.log', params, extra_args=['-r', f'markers:={MOCAP_TOPIC}'])
    try:
        probe.wait_until(lambda: probe.mocap_pub.get_subscription_count() > 0, 30.0,
                         'the node to subscribe markers (mocap4r2_msgs/Markers)')
        proc.wait_for_log('loaded calibration', 30.0)
    except AssertionError:
        proc.stop()
        raise
    yield proc
    proc.stop()


def markers_msg(frame, t, by='name', extra=()):
    """Return the Markers message of one (25, 3) frame stamped ``t`` (s)."""
    Marker = mocap4r2_msgs.Marker
    msg = mocap4r2_msgs.Markers()
    sec = int(t)
    msg.header.stamp.sec, msg.header.stamp.nanosec = sec, int(round((t - sec) * 1e9))
    msg.header.frame_id = FRAME_ID
    msg.frame_number = int(round(t * RATE))
    for name, index, xyz in zip(LANDMARKS, INDICES, frame):
        point = Point(x=float(xyz[0]), y=float(xyz[1]), z=float(xyz[2]))
        if by == 'name':
            marker = Marker(id_type=Marker.USE_NAME, marker_name=f'RHand:{name}',
                            translation=point)
        else:
            marker = Marker(id_type=Marker.USE_INDEX, marker_index=index, translation=point)
        msg.markers.append(marker)
    for index, xyz in extra:
        msg.markers.append(Marker(id_type=Marker.USE_INDEX, marker_index=index,
                                  translation=Point(x=xyz[0], y=xyz[1], z=xyz[2])))
    return msg


def send(probe, msgs, t0):
    """Publish messages (paced at RATE); wait until the last one's TF arrived."""
    start = time.monotonic()
    for i, msg in enumerate(msgs):
        probe.mocap_pub.publish(msg)
        delay = start + (i + 1) / RATE - time.monotonic()
        if delay > 0:
            time.sleep(delay)
    probe.wait_for_tf_stamp(t0 + (len(msgs) - 1) / RATE, timeout=20.0)


def stream(probe, frames, edit=None, **kwargs):
    """Send ``frames`` as Markers; return ``{frame index: JointState}``."""
    probe.clear()
    t0 = Clock.take(len(frames))
    msgs = [markers_msg(f, t0 + i / RATE, **kwargs) for i, f in enumerate(frames)]
    if edit is not None:
        for msg in msgs:
            edit(msg)
    send(probe, msgs, t0)
    out = {}
    for msg in probe.snapshot('joint_states'):
        i = int(round((stamp_seconds(msg.header.stamp) - t0) * RATE))
        if 0 <= i < len(frames):
            out[i] = msg
    return out, t0


@pytest.fixture(scope='module')
def named(node, probe, trials):
    """Return the JointStates of the D2 frames sent by name, and the parents of rh_bh."""
    states, t0 = stream(probe, trials['D2'].markers, by='name')
    parents = {t.header.frame_id for m in probe.snapshot('tf') for t in m.transforms
               if t.child_frame_id == 'rh_bh'}
    return states, parents


def test_named_markers_give_joint_states_matching_the_truth(named, trials):
    states, parents = named
    d2 = trials['D2']
    assert len(states) == FRAMES
    assert parents == {FRAME_ID}
    errors = []
    for i, msg in states.items():
        assert list(msg.name) == NAMES
        errors.append(np.asarray(msg.position) - d2.q[i])
    errors = np.degrees(np.array(errors))
    worst = np.abs(errors[:, PIP_DIP]).max()
    print(f'\nMarkers by name vs the simulator truth: PIP/DIP worst {worst:.3f} deg, all joints '
          f'RMS {np.sqrt(np.mean(errors ** 2)):.3f} deg over {FRAMES} frames')
    assert worst < 1.0, f'PIP/DIP error {worst:.3f} deg'


def test_indices_through_the_map_equal_names(named, node, probe, trials):
    states, _ = stream(probe, trials['D2'].markers, by='index')
    assert sorted(states) == sorted(named[0])
    for i, msg in states.items():
        assert list(msg.name) == list(named[0][i].name)
        np.testing.assert_array_equal(msg.position, named[0][i].position)


def test_unknown_indices_are_warned_and_ignored(named, node, probe, trials):
    frames = trials['D2'].markers
    tip5 = LANDMARKS.index('Tip5')

    def unmap_tip5(msg):
        msg.markers[tip5].marker_index = UNKNOWN[0]

    # Tip5 under an unknown index, and a stray marker of another unknown index.
    states, _ = stream(probe, frames, edit=unmap_tip5, by='index',
                       extra=[(UNKNOWN[1], (0.5, 0.5, 0.5))])
    log = node.wait_for_log(f'index {UNKNOWN[1]} not in marker_index_map')
    assert f'index {UNKNOWN[0]} not in marker_index_map' in log
    assert node.alive
    assert len(states) == FRAMES
    for i, msg in states.items():
        # The little finger lacks its tip: its joints are left out, the others are as before.
        assert '_little_' not in ' '.join(msg.name) and msg.name
        reference = dict(zip(named[0][i].name, named[0][i].position))
        np.testing.assert_array_equal(msg.position, [reference[n] for n in msg.name])
    # The node goes on with known markers.
    again, _ = stream(probe, frames[:5], by='index')
    assert len(again) == 5 and node.alive


def test_index_map_changes_at_run_time(named, node, probe, trials):
    frames = trials['D2'].markers[:10]
    tip5 = LANDMARKS.index('Tip5')

    def unmap_tip5(msg):
        msg.markers[tip5].marker_index = UNKNOWN[0]

    bad = probe.set_parameters(marker_index_map=['1=BH0', '1=BHx'])
    assert not bad[0].successful and 'mapped twice' in bad[0].reason
    entries = [f'{i}={name}' for i, name in zip(INDICES, LANDMARKS) if name != 'Tip5']
    (result,) = probe.set_parameters(marker_index_map=entries + [f'{UNKNOWN[0]}=Tip5'])
    assert result.successful, result.reason
    states, _ = stream(probe, frames, edit=unmap_tip5, by='index')
    assert len(states) == len(frames)
    for i, msg in states.items():
        assert list(msg.name) == NAMES
        np.testing.assert_array_equal(msg.position, named[0][i].position)
