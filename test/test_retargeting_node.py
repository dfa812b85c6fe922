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
"""The hand_retargeting_node in its own process, over real (loopback) DDS."""

import os
from pathlib import Path
import py_compile
import subprocess
import sys
import time

from diagnostic_msgs.msg import DiagnosticArray
from hand_kinematics.model.names import JOINTS, prefixed_joint_names
from hand_kinematics.retargeting import RobotModel
from hand_kinematics.simulator import simulate
import numpy as np
import pytest
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray
from std_srvs.srv import SetBool

pytestmark = pytest.mark.ros

REPO = Path(__file__).resolve().parent.parent
ROBOT_DIR = REPO / 'test' / 'data' / 'robot_hands'
URDF = ROBOT_DIR / 'allegro_hand' / 'allegro_hand_right.urdf'
NODE = '/hand_retargeting_node'
TIMEOUT = 0.3   # s, the node's stale-input timeout in these tests
RATE = 50.0     # Hz of the human joint states sent


class Harness:
    """The node in a subprocess, and a test node that talks to it."""

    def __init__(self, context, output='joint_state', tmp_path=None):
        args = [sys.executable, '-m', 'hand_kinematics.ros.retargeting_node', '--ros-args',
                '-p', 'robot:=allegro_right', '-p', f'robot_urdf:={URDF}',
                '-p', f'output:={output}', '-p', f'timeout:={TIMEOUT}',
                '-p', 'hold_rate:=20.0', '-p', 'diagnostics_period:=0.2',
                '-p', f'calibration_file:={tmp_path / "none.yaml"}']
        self.proc = subprocess.Popen(args, env=dict(os.environ), stdout=subprocess.PIPE,
                                     stderr=subprocess.STDOUT, text=True)
        self.node = Node('retargeting_test', context=context)
        self.commands = []
        self.diagnostics = []
        msg_type, topic = {
            'joint_state': (JointState, f'{NODE}/joint_command'),
            'float64_multi_array': (Float64MultiArray, '/forward_position_controller/commands'),
        }.get(output, (None, '/joint_trajectory_controller/joint_trajectory'))
        if msg_type is None:
            from trajectory_msgs.msg import JointTrajectory
            msg_type = JointTrajectory
        self.node.create_subscription(
            msg_type, topic, lambda m: self.commands.append((time.monotonic(), m)), 100)
        self.node.create_subscription(
            DiagnosticArray, '/diagnostics', lambda m: self.diagnostics.append(m), 100)
        self.pub = self.node.create_publisher(JointState, 'joint_states', 10)
        self.enable_client = self.node.create_client(SetBool, f'{NODE}/enable')
        self.executor = SingleThreadedExecutor(context=context)
        self.executor.add_node(self.node)
        trial = simulate('D3', side='right', duration=4.0, rate=RATE, seed=4)
        self.q = trial.q
        self.k = 0
        # Generous: on an empty numba cache the node compiles its solve kernel at start.
        deadline = time.monotonic() + 120.0
        while not self.enable_client.service_is_ready():
            assert self.proc.poll() is None, self.proc.stdout.read()
            assert time.monotonic() < deadline, 'the node did not come up'
            self.spin(0.1)
        self.spin(0.3)

    def spin(self, seconds):
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.executor.spin_once(timeout_sec=0.01)

    def stream(self, seconds, drop=()):
        """Send human joint states at RATE for ``seconds``, without the ``drop`` digits."""
        names = prefixed_joint_names('rh_')
        keep = [i for i, j in enumerate(JOINTS) if j.split('_')[0] not in drop]
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            msg = JointState()
            msg.header.stamp = self.node.get_clock().now().to_msg()
            msg.name = [names[i] for i in keep]
            msg.position = [float(self.q[self.k % len(self.q), i]) for i in keep]
            self.pub.publish(msg)
            self.k += 1
            self.spin(1.0 / RATE)

    def enable(self, on=True):
        future = self.enable_client.call_async(SetBool.Request(data=on))
        deadline = time.monotonic() + 5.0
        while not future.done() and time.monotonic() < deadline:
            self.executor.spin_once(timeout_sec=0.05)
        assert future.done() and future.result().success

    def close(self):
        self.executor.shutdown()
        self.node.destroy_node()
        self.proc.terminate()
        try:
            self.proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait()


def positions(msg):
    if isinstance(msg, JointState):
        return np.array(msg.position)
    if isinstance(msg, Float64MultiArray):
        return np.array(msg.data)
    return np.array(msg.points[0].positions)


def last_message(diagnostics):
    return diagnostics[-1].status[0].message if diagnostics else ''


def test_enable_limits_stale_hold_and_missing_digits(ros_context, tmp_path):
    model = RobotModel(URDF)
    h = Harness(ros_context, tmp_path=tmp_path)
    try:
        # 1. Before ~/enable: nothing is published, diagnostics say it waits.
        h.stream(0.8)
        assert h.commands == []
        assert 'waiting for ~/enable' in last_message(h.diagnostics)
        # 2. Enabled: commands follow, within the limits, named like the URDF's joints.
        h.enable(True)
        h.stream(1.5)
        assert len(h.commands) > 20
        msg = h.commands[-1][1]
        assert list(msg.name) == list(model.joint_names)
        q = np.array([positions(m) for _, m in h.commands])
        assert np.isfinite(q).all()
        assert (q >= model.lower - 1e-9).all() and (q <= model.upper + 1e-9).all()
        assert np.ptp(q, axis=0).max() > 0.1, 'the commands do not follow the hand'
        # Velocity limit (3 rad/s default): no step beyond 3 rad/s x MAX_DT.
        assert np.abs(np.diff(q, axis=0)).max() <= 3.0 * 0.1 + 1e-9
        # 3. Stale input: the last command is held (re-published) and diagnostics say so.
        last = positions(h.commands[-1][1])
        n = len(h.commands)
        h.spin(TIMEOUT + 0.8)
        held = [positions(m) for _, m in h.commands[n:]]
        assert len(held) >= 3
        for p in held:
            np.testing.assert_array_equal(p, last)
        assert 'stale' in last_message(h.diagnostics)
        # 4. Missing index digit: the index joints hold, the other fingers follow.
        n = len(h.commands)
        h.stream(1.5, drop=('index',))
        q = np.array([positions(m) for _, m in h.commands[n:]])
        index = [model.joint_names.index(f'joint_{k}.0') for k in range(4)]
        others = [i for i in range(model.n) if i not in index]
        assert len(q) > 20
        assert np.ptp(q[:, index], axis=0).max() == 0.0
        assert np.ptp(q[:, others], axis=0).max() > 0.05
        assert 'index' in last_message(h.diagnostics)
        # 5. Disabled again: nothing more.
        h.enable(False)
        h.spin(0.2)
        n = len(h.commands)
        h.stream(0.5)
        assert len(h.commands) == n
    finally:
        h.close()


@pytest.mark.parametrize('output', ['float64_multi_array', 'joint_trajectory'])
def test_output_modes(output, ros_context, tmp_path):
    if output == 'joint_trajectory':
        pytest.importorskip('trajectory_msgs.msg', reason='trajectory_msgs is not installed')
    h = Harness(ros_context, output=output, tmp_path=tmp_path)
    try:
        h.enable(True)
        h.stream(1.0)
        assert len(h.commands) > 10
        msg = h.commands[-1][1]
        n = len(RobotModel(URDF).joint_names)
        if output == 'float64_multi_array':
            assert isinstance(msg, Float64MultiArray)
            assert len(msg.data) == n
        else:
            assert type(msg).__name__ == 'JointTrajectory'
            assert len(msg.joint_names) == n and len(msg.points) == 1
            t = msg.points[0].time_from_start
            assert t.sec + t.nanosec * 1e-9 == pytest.approx(0.05)
    finally:
        h.close()


def test_bad_configuration_is_refused(ros_context):
    from hand_kinematics.ros.retargeting_node import HandRetargetingNode
    from rclpy.parameter import Parameter
    with pytest.raises(ValueError, match="unknown robot 'barrett_right'"):
        HandRetargetingNode(context=ros_context, parameter_overrides=[
            Parameter('robot', value='barrett_right'), Parameter('robot_urdf', value='x')])
    with pytest.raises(ValueError, match='robot_urdf is required'):
        HandRetargetingNode(context=ros_context)
    from rclpy.exceptions import InvalidParameterValueException
    with pytest.raises(InvalidParameterValueException, match='output must be one of'):
        HandRetargetingNode(context=ros_context, parameter_overrides=[
            Parameter('output', value='twist'), Parameter('robot_urdf', value='x')])


def test_launch_file_compiles(tmp_path):
    py_compile.compile(str(REPO / 'launch' / 'teleop.launch.py'),
                       cfile=str(tmp_path / 'teleop.pyc'), doraise=True)
