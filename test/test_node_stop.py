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
Clean stop of the three nodes on SIGINT / SIGTERM while data streams (issue 11, defect 3).

Each round starts the hand_kinematics node (calibrated, so it publishes JointState and TF
for every frame), the mocap simulator (publishing at 500 Hz from its own thread) and the
retargeting node (enabled, commanding the robot for every human JointState) as real
processes, floods them with data from a probe node, and then signals all three while they
are busy. Every process must end within a few seconds, with exit code 0 and no traceback.
The signals are: SIGINT, SIGTERM, and two SIGINTs 50 ms apart (a terminal Ctrl-C under
``ros2 launch``, which also forwards SIGINT to its children).
"""

from pathlib import Path
import signal
import subprocess
import threading
import time

from hand_kinematics.calibration import save_calibration
from hand_kinematics.identification import identify_reference
from hand_kinematics.model.names import prefixed_joint_names
from hand_kinematics.simulator import simulate
from node_helpers import NodeProcess, Probe
import pytest
from sensor_msgs.msg import JointState
from std_srvs.srv import SetBool

pytestmark = pytest.mark.ros

URDF = (Path(__file__).resolve().parent / 'data' / 'robot_hands' / 'allegro_hand'
        / 'allegro_hand_right.urdf')
#: The signals of each round (a list: sent in order, 50 ms apart).
ROUNDS = [[signal.SIGINT], [signal.SIGTERM], [signal.SIGINT, signal.SIGINT],
          [signal.SIGTERM], [signal.SIGINT]]
#: Longest time a node may take to stop after the signal (s).
STOP_TIMEOUT = 10.0
#: Longest wait for the nodes to come up (s; generous: the machine may be busy).
START_TIMEOUT = 40.0


class Flood:
    """Publish marker frames and human joint states as fast as the probe can, until stopped."""

    def __init__(self, probe, markers):
        self._probe = probe
        self._payloads = probe.serialise(markers[:100], rate=200.0)
        self._joints = probe.node.create_publisher(JointState, 'joint_states', 100)
        self._trial_q = simulate('D3', duration=1.0, rate=100.0, seed=3).q
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self):
        names = list(prefixed_joint_names('rh_'))
        k = 0
        while not self._stop.is_set():
            for payload in self._payloads[:20]:
                self._probe.pub.publish(payload)
            msg = JointState(name=names,
                             position=[float(v) for v in self._trial_q[k % len(self._trial_q)]])
            msg.header.stamp = self._probe.node.get_clock().now().to_msg()
            self._joints.publish(msg)
            k += 1
            time.sleep(0.004)

    def close(self):
        self._stop.set()
        self._thread.join(5.0)


@pytest.fixture(scope='module')
def calibration_file(tmp_path_factory):
    """Return a calibration file the hand node loads (so it publishes for every frame)."""
    s1 = simulate('S1', duration=0.5, rate=100.0, seed=7)
    path = tmp_path_factory.mktemp('stop') / 'calibration.yaml'
    save_calibration(identify_reference(s1.markers, s1.hand_length, 'right'), str(path))
    return path


def _start_all(tmp_path, calibration_file, round_index):
    procs = {
        'hand_kinematics_node': NodeProcess(
            tmp_path / f'node_{round_index}.log',
            {'calibration_file': str(calibration_file), 'diagnostics_period': 0.2}),
        'mocap_simulator': NodeProcess(
            tmp_path / f'sim_{round_index}.log',
            {'rate': 500.0, 'loop': True, 'tasks': ['D1'], 'durations': [1.0]},
            module='hand_kinematics.ros.simulator_node',
            # Its markers would reach the hand node too: publish them elsewhere.
            extra_args=['-r', 'markers:=sim_markers']),
    }
    procs['hand_retargeting_node'] = NodeProcess(
        tmp_path / f'retarget_{round_index}.log',
        {'robot': 'allegro_right', 'robot_urdf': str(URDF),
         'calibration_file': str(calibration_file), 'hold_rate': 200.0,
         'diagnostics_period': 0.2},
        module='hand_kinematics.ros.retargeting_node')
    return procs


def _wait_until_streaming(probe, procs):
    """Wait until every node is up and busy (the retargeting node enabled)."""
    probe.wait_for_node(timeout=START_TIMEOUT)
    procs['hand_kinematics_node'].wait_for_log('loaded calibration', START_TIMEOUT)
    procs['mocap_simulator'].wait_for_log('frames of D1', START_TIMEOUT)
    client = probe.node.create_client(SetBool, '/hand_retargeting_node/enable')
    try:
        probe.wait_until(client.service_is_ready, START_TIMEOUT, 'the retargeting node')
        future = client.call_async(SetBool.Request(data=True))
        probe.wait_until(future.done, 10.0, '~/enable')
        assert future.result().success
    finally:
        probe.node.destroy_client(client)
    # The hand node publishes JointState for the flood.
    probe.clear()
    probe.wait_until(lambda: len(probe.snapshot('joint_states')) > 20, 10.0,
                     'joint states from the flooded hand node')
    time.sleep(0.3)


def test_all_nodes_stop_cleanly_on_signals_while_streaming(tmp_path, calibration_file):
    probe = Probe()
    flood = Flood(probe, simulate('D2', duration=1.0, rate=200.0, seed=1).markers)
    outcomes = []
    try:
        for round_index, signals in enumerate(ROUNDS):
            procs = _start_all(tmp_path, calibration_file, round_index)
            try:
                _wait_until_streaming(probe, procs)
                for k, sig in enumerate(signals):
                    if k:
                        time.sleep(0.05)
                    for proc in procs.values():
                        if proc.alive:
                            proc.proc.send_signal(sig)
                for name, proc in procs.items():
                    try:
                        code = proc.proc.wait(STOP_TIMEOUT)
                    except subprocess.TimeoutExpired:
                        code = 'did not stop'
                    log = proc.log_text()
                    outcomes.append((name, '+'.join(s.name for s in signals), code,
                                     'Traceback' in log, log))
            finally:
                for proc in procs.values():
                    proc.stop()
    finally:
        flood.close()
        probe.close()
    print()
    for name in ('hand_kinematics_node', 'mocap_simulator', 'hand_retargeting_node'):
        mine = [o for o in outcomes if o[0] == name]
        if mine:
            print(f'{name}: exit codes {[o[2] for o in mine]} for {[o[1] for o in mine]}, '
                  f'{sum(o[3] for o in mine)} tracebacks')
    bad = [o for o in outcomes if o[2] != 0 or o[3]]
    assert not bad, '\n\n'.join(f'{n} after {s}: exit {c}\n{log[-2500:]}'
                                for n, s, c, _, log in bad)
