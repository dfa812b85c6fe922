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
The ROS 2 standard integration test: the package's launch file, the simulator, a live graph.

``generate_test_description()`` includes ``launch/hand_kinematics.launch.py`` (the node, and
robot_state_publisher where it is installed; no rviz2) from the package's share folder, adds
the ``mocap_simulator`` (the subject holding S1, looped) and signals ``ReadyToTest``. The
active tests then identify the hand through ``/hand_kinematics_node/identify`` and check that
``/joint_states`` and ``/tf`` arrive; after shutdown every process must have exited with 0.

It runs under ``colcon test`` on a distro (launch_testing's pytest plugin) and with
``launch_test test/test_integration_launch.py``. Where launch_testing is absent (the
plain-Python venv) the module is skipped. DDS stays on loopback: the loopback settings of
``scripts/ros_env.sh`` are enforced here too, for runs without ``test/conftest.py``.
"""

import math
import os
from pathlib import Path
import tempfile
import time
import unittest

import pytest

launch_testing = pytest.importorskip('launch_testing')
pytest.importorskip('launch_ros')

import launch_testing.actions  # noqa: E402, I100
import launch_testing.asserts  # noqa: E402
import launch_testing.markers  # noqa: E402

from ament_index_python.packages import (  # noqa: E402, I100
    get_package_prefix, get_package_share_directory, PackageNotFoundError)
from launch import LaunchDescription  # noqa: E402
from launch.actions import IncludeLaunchDescription  # noqa: E402
from launch.launch_description_sources import PythonLaunchDescriptionSource  # noqa: E402
from launch_ros.actions import Node  # noqa: E402
import rclpy  # noqa: E402
from rclpy.context import Context  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402
from std_srvs.srv import Trigger  # noqa: E402
from tf2_msgs.msg import TFMessage  # noqa: E402

REPO_ROOT = Path(__file__).resolve().parent.parent
NODE = '/hand_kinematics_node'
TIMEOUT_S = 60.0

# Loopback only, even when run without conftest.py (launch_test, colcon test).
os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
os.environ['ROS_STATIC_PEERS'] = ''
os.environ.setdefault('FASTDDS_DEFAULT_PROFILES_FILE',
                      str(REPO_ROOT / 'config' / 'fastdds_loopback.xml'))


def _installed(package):
    try:
        get_package_prefix(package)
    except PackageNotFoundError:
        return False
    return True


@pytest.mark.launch_test
@launch_testing.markers.keep_alive
def generate_test_description():
    """Launch the node from hand_kinematics.launch.py and the simulator; then ReadyToTest."""
    share = get_package_share_directory('hand_kinematics')
    calibration = os.path.join(tempfile.mkdtemp(prefix='hk_launch_test_'), 'calibration.yaml')
    main_launch = IncludeLaunchDescription(
        PythonLaunchDescriptionSource(os.path.join(share, 'launch',
                                                   'hand_kinematics.launch.py')),
        launch_arguments={
            'use_rviz': 'false',
            'use_robot_state_publisher': str(_installed('robot_state_publisher')).lower(),
            'calibration_file': calibration,
        }.items())
    simulator = Node(
        package='hand_kinematics', executable='mocap_simulator', name='mocap_simulator',
        output='screen',
        parameters=[{'tasks': ['S1'], 'durations': [20.0], 'loop': True,
                     'wait_for_subscribers': 1}])
    return LaunchDescription([
        main_launch,
        simulator,
        launch_testing.actions.ReadyToTest(),
    ]), {'simulator': simulator}


class TestLiveGraph(unittest.TestCase):
    """Active tests, while the node and the simulator run."""

    @classmethod
    def setUpClass(cls):
        cls.context = Context()
        rclpy.init(context=cls.context)
        cls.node = rclpy.create_node('hk_integration_probe', context=cls.context)
        cls.executor = SingleThreadedExecutor(context=cls.context)
        cls.executor.add_node(cls.node)
        cls.identified = None

    @classmethod
    def tearDownClass(cls):
        cls.executor.shutdown()
        cls.node.destroy_node()
        rclpy.shutdown(context=cls.context)

    def spin_until(self, done, timeout_s=TIMEOUT_S):
        deadline = time.monotonic() + timeout_s
        while not done() and time.monotonic() < deadline:
            self.executor.spin_once(timeout_sec=0.05)
        return done()

    def identify(self):
        """Call ~/identify until it succeeds (frames must fill first); return the answers."""
        cls = type(self)
        if cls.identified is not None:
            return cls.identified
        client = self.node.create_client(Trigger, NODE + '/identify')
        answers = []
        try:
            self.assertTrue(self.spin_until(client.service_is_ready),
                            'no ' + NODE + '/identify service')
            deadline = time.monotonic() + TIMEOUT_S
            while time.monotonic() < deadline:
                future = client.call_async(Trigger.Request())
                self.assertTrue(self.spin_until(future.done), 'identify did not answer')
                answers.append(future.result())
                if answers[-1].success:
                    break
                time.sleep(1.0)
        finally:
            self.node.destroy_client(client)
        cls.identified = answers
        return answers

    def test_1_identify_answers(self):
        answers = self.identify()
        self.assertTrue(answers, 'no answer from ~/identify')
        self.assertTrue(answers[-1].success, [a.message for a in answers])
        self.assertIn('identified', answers[-1].message)

    def test_2_joint_states_arrive(self):
        self.identify()
        received = []
        sub = self.node.create_subscription(JointState, '/joint_states', received.append, 10)
        try:
            self.assertTrue(self.spin_until(lambda: len(received) >= 10),
                            f'{len(received)} JointState messages in {TIMEOUT_S:.0f} s')
        finally:
            self.node.destroy_subscription(sub)
        msg = received[-1]
        self.assertGreater(len(msg.name), 10)
        self.assertEqual(len(msg.name), len(msg.position))
        self.assertTrue(any(math.isfinite(p) for p in msg.position))

    def test_3_tf_arrives(self):
        self.identify()
        frames = set()

        def on_tf(msg):
            frames.update((t.header.frame_id, t.child_frame_id) for t in msg.transforms)

        sub = self.node.create_subscription(TFMessage, '/tf', on_tf, 100)
        try:
            self.assertTrue(self.spin_until(lambda: len(frames) >= 10),
                            f'TF frames seen: {sorted(frames)}')
        finally:
            self.node.destroy_subscription(sub)
        parents = {parent for parent, _ in frames}
        self.assertIn('mocap', parents)  # the simulator's marker frame is the TF root


@launch_testing.post_shutdown_test()
class TestShutdown(unittest.TestCase):
    """After the launch is shut down (SIGINT): every process exited cleanly."""

    def test_exit_codes(self, proc_info):
        launch_testing.asserts.assertExitCodes(proc_info)
