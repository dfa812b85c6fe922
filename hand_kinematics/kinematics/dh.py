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
Classical (distal) Denavit-Hartenberg links and serial chains, batch-first.

Units: metres and radians throughout this module.

One link is ``T = Rz(theta) . Tz(d) . Tx(a) . Rx(alpha)``. A digit's chain is a sequence of
*joint groups*: a two-DoF group is the row pair ``(first, 0, 0, pi/2)``, ``(flex, 0, L,
alpha)`` of Tables A1/A2 (a universal joint), a one-DoF group is the row ``(flex, D, L, 0)``.
The same code serves the surface level (markers, angles Q, lengths L, offsets D) and the
skeletal level (CoRs, angles q, bone lengths l, offsets d).
"""

from dataclasses import dataclass
import functools

from hand_kinematics.kinematics.stacked import StackedChains
from hand_kinematics.model.dh_tables import DH_TABLE
from hand_kinematics.model.names import DIGIT_CHAINS
import numpy as np

HALF_PI = np.pi / 2


@dataclass(frozen=True)
class DHLink:
    """
    One classical D-H link; ``theta = q + theta_offset``.

    Attributes
    ----------
    name : str
        DoF name (e.g. ``'index_pip_flex'``).
    theta_offset : float
        Added to the joint coordinate (rad); makes q = 0 in the reference posture.
    d : float
        Offset along the previous z axis (m).
    a : float
        Length along the new x axis (m).
    alpha : float
        Twist about the new x axis (rad).

    """

    name: str
    theta_offset: float
    d: float
    a: float
    alpha: float


def dh_transform(theta, d, a, alpha):
    """Return ``Rz(theta) Tz(d) Tx(a) Rx(alpha)`` for broadcastable inputs, shape (..., 4, 4)."""
    theta, d, a, alpha = np.broadcast_arrays(*(np.asarray(v, dtype=float)
                                               for v in (theta, d, a, alpha)))
    ct, st, ca, sa = np.cos(theta), np.sin(theta), np.cos(alpha), np.sin(alpha)
    out = np.zeros(theta.shape + (4, 4))
    out[..., 0, 0] = ct
    out[..., 0, 1] = -st * ca
    out[..., 0, 2] = st * sa
    out[..., 0, 3] = a * ct
    out[..., 1, 0] = st
    out[..., 1, 1] = ct * ca
    out[..., 1, 2] = -ct * sa
    out[..., 1, 3] = a * st
    out[..., 2, 1] = sa
    out[..., 2, 2] = ca
    out[..., 2, 3] = d
    out[..., 3, 3] = 1.0
    return out


def invert_transform(A2B):
    """Return ``B2A`` for rigid transforms of shape (..., 4, 4)."""
    Rt = np.swapaxes(A2B[..., :3, :3], -1, -2)
    out = np.zeros_like(A2B)
    out[..., :3, :3] = Rt
    out[..., :3, 3] = -(Rt @ A2B[..., :3, 3, None])[..., 0]
    out[..., 3, 3] = 1.0
    return out


def transform_points(A2B, points):
    """Map points (..., 3) in A to B with ``A2B`` (..., 4, 4) (broadcast)."""
    return (A2B[..., :3, :3] @ np.asarray(points)[..., None])[..., 0] + A2B[..., :3, 3]


@dataclass(frozen=True)
class ChainLayout:
    """
    Row structure of one digit's D-H table (from ``DH_TABLE``), grouped by joint.

    Attributes
    ----------
    digit : str
        Digit name.
    dofs : tuple of int
        DoF count of each joint group (2 or 1).
    names : tuple of str
        Full DoF names of the rows (``'<digit>_<dof>'``), in JointState order.
    alphas : tuple of float
        Twist of each row (rad).
    bone_rows : tuple of int
        Row index carrying each bone's length ``a`` (the flexion row of each group).
    offset_rows : tuple of int
        Rows with a measured/fitted ``d`` (the one-DoF groups).

    """

    digit: str
    dofs: tuple
    names: tuple
    alphas: tuple
    bone_rows: tuple
    offset_rows: tuple


def chain_layout(digit):
    """Return the ``ChainLayout`` of a digit, built from its D-H table rows."""
    rows = DH_TABLE[digit]
    chain = DIGIT_CHAINS[digit]
    names = tuple(f'{digit}_{r[0]}' for r in rows)
    if names != chain.joint_names:
        raise RuntimeError(f'D-H table of {digit} disagrees with its joint names')
    bone_rows = tuple(i for i, r in enumerate(rows) if r[2] is not None)
    offset_rows = tuple(i for i, r in enumerate(rows) if r[1] is not None)
    return ChainLayout(digit, chain.dofs, names, tuple(float(r[3]) for r in rows),
                       bone_rows, offset_rows)


LAYOUTS = {d: chain_layout(d) for d in DIGIT_CHAINS}


@functools.lru_cache(maxsize=None)
def _stacked(layout):
    return StackedChains([layout])


def homogeneous(R, origin):
    """Return 4x4 transforms (..., 4, 4) from rotations (..., 3, 3) and origins (..., 3)."""
    out = np.zeros(R.shape[:-2] + (4, 4))
    out[..., :3, :3] = R
    out[..., :3, 3] = origin
    out[..., 3, 3] = 1.0
    return out


def chain_inverse(points, layout, theta_offset=None, locked=()):
    """
    Closed-form inverse of one digit chain (Appendix 2), for either level.

    The chain's base frame {0} is the identity: ``points`` must be expressed in it, with
    ``points[:, 0]`` at its origin. Each two-DoF group gives ``first = atan2(y, x)`` and
    ``flex = atan2(z, hypot(x, y))`` of the next point in the current frame (the paper's
    ``atan2(z, x / cos first)``, written without the division that fails near 90 deg); each
    one-DoF group gives ``flex = atan2(y, x)`` and the out-of-plane offset ``d = z``.
    The math is ``StackedChains.inverse`` (one chain).

    Parameters
    ----------
    points : ndarray, shape (N, n + 1, 3)
        Chain points P0 ... Pn (m) in the base frame.
    layout : ChainLayout
        The digit's row structure.
    theta_offset : ndarray, shape (ndof,), optional
        Subtracted from the raw D-H angles (rad); default zeros.
    locked : iterable of int
        Rows whose angle is held at ``q = 0`` (model variants with fewer DoF).

    Returns
    -------
    q : ndarray, shape (N, ndof)
        Joint angles (rad), ``theta - theta_offset``.
    lengths : ndarray, shape (N, n)
        In-plane link length of each bone (m).
    offsets : ndarray, shape (N, n)
        Out-of-plane offset ``d`` of each bone's row (m); zero for two-DoF groups.
    flexion_frames : ndarray, shape (N, n, 4, 4)
        For each joint, the frame at its point whose z is the flexion axis (x-y plane is the
        flexion plane, +y volar), in the base frame.
    joint_frames : ndarray, shape (N, n, 4, 4)
        For each joint, the frame at its point after all its rotations (x along the distal
        bone, z the flexion axis), in the base frame.

    """
    points = np.asarray(points, dtype=float)
    chains = _stacked(layout)
    ndof = len(layout.names)
    off = np.zeros(ndof) if theta_offset is None else np.asarray(theta_offset, dtype=float)
    out = chains.inverse(points[:, None], chains.angle_rules([off], [tuple(locked)]))
    n_frames = points.shape[0]
    raw = np.concatenate([out.a.reshape(n_frames, -1), out.b.reshape(n_frames, -1)], axis=1)
    q = raw[:, chains.row_slots()[0]] - off
    origin = out.origin[:, 0]
    return (q, out.L[:, 0], out.d[:, 0], homogeneous(out.flex_R[:, 0], origin),
            homogeneous(out.joint_R[:, 0], origin))


def chain_forward(q, lengths, offsets, layout, theta_offset=None):
    """
    Forward kinematics of one digit chain (either level), base frame = identity.

    The math is ``StackedChains.forward`` (one chain).

    Parameters
    ----------
    q : ndarray, shape (N, ndof)
        Joint angles (rad).
    lengths : ndarray, shape (N, n) or (n,)
        Link length of each bone (m).
    offsets : ndarray, shape (N, n) or (n,)
        Out-of-plane offset ``d`` of each bone's one-DoF row (m); ignored for two-DoF groups.
    layout : ChainLayout
        The digit's row structure.
    theta_offset : ndarray, shape (ndof,), optional
        Added to ``q`` (rad).

    Returns
    -------
    points : ndarray, shape (N, n + 1, 3)
        Chain points P0 ... Pn (m).
    joint_frames : ndarray, shape (N, n, 4, 4)
        Frame at each joint after its rotations (see ``chain_inverse``).

    """
    q = np.atleast_2d(np.asarray(q, dtype=float))
    n_frames = q.shape[0]
    n_bones = len(layout.dofs)
    chains = _stacked(layout)
    off = np.zeros(q.shape[1]) if theta_offset is None else np.asarray(theta_offset, float)
    theta = q + off
    first = chains.row_is_first[0]
    groups = chains.row_group[0]
    a = np.zeros((n_frames, 1, n_bones))
    b = np.zeros((n_frames, 1, n_bones))
    a[:, 0, groups[first]] = theta[:, first]
    b[:, 0, groups[~first]] = theta[:, ~first]
    lengths = np.broadcast_to(np.asarray(lengths, dtype=float), (n_frames, n_bones))
    offsets = np.broadcast_to(np.asarray(offsets, dtype=float), (n_frames, n_bones))
    points, joint_R = chains.forward(a, b, lengths[:, None], offsets[:, None])
    return points[:, 0], homogeneous(joint_R[:, 0], points[:, 0, :-1])


def chain_links(layout, lengths, offsets, theta_offset):
    """
    Return the chain as explicit ``DHLink`` rows (for reports and URDF generation).

    Parameters
    ----------
    layout : ChainLayout
        The digit's row structure.
    lengths, offsets : sequence of float, shape (n,)
        Bone length ``a`` and offset ``d`` (m) per bone.
    theta_offset : sequence of float, shape (ndof,)
        D-H angle offsets (rad).

    """
    links = []
    row = 0
    for k, dof in enumerate(layout.dofs):
        if dof == 2:
            links.append(DHLink(layout.names[row], float(theta_offset[row]), 0.0, 0.0,
                                layout.alphas[row]))
            links.append(DHLink(layout.names[row + 1], float(theta_offset[row + 1]), 0.0,
                                float(lengths[k]), layout.alphas[row + 1]))
            row += 2
        else:
            links.append(DHLink(layout.names[row], float(theta_offset[row]),
                                float(offsets[k]), float(lengths[k]), layout.alphas[row]))
            row += 1
    return links
