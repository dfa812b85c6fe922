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
After identification the node pushes the new URDF to robot_state_publisher (real DDS).

robot_state_publisher does not exist here (no ROS distro), so the tests start plain rclpy
nodes *named* ``robot_state_publisher`` that declare a ``robot_description`` string
parameter, as the real one does; the hand node sets the parameter through the standard
``rcl_interfaces/srv/SetParameters`` service of ONE of them (issue 11, defect 1): by default
the one in its own namespace, never another namespace's (in a teleoperation graph that is
the robot hand's model), or the one named by ``robot_state_publisher_node``.
"""

import threading
import time

from hand_kinematics.simulator import simulate
from node_helpers import NodeProcess, Probe
import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor

RATE = 100.0


class Holders:
    """Nodes named robot_state_publisher in given namespaces, spun in a thread."""

    def __init__(self, namespaces):
        self.context = Context()
        rclpy.init(context=self.context)
        self.nodes = {}
        self.executor = SingleThreadedExecutor(context=self.context)
        for ns in namespaces:
            node = rclpy.create_node('robot_state_publisher', namespace=ns,
                                     context=self.context)
            node.declare_parameter('robot_description', '')
            self.nodes[ns] = node
            self.executor.add_node(node)
        self._thread = threading.Thread(target=lambda: _spin(self.executor, self.context),
                                        daemon=True)
        self._thread.start()

    def description(self, ns):
        """Return the robot_description of the node in ``ns``."""
        return self.nodes[ns].get_parameter('robot_description').value

    def wait_for_urdf(self, ns, timeout=15.0):
        """Wait until the node in ``ns`` holds a URDF; return it ('' on timeout)."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            text = self.description(ns)
            if '<robot' in text:
                return text
            time.sleep(0.1)
        return ''

    def close(self):
        self.context.try_shutdown()
        self._thread.join(timeout=5.0)


def test_urdf_goes_only_to_the_configured_robot_state_publisher(tmp_path):
    # The human hand under /human; a robot hand's robot_state_publisher under /robot.
    holders = Holders(['/human', '/robot'])
    probe = Probe(target='human/hand_kinematics_node')
    node = NodeProcess(tmp_path / 'node.log',
                       {'calibration_file': str(tmp_path / 'cal.yaml'),
                        'diagnostics_period': 0.3},
                       extra_args=['-r', '__ns:=/human', '-r', 'markers:=/markers'])
    try:
        probe.wait_for_node(timeout=30.0)
        s1 = simulate('S1', duration=1.5, rate=RATE, seed=2)
        probe.publish_frames(s1.markers, t0=1.0, rate=RATE)
        response = probe.call('identify')
        assert response.success, response.message
        assert '/human/robot_state_publisher' in response.message
        description = holders.wait_for_urdf('/human')
        assert 'rh_index_pip_flex' in description, node.log_text()[-2000:]
        time.sleep(1.0)
        assert holders.description('/robot') == '', 'the robot hand model was replaced'
        # Named explicitly: the URDF goes there (and only there).
        [result] = probe.set_parameters(robot_state_publisher_node='/robot/robot_state_publisher')
        assert result.successful, result.reason
        [result] = probe.set_parameters(robot_state_publisher_node='not a node')
        assert not result.successful
        probe.publish_frames(s1.markers, t0=5.0, rate=RATE)
        assert probe.call('identify').success
        assert 'rh_index_pip_flex' in holders.wait_for_urdf('/robot')
    finally:
        node.stop()
        probe.close()
        holders.close()


def test_a_robot_state_publisher_that_starts_later_still_gets_the_urdf(tmp_path):
    # Identification before robot_state_publisher is up: the push waits for it to appear.
    probe = Probe(target='late/hand_kinematics_node')
    node = NodeProcess(tmp_path / 'node.log',
                       {'calibration_file': str(tmp_path / 'cal.yaml'),
                        'diagnostics_period': 0.3},
                       extra_args=['-r', '__ns:=/late', '-r', 'markers:=/markers'])
    holders = None
    try:
        probe.wait_for_node(timeout=30.0)
        s1 = simulate('S1', duration=1.5, rate=RATE, seed=2)
        probe.publish_frames(s1.markers, t0=1.0, rate=RATE)
        response = probe.call('identify')
        assert response.success, response.message
        assert 'not discovered yet' in response.message, response.message
        holders = Holders(['/late'])
        assert 'rh_index_pip_flex' in holders.wait_for_urdf('/late'), node.log_text()[-2000:]
    finally:
        node.stop()
        probe.close()
        if holders is not None:
            holders.close()


def test_identify_pushes_urdf_to_robot_state_publisher(tmp_path):
    context = Context()
    rclpy.init(context=context)
    holder = rclpy.create_node('robot_state_publisher', context=context)
    holder.declare_parameter('robot_description', '')
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(holder)
    spinning = threading.Thread(target=lambda: _spin(executor, context), daemon=True)
    spinning.start()
    probe = Probe()
    node = NodeProcess(tmp_path / 'node.log',
                       {'calibration_file': str(tmp_path / 'cal.yaml'),
                        'diagnostics_period': 0.3})
    try:
        probe.wait_for_node()
        s1 = simulate('S1', duration=1.5, rate=RATE, seed=2)
        probe.publish_frames(s1.markers, t0=1.0, rate=RATE)
        response = probe.call('identify')
        assert response.success, response.message
        deadline = time.monotonic() + 15.0
        description = ''
        while time.monotonic() < deadline and '<robot' not in description:
            description = holder.get_parameter('robot_description').value
            time.sleep(0.1)
        assert '<robot' in description, node.log_text()[-2000:]
        assert 'rh_index_pip_flex' in description
        urdf_file = tmp_path / 'cal.urdf'
        assert urdf_file.read_text() == description
    finally:
        node.stop()
        probe.close()
        context.try_shutdown()
        spinning.join(timeout=5.0)


def _spin(executor, context):
    while context.ok():
        try:
            executor.spin_once(timeout_sec=0.05)
        except Exception:  # noqa: BLE001 - context shut down while spinning
            if not context.ok():
                return
            raise
