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
"""A left hand through the node over real DDS: lh_ names, angles against the truth."""

from hand_kinematics.model.names import JOINTS, prefixed_joint_names
from hand_kinematics.simulator import simulate
from node_helpers import NodeProcess, Probe, stamp_seconds
import numpy as np

RATE = 100.0


def test_left_hand_joint_states_match_truth(tmp_path):
    probe = Probe()
    node = NodeProcess(tmp_path / 'node.log',
                       {'calibration_file': str(tmp_path / 'cal.yaml'), 'side': 'left',
                        'diagnostics_period': 0.3, 'qos_depth': 50})
    try:
        probe.wait_for_node()
        s1 = simulate('S1', side='left', duration=1.5, rate=RATE, seed=4)
        probe.publish_frames(s1.markers, t0=1.0, rate=RATE)
        response = probe.call('identify')
        assert response.success, response.message
        d3 = simulate('D3', side='left', duration=3.0, rate=RATE, seed=5)
        t0 = 10.0
        last = probe.publish_frames(d3.markers, t0=t0, rate=RATE)
        probe.wait_until(lambda: any(stamp_seconds(m.header.stamp) >= last - 0.05
                                     for m in probe.snapshot('joint_states')),
                         what='joint states of the D3 trial')
        states = [m for m in probe.snapshot('joint_states')
                  if stamp_seconds(m.header.stamp) >= t0 - 1e-6]
        assert len(states) > 0.8 * len(d3.markers)
        assert tuple(states[0].name) == prefixed_joint_names('lh_')
        pip_dip = [i for i, n in enumerate(JOINTS) if n.endswith(('pip_flex', 'dip_flex'))]
        worst = 0.0
        for msg in states:
            frame = int(round((stamp_seconds(msg.header.stamp) - t0) * RATE))
            error = np.degrees(np.abs(np.array(msg.position)[pip_dip] - d3.q[frame, pip_dip]))
            worst = max(worst, error.max())
        assert worst < 1.0, f'PIP/DIP error up to {worst:.2f} deg on a left hand'
    finally:
        node.stop()
        probe.close()
