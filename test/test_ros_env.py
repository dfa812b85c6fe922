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
The test set-up runs real rclpy over loopback DDS, in a ROS domain of its own.

Each round trip is in-process: one rclpy Context, one node, a publisher and a subscriber (or
a service and a client) on a topic name unique to this run, spun until the message arrives or
a timeout passes. The messages are the real generated types: sensor_msgs/JointState,
tf2_msgs/TFMessage (the distro's, or the stand-in from interfaces/tf2_msgs where that is
absent) and std_srvs/Trigger.
"""

import json
import os
from pathlib import Path
import time
import uuid

from conftest import REPO_ROOT, SESSION_ROS_DOMAIN_ID
import numpy as np
import pytest

rclpy = pytest.importorskip('rclpy')

from builtin_interfaces.msg import Time  # noqa: E402, I100
from geometry_msgs.msg import TransformStamped  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.qos import QoSProfile, ReliabilityPolicy  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402
from std_srvs.srv import Trigger  # noqa: E402
from tf2_msgs.msg import TFMessage  # noqa: E402

TIMEOUT_S = 20.0
SEED = 20260101
RELIABLE = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)


def unique_name(stem):
    """Return a ROS name unique to this test run."""
    return '%s_%s' % (stem, uuid.uuid4().hex[:12])


def spin_until(executor, done, publish=None, timeout_s=TIMEOUT_S):
    """Spin ``executor`` until ``done()``; call ``publish()`` every 0.1 s meanwhile."""
    deadline = time.monotonic() + timeout_s
    next_publish = 0.0
    while not done():
        now = time.monotonic()
        if now > deadline:
            return False
        if publish is not None and now >= next_publish:
            publish()  # repeated: messages sent before discovery completes are lost
            next_publish = now + 0.1
        executor.spin_once(timeout_sec=0.02)
    return True


@pytest.fixture
def node_and_executor(ros_context):
    """Yield a node and a single-threaded executor in the test's own context."""
    node = rclpy.create_node(unique_name('hk_env_test'), context=ros_context)
    executor = SingleThreadedExecutor(context=ros_context)
    executor.add_node(node)
    try:
        yield node, executor
    finally:
        executor.shutdown()
        node.destroy_node()


@pytest.mark.ros
def test_environment_keeps_ros_on_loopback(ros_context, ros_domain_id):
    assert os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] == 'LOCALHOST'
    assert os.environ.get('ROS_STATIC_PEERS', '') == ''
    assert os.environ['ROS_DOMAIN_ID'] == str(SESSION_ROS_DOMAIN_ID) == str(ros_domain_id)
    assert 1 <= ros_domain_id <= 232 and ros_domain_id != 0
    assert ros_context.get_domain_id() == ros_domain_id
    profile = Path(os.environ['FASTDDS_DEFAULT_PROFILES_FILE'])
    assert profile.is_file()
    assert '<interface name="127.0.0.1"' in profile.read_text()
    assert rclpy.utilities.get_rmw_implementation_identifier() == 'rmw_fastrtps_cpp'
    default_ros_home = (Path.home() / '.ros').resolve()
    for var in ('ROS_HOME', 'ROS_LOG_DIR'):
        path = Path(os.environ[var]).resolve()
        assert path != default_ros_home and not path.is_relative_to(default_ros_home), var


@pytest.mark.ros
def test_joint_state_round_trip(node_and_executor):
    node, executor = node_and_executor
    rng = np.random.default_rng(SEED)
    names = ['joint_%02d' % i for i in range(26)]
    position = rng.uniform(-1.5, 1.5, size=len(names))
    velocity = rng.normal(size=len(names))
    topic = '/' + unique_name('hk_env_joint_states')
    received = []
    node.create_subscription(JointState, topic, received.append, RELIABLE)
    publisher = node.create_publisher(JointState, topic, RELIABLE)

    msg = JointState()
    msg.header.stamp = Time(sec=1234, nanosec=567890)
    msg.header.frame_id = 'hand_base'
    msg.name = names
    msg.position = position.tolist()
    msg.velocity = velocity.tolist()

    assert spin_until(executor, lambda: received, publish=lambda: publisher.publish(msg)), \
        'no JointState came back within %.0f s' % TIMEOUT_S
    got = received[0]
    assert got.header.frame_id == 'hand_base'
    assert (got.header.stamp.sec, got.header.stamp.nanosec) == (1234, 567890)
    assert list(got.name) == names
    np.testing.assert_array_equal(np.asarray(got.position), position)
    np.testing.assert_array_equal(np.asarray(got.velocity), velocity)
    assert len(got.effort) == 0


@pytest.mark.ros
def test_tf_message_round_trip(node_and_executor):
    node, executor = node_and_executor
    rng = np.random.default_rng(SEED + 1)
    topic = '/' + unique_name('hk_env_tf')
    received = []
    node.create_subscription(TFMessage, topic, received.append, RELIABLE)
    publisher = node.create_publisher(TFMessage, topic, RELIABLE)

    transforms = []
    for i, child in enumerate(['thumb_base', 'index_mcp']):
        t = TransformStamped()
        t.header.stamp = Time(sec=10 + i, nanosec=20)
        t.header.frame_id = 'hand_base'
        t.child_frame_id = child
        t.transform.translation.x, t.transform.translation.y, t.transform.translation.z = \
            rng.normal(scale=0.05, size=3).tolist()
        q = rng.normal(size=4)
        q /= np.linalg.norm(q)
        (t.transform.rotation.x, t.transform.rotation.y, t.transform.rotation.z,
         t.transform.rotation.w) = q.tolist()
        transforms.append(t)
    msg = TFMessage(transforms=transforms)

    assert spin_until(executor, lambda: received, publish=lambda: publisher.publish(msg)), \
        'no TFMessage came back within %.0f s' % TIMEOUT_S
    got = received[0]
    assert [t.child_frame_id for t in got.transforms] == ['thumb_base', 'index_mcp']
    for sent, back in zip(transforms, got.transforms):
        assert back.header.frame_id == 'hand_base'
        assert back.header.stamp == sent.header.stamp
        assert back.transform == sent.transform


@pytest.mark.ros
def test_trigger_service_call(node_and_executor):
    node, executor = node_and_executor
    name = '/' + unique_name('hk_env_trigger')
    calls = []

    def handle(request, response):
        calls.append(request)
        response.success = True
        response.message = 'triggered %d' % len(calls)
        return response

    node.create_service(Trigger, name, handle)
    client = node.create_client(Trigger, name)
    assert spin_until(executor, client.service_is_ready), 'service not discovered in time'
    future = client.call_async(Trigger.Request())
    assert spin_until(executor, future.done), 'no Trigger response within %.0f s' % TIMEOUT_S
    response = future.result()
    assert response.success is True
    assert response.message == 'triggered 1'
    assert len(calls) == 1
    node.destroy_client(client)


def test_tf_message_type_hash_matches_upstream():
    """The TFMessage in use (distro or stand-in) has the upstream ROS 2 Kilted type hash."""
    rosbags_typesys = pytest.importorskip('rosbags.typesys')
    from ament_index_python.packages import get_package_share_directory

    typestore = rosbags_typesys.get_typestore(rosbags_typesys.Stores.ROS2_KILTED)
    upstream = typestore.hash_rihs01('tf2_msgs/msg/TFMessage')
    description = Path(get_package_share_directory('tf2_msgs')) / 'msg' / 'TFMessage.json'
    hashes = {h['type_name']: h['hash_string']
              for h in json.loads(description.read_text())['type_hashes']}
    assert hashes['tf2_msgs/msg/TFMessage'] == upstream
    assert TFMessage.get_fields_and_field_types() == \
        {'transforms': 'sequence<geometry_msgs/TransformStamped>'}


def _tf2_msgs_manifest():
    """Return the package.xml text of the tf2_msgs in use."""
    from ament_index_python.packages import get_package_share_directory
    return (Path(get_package_share_directory('tf2_msgs')) / 'package.xml').read_text()


@pytest.mark.skipif('Stand-in' not in _tf2_msgs_manifest(),
                    reason='the real tf2_msgs of a ROS 2 distro is in use')
def test_stand_in_is_used_only_without_a_distro():
    """In the plain-Python venv, tf2_msgs is the stand-in built from interfaces/tf2_msgs."""
    import tf2_msgs

    manifest = _tf2_msgs_manifest()
    assert manifest == (REPO_ROOT / 'interfaces' / 'tf2_msgs' / 'package.xml').read_text()
    assert Path(tf2_msgs.__file__).resolve().is_relative_to(Path(os.sys.prefix).resolve())
