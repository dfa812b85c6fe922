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
The compiled TF numbers (``kinematics.tf_kernel``) equal their numpy references to 1e-12.

* the URDF tree's link poses (``UrdfForwardKinematics`` compiled vs ``.reference``) on
  random joint vectors of both generated hands, every model variant's URDF shape;
* the pose rows (translation and quaternion) against ``published.quaternions_from_matrices``
  on random rotations, including ones near 180 degrees about each axis, where each of
  Shepperd's four branches is taken.
"""

from hand_kinematics.compiled import kernel_available
from hand_kinematics.identification import identify
from hand_kinematics.kinematics.tf_kernel import pose_rows
from hand_kinematics.model.names import CORS, JOINTS, prefixed_joint_names
from hand_kinematics.published import quaternions_from_matrices
from hand_kinematics.ros.urdf_fk import UrdfForwardKinematics
from hand_kinematics.simulator import simulate
from hand_kinematics.urdf import bone_link_name, urdf_from_calibration
import numpy as np
import pytest

pytestmark = pytest.mark.skipif(not kernel_available(), reason='numba kernel unavailable')

TOL = 1e-12


def _rotation(axis, angle):
    """Return the rotation (3, 3) of ``angle`` (rad) about the unit ``axis`` (Rodrigues)."""
    x, y, z = axis
    K = np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])
    return np.eye(3) + np.sin(angle) * K + (1.0 - np.cos(angle)) * K @ K


@pytest.mark.parametrize('side,kw', [('right', {}), ('left', {'thumb_dof': 4}),
                                     ('right', {'palm_arc': 'static'})])
def test_urdf_frames_equal_the_reference(side, kw):
    s1 = simulate('S1', side=side, duration=0.3, rate=20.0, seed=7)
    cal = identify(s1.markers, s1.hand_length, side=side, offsets=s1.offsets, **kw)
    prefix = 'rh_' if side == 'right' else 'lh_'
    fk = UrdfForwardKinematics(urdf_from_calibration(cal, prefix), prefixed_joint_names(prefix),
                               [bone_link_name(c, prefix) for c in CORS])
    assert fk._compiled is not None
    rng = np.random.default_rng(8)
    for _ in range(20):
        q = rng.uniform(-1.5, 1.5, len(JOINTS))
        fast, slow = fk(q), fk.reference(q)
        assert fast.shape == slow.shape == (len(CORS), 4, 4)
        assert np.abs(fast - slow).max() <= TOL


def test_pose_rows_equal_the_reference_on_every_branch():
    rng = np.random.default_rng(9)
    axes = rng.normal(size=(200, 3))
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)
    angles = rng.uniform(-np.pi, np.pi, 200)
    # Near 180 degrees about x, y, z (the x, y, z branches), and near 0 (the w branch).
    special = [(np.eye(3)[k], np.pi - 1e-3) for k in range(3)] + [(np.eye(3)[0], 1e-3)]
    frames = np.tile(np.eye(4), (len(angles) + len(special), 1, 1))
    for i, (a, t) in enumerate(list(zip(axes, angles)) + special):
        frames[i, :3, :3] = _rotation(a, t)
        frames[i, :3, 3] = rng.normal(size=3)
    rows = pose_rows(frames)
    np.testing.assert_allclose(rows[:, :3], frames[:, :3, 3], rtol=0, atol=TOL)
    np.testing.assert_allclose(rows[:, 3:], quaternions_from_matrices(frames[:, :3, :3]),
                               rtol=0, atol=TOL)
    assert (rows[:, 6] >= 0).all()
    # Each branch was taken: the largest quaternion component is x, y, z, w in some row.
    assert set(np.argmax(np.abs(rows[:, 3:]), axis=1)) == {0, 1, 2, 3}
