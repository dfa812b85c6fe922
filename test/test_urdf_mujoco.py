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
"""The generated URDF in MuJoCo: it loads, and MuJoCo's FK equals ours (issue 14)."""

from hand_kinematics.identification import default_calibration
from hand_kinematics.model.names import CORS, JOINTS
from hand_kinematics.pipeline import model_forward
from hand_kinematics.urdf import bone_link_name, joint_limits, urdf_from_calibration
import mujoco
import numpy as np
import pytest

#: MuJoCo's FK against ours (m): the issue's bar, 0.01 mm.
POSITION_TOL = 1e-5
PREFIX = {'right': 'rh_', 'left': 'lh_'}


@pytest.mark.parametrize('side', ['right', 'left'])
def test_urdf_loads_in_mujoco_and_its_fk_equals_ours(side):
    cal = default_calibration(side=side)
    p = PREFIX[side]
    model = mujoco.MjModel.from_xml_string(urdf_from_calibration(cal, p))
    assert model.nq == len(JOINTS)
    data = mujoco.MjData(model)
    limits = joint_limits()
    lo = np.array([limits[j][0] for j in JOINTS])
    hi = np.array([limits[j][1] for j in JOINTS])
    address = [model.jnt_qposadr[model.joint(p + j).id] for j in JOINTS]
    # MuJoCo's world is the URDF root ({BH}); bodies named as the URDF links (fixed links
    # merged into their parents keep no body, so the CoR frames are compared by their
    # moving bone bodies).
    worst = 0.0
    for q in np.random.default_rng(14).uniform(lo, hi, size=(20, len(JOINTS))):
        data.qpos[address] = q
        mujoco.mj_kinematics(model, data)
        cors, tips, cor2bh, _ = model_forward(cal, q)
        for c, name in enumerate(CORS):
            body = model.body(bone_link_name(name, p)).id
            worst = max(worst, np.abs(data.xpos[body] - cors[0, c]).max())
            R = data.xmat[body].reshape(3, 3)
            assert np.abs(R - cor2bh[0, c, :3, :3]).max() < 1e-6, name
    assert worst < POSITION_TOL, f'MuJoCo FK differs from ours by {worst * 1e3:.4f} mm'
