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
Compiled TF numbers of one frame: a URDF joint tree's link poses, and pose rows.

The fast path (numba, ``hand_kinematics.compiled``) beside two readable numpy references:

* :func:`urdf_frames` is ``ros.urdf_fk.UrdfForwardKinematics.reference`` (the tree's
  origins, Rodrigues' rotation of each revolute joint, one product per joint, parents
  first);
* :func:`pose_rows` is translation plus ``published.quaternions_from_matrices`` (Shepperd's
  method: the largest of the four candidate squares picks the row, then the sign makes
  w >= 0).

At 1 kHz of markers these ran as ~25 small numpy calls per frame in the node (about a fifth
of its CPU time, docs/node.md "Rates and latency"). ``test/test_tf_kernel.py`` holds both
equal to their references to 1e-12. Callers use them only where
``compiled.kernel_available()``.
"""

import math

from hand_kinematics.compiled import jit
import numpy as np

__all__ = ['pose_rows', 'urdf_frames']


@jit
def urdf_frames(q, columns, moving, origins, terms, parents, rows):
    """
    Return the poses (len(rows), 4, 4) of links in the root of a URDF joint tree.

    Parameters
    ----------
    q : ndarray, shape (J,)
        Joint angles (rad).
    columns : ndarray of int, shape (M,)
        Entry of ``q`` of each moving (revolute) joint.
    moving : ndarray of int, shape (n,)
        Per joint of the tree (parents first): its row in ``columns``/``terms``, -1 if fixed.
    origins : ndarray, shape (n, 4, 4)
        Each joint's origin.
    terms : ndarray, shape (M, 3, 3, 3)
        Per moving joint: O, O K, O K^2 (O the origin's rotation, K the axis' cross-product
        matrix), so that its rotation at angle t is O + sin t O K + (1 - cos t) O K^2.
    parents : ndarray of int, shape (n,)
        Row of each joint's parent frame in the stack (0: the root).
    rows : ndarray of int, shape (L,)
        Rows of the stack to return.

    """
    n = origins.shape[0]
    frames = np.empty((n + 1, 4, 4))
    for i in range(4):
        for j in range(4):
            frames[0, i, j] = 1.0 if i == j else 0.0
    local = np.empty((4, 4))
    for k in range(n):
        for i in range(4):
            for j in range(4):
                local[i, j] = origins[k, i, j]
        m = moving[k]
        if m >= 0:
            t = q[columns[m]]
            s, c1 = math.sin(t), 1.0 - math.cos(t)
            for i in range(3):
                for j in range(3):
                    local[i, j] = (terms[m, 0, i, j] + s * terms[m, 1, i, j]
                                   + c1 * terms[m, 2, i, j])
        P = frames[parents[k]]
        for i in range(4):
            for j in range(4):
                frames[k + 1, i, j] = (P[i, 0] * local[0, j] + P[i, 1] * local[1, j]
                                       + P[i, 2] * local[2, j] + P[i, 3] * local[3, j])
    out = np.empty((rows.shape[0], 4, 4))
    for r in range(rows.shape[0]):
        out[r] = frames[rows[r]]
    return out


@jit
def pose_rows(frames):
    """
    Return translation x, y, z and quaternion x, y, z, w (ROS order) of frames (n, 4, 4).

    Shepperd's method as ``published.quaternions_from_matrices``: the largest of the four
    candidate squares (4x^2, 4y^2, 4z^2, 4w^2 up to the common offset) picks the row of the
    symmetric matrix whose rows are the scaled candidates; normalised; w >= 0.
    """
    n = frames.shape[0]
    out = np.empty((n, 7))
    K = np.empty((4, 4))
    for f in range(n):
        R = frames[f]
        r00, r01, r02 = R[0, 0], R[0, 1], R[0, 2]
        r10, r11, r12 = R[1, 0], R[1, 1], R[1, 2]
        r20, r21, r22 = R[2, 0], R[2, 1], R[2, 2]
        K[0, 0] = 1.0 + r00 - r11 - r22
        K[1, 1] = 1.0 - r00 + r11 - r22
        K[2, 2] = 1.0 - r00 - r11 + r22
        K[3, 3] = 1.0 + r00 + r11 + r22
        K[0, 1] = K[1, 0] = r01 + r10
        K[0, 2] = K[2, 0] = r02 + r20
        K[0, 3] = K[3, 0] = r21 - r12
        K[1, 2] = K[2, 1] = r12 + r21
        K[1, 3] = K[3, 1] = r02 - r20
        K[2, 3] = K[3, 2] = r10 - r01
        best = 0
        for k in range(1, 4):
            if K[k, k] > K[best, best]:
                best = k
        norm = math.sqrt(K[best, 0] ** 2 + K[best, 1] ** 2 + K[best, 2] ** 2
                         + K[best, 3] ** 2)
        sign = -1.0 if K[best, 3] / norm < 0 else 1.0
        for j in range(3):
            out[f, j] = R[j, 3]
        for k in range(4):
            out[f, 3 + k] = sign * K[best, k] / norm
    return out
