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
The node's TF against its own URDF, and ``/tf_static`` after a second identification.

Issue 11, defect 10: the CoR frames on ``/tf`` and the forward kinematics of the URDF the
node writes (yourdfpy), at the JointState the node publishes with the same stamp, agree
within 0.1 mm, also for a calibration with fitted d_k(q_k) (the URDF holds d_k(0)).

Defect 11: some tf2_ros_py versions (0.34 to 0.39, geometry2 #634) keep the FIRST static
transform of a child frame and silently re-send it forever. The node is run with a tf2_ros
that behaves like them (written into a temporary folder at the front of ``PYTHONPATH``), is
identified twice with hands whose bh -> bt differ, and a subscriber that listened all along
and one that joins afterwards must both get the second bh -> bt.
"""

import os
import textwrap
import time

from hand_kinematics.calibration import load_calibration
from hand_kinematics.model.names import CORS, prefixed_joint_names
from hand_kinematics.simulator import random_subject, simulate
from hand_kinematics.urdf import bone_link_name
from node_helpers import NodeProcess, Probe, stamp_seconds
import numpy as np
import pytest
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from scipy.spatial.transform import Rotation
from tf2_msgs.msg import TFMessage

pytestmark = pytest.mark.ros

RATE = 100.0
SEED = 5
#: URDF FK against TF (m, and rotation-matrix entries).
POSITION_TOL = 1e-4
ROTATION_TOL = 1e-4


def _matrix(transform):
    """Return the 4x4 pose of a geometry_msgs/Transform."""
    T = np.eye(4)
    r, p = transform.rotation, transform.translation
    T[:3, :3] = Rotation.from_quat([r.x, r.y, r.z, r.w]).as_matrix()
    T[:3, 3] = (p.x, p.y, p.z)
    return T


def _start(tmp_path, probe, name, env=None, **params):
    params.setdefault('calibration_file', str(tmp_path / f'{name}.yaml'))
    params.setdefault('diagnostics_period', 0.5)
    params.setdefault('qos_reliability', 'reliable')
    params.setdefault('qos_depth', 1000)
    node = NodeProcess(tmp_path / f'{name}.log', params, env=env)
    try:
        probe.wait_for_node(timeout=30.0)
    except AssertionError:
        node.stop()
        raise AssertionError(f'node did not come up:\n{node.log_text()[-3000:]}')
    return node


def test_tf_equals_the_urdf_forward_kinematics(tmp_path):
    pytest.importorskip('yourdfpy')
    import yourdfpy
    subject = random_subject(SEED)
    s1 = simulate('S1', duration=1.5, rate=RATE, noise=0.0002, seed=SEED, subject=subject)
    d2 = simulate('D2', duration=2.0, rate=RATE, noise=0.0003, seed=SEED + 1, subject=subject)
    probe = Probe()
    node = _start(tmp_path, probe, 'urdf', identification_method='table',
                  hand_length=subject.hand_length)
    try:
        probe.publish_frames(s1.markers, t0=1.0, rate=RATE, speed=2.0)
        assert probe.call('identify').success
        # A dynamic trial: d_k(q_k) of degree 2, which the URDF cannot hold (it has d_k(0)).
        assert probe.call('start_recording').success
        probe.publish_frames(d2.markers, t0=10.0, rate=RATE, speed=2.0)
        response = probe.call('stop_recording')
        assert response.success, response.message
        cal = load_calibration(tmp_path / 'urdf.yaml')
        assert any(len(c) > 1 for dc in cal.digits.values() for c in dc.d_poly)
        probe.clear()
        t0 = 30.0
        last = probe.publish_frames(d2.markers, t0=t0, rate=RATE, speed=2.0)
        probe.wait_for_tf_stamp(last)
        probe.wait_until(lambda: any(stamp_seconds(m.header.stamp) >= last - 1e-6
                                     for m in probe.snapshot('joint_states')),
                         what='the last JointState')
    finally:
        node.stop()
        probe.close()
    urdf = yourdfpy.URDF.load(str(tmp_path / 'urdf.urdf'), build_scene_graph=True,
                              load_meshes=False)
    states = {round(stamp_seconds(m.header.stamp), 6): m for m in probe.snapshot('joint_states')}
    worst_p = worst_r = 0.0
    compared = 0
    for msg in probe.snapshot('tf'):
        stamp = round(stamp_seconds(msg.transforms[0].header.stamp), 6)
        state = states.get(stamp)
        if state is None or stamp < t0:
            continue
        cfg = dict.fromkeys(prefixed_joint_names('rh_'), 0.0)
        cfg.update(zip(state.name, state.position))
        urdf.update_cfg(cfg)
        for t in msg.transforms:
            if not t.child_frame_id.startswith('rh_cor_'):
                continue
            assert t.header.frame_id == 'rh_bh'
            cor = t.child_frame_id[len('rh_cor_'):]
            expected = urdf.get_transform(bone_link_name(cor, 'rh_'), 'rh_bh')
            got = _matrix(t.transform)
            worst_p = max(worst_p, np.linalg.norm(got[:3, 3] - expected[:3, 3]))
            worst_r = max(worst_r, np.abs(got[:3, :3] - expected[:3, :3]).max())
            compared += 1
    print(f'\nTF vs the URDF FK at the published JointState: {compared} CoR frames, largest '
          f'position difference {worst_p:.1e} m, rotation-matrix entries {worst_r:.1e}')
    assert compared > 0.8 * len(d2.markers) * len(CORS)
    assert worst_p < POSITION_TOL
    assert worst_r < ROTATION_TOL


#: A tf2_ros whose StaticTransformBroadcaster behaves like tf2_ros_py 0.34-0.39: it keeps the
#: first transform of every child frame and drops later ones (re-publishing the old one).
FAULTY_TF2_ROS = '''
    """Test stand-in: tf2_ros with the static-broadcaster behaviour of tf2_ros_py 0.34-0.39."""
    import sys

    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile
    from tf2_msgs.msg import TFMessage

    print('tf2_ros: the faulty test stand-in', file=sys.stderr, flush=True)


    class TransformBroadcaster:
        def __init__(self, node, qos=None):
            self.pub_tf = node.create_publisher(TFMessage, '/tf', qos or 100)

        def sendTransform(self, transform):
            transforms = transform if isinstance(transform, list) else [transform]
            self.pub_tf.publish(TFMessage(transforms=transforms))


    class StaticTransformBroadcaster:
        def __init__(self, node, qos=None):
            qos = qos or QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL,
                                    history=HistoryPolicy.KEEP_LAST)
            self.pub_tf = node.create_publisher(TFMessage, '/tf_static', qos)
            self.net_message = TFMessage()
            self._child_frame_ids = set()

        def sendTransform(self, transform):
            transforms = transform if isinstance(transform, list) else [transform]
            for t in transforms:
                if t.child_frame_id not in self._child_frame_ids:
                    self._child_frame_ids.add(t.child_frame_id)
                    self.net_message.transforms.append(t)
            self.pub_tf.publish(self.net_message)
'''


def _bt(messages):
    """Return the last rh_bh -> rh_bt pose (4x4) in TFMessages (None if none)."""
    found = None
    for msg in messages:
        for t in msg.transforms:
            if t.child_frame_id == 'rh_bt' and t.header.frame_id == 'rh_bh':
                found = _matrix(t.transform)
    return found


def test_second_identification_reaches_tf_static(tmp_path):
    stub = tmp_path / 'faulty_tf2_ros' / 'tf2_ros'
    stub.mkdir(parents=True)
    (stub / '__init__.py').write_text(textwrap.dedent(FAULTY_TF2_ROS))
    path = os.pathsep.join(p for p in (str(stub.parent), os.environ.get('PYTHONPATH')) if p)
    first = simulate('S1', duration=1.5, rate=RATE, seed=SEED)
    second = simulate('S1', duration=1.5, rate=RATE, seed=SEED + 4, subject=random_subject(3))
    probe = Probe()
    node = _start(tmp_path, probe, 'static', env={'PYTHONPATH': path})
    late = []
    try:
        node.wait_for_log('the faulty test stand-in')
        probe.publish_frames(first.markers, t0=1.0, rate=RATE, speed=2.0)
        assert probe.call('identify').success
        bt_first = load_calibration(tmp_path / 'static.yaml').bt2bh
        probe.wait_until(lambda: _bt(probe.snapshot('tf_static')) is not None,
                         what='the first bh -> bt')
        np.testing.assert_allclose(_bt(probe.snapshot('tf_static')), bt_first, atol=1e-9)
        probe.publish_frames(second.markers, t0=10.0, rate=RATE, speed=2.0)
        assert probe.call('identify').success
        bt_second = load_calibration(tmp_path / 'static.yaml').bt2bh
        assert np.abs(bt_second - bt_first).max() > 1e-3, 'the two hands must differ'
        deadline = time.monotonic() + 10.0
        while (time.monotonic() < deadline and not np.allclose(
                _bt(probe.snapshot('tf_static')), bt_second, atol=1e-9)):
            time.sleep(0.05)
        existing = _bt(probe.snapshot('tf_static'))
        # A subscriber that joins now gets the latched message.
        latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.TRANSIENT_LOCAL)
        probe.node.create_subscription(TFMessage, '/tf_static', late.append, latched)
        probe.wait_until(lambda: late, what='the latched /tf_static of a late subscriber')
        time.sleep(0.3)
    finally:
        node.stop()
        probe.close()
    print(f'\nbh -> bt: largest change of a 4x4 entry between the identifications '
          f'{np.abs(bt_second - bt_first).max():.1e}; both subscribers got the second')
    np.testing.assert_allclose(existing, bt_second, atol=1e-9,
                               err_msg='the existing subscriber kept the first bh -> bt')
    np.testing.assert_allclose(_bt(late), bt_second, atol=1e-9,
                               err_msg='a late subscriber got the first bh -> bt')
    assert all(len({t.child_frame_id for t in m.transforms}) == len(m.transforms)
               for m in late)
