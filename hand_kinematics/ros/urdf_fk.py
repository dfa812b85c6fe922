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
The forward kinematics of a URDF, read from its text, for the TF CoR frames of every frame.

The node's TF CoR frames are the generated URDF's forward kinematics at the published joint
angles (``pipeline.model_forward(cal, q, constant_offsets=True)``, which
``test/test_urdf.py`` checks against the URDF to 1e-6). Evaluating ``model_forward`` for
one frame costs ~0.6 ms of numpy calls (five digits, each a chain of small arrays); this
class evaluates the URDF's own joint tree instead, read once per calibration from the URDF
text (``urdf.urdf_from_calibration``): per frame, one batch of axis-angle rotations for the
revolute joints and one batched matrix product per tree depth, ~30 µs.

Only ``fixed`` and ``revolute`` joints are understood (the generated URDF has no others);
origins are ``xyz`` and ``rpy`` (``R = Rz(yaw) Ry(pitch) Rx(roll)``), axes unit vectors.
"""

from typing import Dict, List, Sequence
import xml.etree.ElementTree as ET

from hand_kinematics.compiled import kernel_available
from hand_kinematics.kinematics import tf_kernel
import numpy as np

__all__ = ['UrdfForwardKinematics']


def _floats(text: str, n: int) -> np.ndarray:
    values = np.array([float(v) for v in (text or '').split()] or [0.0] * n)
    if values.shape != (n,):
        raise ValueError(f'expected {n} numbers, got {text!r}')
    return values


def _origin(joint: ET.Element) -> np.ndarray:
    """Return the 4x4 origin transform of a URDF joint element."""
    el = joint.find('origin')
    xyz = _floats(el.get('xyz', '') if el is not None else '', 3)
    roll, pitch, yaw = _floats(el.get('rpy', '') if el is not None else '', 3)
    cr, sr, cp, sp, cy, sy = (np.cos(roll), np.sin(roll), np.cos(pitch), np.sin(pitch),
                              np.cos(yaw), np.sin(yaw))
    T = np.eye(4)
    T[:3, :3] = [[cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
                 [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
                 [-sp, cp * sr, cp * cr]]
    T[:3, 3] = xyz
    return T


class UrdfForwardKinematics:
    """
    Poses of some links of a URDF in its root link, for joint vectors (see the module).

    Parameters
    ----------
    urdf : str
        The URDF document.
    joints : sequence of str
        Names of the revolute joints, in the order of the joint vectors given to
        :meth:`__call__`; a revolute joint of the URDF not named here stays at 0.
    links : sequence of str
        The links whose poses :meth:`__call__` returns, in this order.

    Raises
    ------
    ValueError
        If a link is not reached from the root, or a joint on the way is of another type.

    """

    def __init__(self, urdf: str, joints: Sequence[str], links: Sequence[str]) -> None:
        robot = ET.fromstring(urdf)
        by_child: Dict[str, ET.Element] = {}
        for joint in robot.iter('joint'):
            by_child[joint.find('child').get('link')] = joint
        column = {name: i for i, name in enumerate(joints)}
        # The joints on the way from the root to every requested link, parents first.
        order: List[ET.Element] = []
        seen = set()
        for link in links:
            chain = []
            while link in by_child and link not in seen:
                seen.add(link)
                chain.append(by_child[link])
                link = by_child[link].find('parent').get('link')
            order.extend(reversed(chain))
        frame_of = {}  # link name -> row of the frame stack (0: the root)
        depth = {}
        parents, origins, axes, columns, depths = [], [], [], [], []
        for joint in order:
            kind = joint.get('type')
            if kind not in ('fixed', 'revolute'):
                raise ValueError(f'joint {joint.get("name")!r}: type {kind!r} not supported')
            parent = joint.find('parent').get('link')
            child = joint.find('child').get('link')
            parents.append(frame_of.get(parent, 0))
            depth[child] = depth.get(parent, 0) + 1
            depths.append(depth[child])
            frame_of[child] = len(parents)
            origins.append(_origin(joint))
            axis_el = joint.find('axis')
            axis = _floats(axis_el.get('xyz', '') if axis_el is not None else '1 0 0', 3)
            axes.append(axis / np.linalg.norm(axis))
            columns.append(column.get(joint.get('name'), -1) if kind == 'revolute' else -1)
        missing = [link for link in links if link not in frame_of]
        if missing:
            raise ValueError(f'links not reached from the root: {missing}')
        self._origins = np.array(origins).reshape(-1, 4, 4)
        columns = np.array(columns, dtype=int)
        self._moving = np.flatnonzero(columns >= 0)
        self._columns = columns[self._moving]
        axes = np.array(axes).reshape(-1, 3)[self._moving]
        # Rodrigues: R = I + sin(q) K + (1 - cos(q)) K^2, K the cross-product matrix of
        # the axis; so origin @ R = O + sin(q) O K + (1 - cos(q)) O K^2, three constants.
        K = np.zeros((len(axes), 3, 3))
        K[:, 0, 1], K[:, 0, 2], K[:, 1, 2] = -axes[:, 2], axes[:, 1], -axes[:, 0]
        K[:, 1, 0], K[:, 2, 0], K[:, 2, 1] = axes[:, 2], -axes[:, 1], axes[:, 0]
        rot = self._origins[self._moving, :3, :3]
        self._terms = np.stack([rot, rot @ K, rot @ K @ K], axis=1)  # (moving, 3, 3, 3)
        self._weights = np.ones((len(axes), 3))
        parents = np.array(parents, dtype=int)
        depths = np.array(depths, dtype=int)
        # One batched product per tree depth: frames[child] = frames[parent] @ local[joint].
        self._levels = [(np.flatnonzero(depths == d), parents[depths == d])
                        for d in range(1, int(depths.max(initial=0)) + 1)]
        self._rows = np.array([frame_of[link] for link in links], dtype=int)
        self._n = len(order)
        # The compiled path (kinematics.tf_kernel), compiled or loaded from the cache now.
        self._compiled = None
        if kernel_available():
            moving = np.full(self._n, -1, dtype=np.int64)
            moving[self._moving] = np.arange(len(self._moving))
            self._compiled = (self._columns.astype(np.int64), moving,
                              np.ascontiguousarray(self._origins),
                              np.ascontiguousarray(self._terms), parents.astype(np.int64),
                              self._rows.astype(np.int64))
            self(np.zeros(len(joints)))

    def __call__(self, q: np.ndarray) -> np.ndarray:
        """
        Return the poses of the links in the root link.

        Parameters
        ----------
        q : ndarray, shape (J,)
            Joint angles (rad), in the order of ``joints``.

        Returns
        -------
        ndarray, shape (len(links), 4, 4)

        """
        if self._compiled is not None:
            return tf_kernel.urdf_frames(np.ascontiguousarray(q, dtype=np.float64),
                                         *self._compiled)
        return self.reference(q)

    def reference(self, q: np.ndarray) -> np.ndarray:
        """Return the same poses as calling the object, by the numpy reference."""
        angles = np.asarray(q, dtype=float)[self._columns]
        weights = self._weights
        np.sin(angles, out=weights[:, 1])
        np.cos(angles, out=weights[:, 2])
        np.subtract(1.0, weights[:, 2], out=weights[:, 2])
        local = self._origins.copy()
        local[self._moving, :3, :3] = np.einsum('jk,jkab->jab', weights, self._terms)
        frames = np.empty((self._n + 1, 4, 4))
        frames[0] = np.eye(4)
        for joints, parents in self._levels:
            frames[joints + 1] = frames[parents] @ local[joints]
        return frames[self._rows]
