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
Several D-H chains solved together: the numpy reference of the chain maths.

Units: metres and radians. ``dh.chain_inverse`` / ``dh.chain_forward`` (one chain) and the
pipeline's all-digit pass both run through ``StackedChains``; the compiled kernel
(``kinematics.kernel``) does the same arithmetic one frame at a time and is tested equal to
this code.

Every joint group of Tables A1/A2 (../shared/design/model.md) is written as the same generic
step

    G = Rz(a) . W . Rz(b) . Tz(d) . Tx(L) . Rx(alpha)

where a two-DoF group (a universal joint) has ``W = Rx(alpha_first)`` (pi/2) and ``d = 0``,
and a one-DoF group has ``a = 0`` and ``W = I``. Chains with fewer groups are padded at the
*start* with identity groups (a = b = L = d = 0, all twists 0): their chain points repeat the
base point, so every chain ends on the same point index (the tip).

A frame is a rotation R (3, 3), whose columns are the frame's axes in the chain's base frame,
and an origin o (3,). A point p of the base frame has the frame coordinates ``R^T (p - o)``.
Arrays are batch-first with a chain axis: ``(N, C, ...)`` for N frames and C chains; the only
Python loop runs over the G joint groups, each step vectorised over all frames and chains.
A frame with a NaN angle is NaN as a whole (the angles of a missing marker void everything
distal to it).
"""

from typing import NamedTuple

import numpy as np


class AngleRules(NamedTuple):
    """
    How ``StackedChains.inverse`` turns each atan2 into a raw D-H angle (``angle_rules``).

    A raw angle is ``atan2(y, x) * free + fixed``: ``free = 1``, ``fixed = 0`` for a solved
    angle; ``free = 0``, ``fixed = theta offset`` for a locked one (q = 0); both 0 where the
    group has no such angle (a one-DoF group's ``a``, pads).

    Attributes
    ----------
    free_a, fixed_a : ndarray, shape (C, G)
        The rule of each group's first angle ``a`` (``fixed_a`` in rad).
    free_b, fixed_b : ndarray, shape (C, G)
        The rule of each group's flexion angle ``b`` (``fixed_b`` in rad).
    locked : ndarray of bool, shape (G,)
        Whether any chain has a locked angle in that group (the compiled kernel carries the
        unreached part of a point only there; ``StackedChains.inverse`` needs no flag).

    """

    free_a: np.ndarray
    fixed_a: np.ndarray
    free_b: np.ndarray
    fixed_b: np.ndarray
    locked: np.ndarray


class ChainInverse(NamedTuple):
    """
    What ``StackedChains.inverse`` returns for N frames of C chains of G groups.

    Attributes
    ----------
    a, b : ndarray, shape (N, C, G)
        Raw D-H angles (rad): each group's first angle (0 for one-DoF groups) and its
        flexion.
    L : ndarray, shape (N, C, G)
        In-plane bone length of each group (m): the next point's x in the joint frame.
    d : ndarray, shape (N, C, G)
        Out-of-plane offset of each one-DoF group (m): the next point's z in the joint frame;
        0 for two-DoF groups.
    flex_R : ndarray, shape (N, C, G, 3, 3)
        The flexion frame of each group: after ``Rz(a) . W``, so that its z is the flexion
        axis and its x-y plane the flexion plane (+y volar).
    joint_R : ndarray, shape (N, C, G, 3, 3)
        The joint frame of each group: after all its rotations, ``Rz(a) . W . Rz(b)`` (x
        along the distal bone).
    origin : ndarray, shape (N, C, G, 3)
        The origin (m) of both frames: the group's chain point, reached from the base along
        the bones ``(L, 0, d)``.

    """

    a: np.ndarray
    b: np.ndarray
    L: np.ndarray
    d: np.ndarray
    flex_R: np.ndarray
    joint_R: np.ndarray
    origin: np.ndarray


def rot_x(alpha):
    """
    Return the rotations about x by ``alpha`` (the entries of ``dh.dh_transform``).

    Parameters
    ----------
    alpha : float or ndarray, shape (...)
        Angles (rad).

    Returns
    -------
    ndarray, shape (..., 3, 3)

    """
    c, s = np.cos(alpha), np.sin(alpha)
    out = np.zeros(np.shape(alpha) + (3, 3))
    out[..., 0, 0] = 1.0
    out[..., 1, 1], out[..., 1, 2] = c, -s
    out[..., 2, 1], out[..., 2, 2] = s, c
    return out


def rot_z(theta):
    """
    Return the rotations about z by ``theta``.

    Parameters
    ----------
    theta : float or ndarray, shape (...)
        Angles (rad).

    Returns
    -------
    ndarray, shape (..., 3, 3)

    """
    c, s = np.cos(theta), np.sin(theta)
    out = np.zeros(np.shape(theta) + (3, 3))
    out[..., 0, 0], out[..., 0, 1] = c, -s
    out[..., 1, 0], out[..., 1, 1] = s, c
    out[..., 2, 2] = 1.0
    return out


def in_frame(vectors, R):
    """
    Return base-frame vectors in a frame's coordinates, ``R^T v``.

    Parameters
    ----------
    vectors : ndarray, shape (..., 3)
        Vectors in the base frame (m).
    R : ndarray, shape (..., 3, 3)
        The frame's rotation (columns = its axes in the base frame).

    Returns
    -------
    ndarray, shape (..., 3)

    """
    return (vectors[..., None, :] @ R)[..., 0, :]


def _angle(u, free, fixed):
    """Return the raw angle ``atan2(u_y, u_x) * free + fixed`` of points u (..., 3) (rad)."""
    return np.arctan2(u[..., 1], u[..., 0]) * free + fixed


def _void_where_nan(frames, angle):
    """Set the frames (..., 3, 3) whose angle (...) is NaN to NaN, in place."""
    frames[np.isnan(angle)] = np.nan


class StackedChains:
    """
    A fixed set of chain layouts, padded to a common number of joint groups.

    Parameters
    ----------
    layouts : sequence of ChainLayout
        One per chain (C chains); chain c has ``len(layouts[c].dofs)`` groups.

    Attributes
    ----------
    n_chains, n_groups : int
        C and G (the longest chain's group count).
    pads : ndarray of int, shape (C,)
        Identity groups in front of each chain.
    two_dof, one_dof : ndarray of bool, shape (C, G)
        Kind of each padded group (a pad is neither).
    alpha_first : ndarray, shape (C, G)
        Twist of ``W`` (rad): a two-DoF group's first row's alpha, 0 elsewhere (``W = I``).
    alpha_after : ndarray, shape (C, G)
        Twist ``alpha`` closing each group (rad), its last row's alpha; 0 in pads.
    row_group : list of ndarray of int
        Per chain, the padded group of each D-H row.
    row_is_first : list of ndarray of bool
        Per chain, whether the row is a two-DoF group's first angle (``a``) or a flexion
        (``b``).

    """

    def __init__(self, layouts):
        self.layouts = tuple(layouts)
        n_chains = len(self.layouts)
        n_groups = max(len(lay.dofs) for lay in self.layouts)
        self.n_chains, self.n_groups = n_chains, n_groups
        self.pads = np.array([n_groups - len(lay.dofs) for lay in self.layouts])
        self.two_dof = np.zeros((n_chains, n_groups), dtype=bool)
        self.one_dof = np.zeros((n_chains, n_groups), dtype=bool)
        self.alpha_first = np.zeros((n_chains, n_groups))
        self.alpha_after = np.zeros((n_chains, n_groups))
        self.row_group, self.row_is_first = [], []
        for c, lay in enumerate(self.layouts):
            groups, firsts = [], []
            row = 0
            for k, dof in enumerate(lay.dofs):
                g = self.pads[c] + k
                if dof == 2:
                    self.two_dof[c, g] = True
                    self.alpha_first[c, g] = lay.alphas[row]
                    groups += [g, g]
                    firsts += [True, False]
                else:
                    self.one_dof[c, g] = True
                    groups.append(g)
                    firsts.append(False)
                self.alpha_after[c, g] = lay.alphas[row + dof - 1]
                row += dof
            self.row_group.append(np.array(groups, dtype=int))
            self.row_is_first.append(np.array(firsts, dtype=bool))
        #: ``W`` and the closing twist of each group as rotations, (C, G, 3, 3).
        self.W = rot_x(self.alpha_first)
        self.twist = rot_x(self.alpha_after)

    # ---------------------------------------------------------------- row bookkeeping

    def group_values(self, per_chain, fill=0.0):
        """
        Scatter per-row values into padded (C, G) arrays for ``a`` and for ``b``.

        Parameters
        ----------
        per_chain : sequence of array_like, chain c of shape (ndof_c,)
            One value per D-H row of each chain.
        fill : float
            Value where a group has no such row.

        Returns
        -------
        a, b : ndarray, shape (C, G)
            The value of each group's first (two-DoF) row and of its flexion row; ``fill``
            where a group has no such row.

        """
        a = np.full((self.n_chains, self.n_groups), fill, dtype=float)
        b = a.copy()
        for c, values in enumerate(per_chain):
            values = np.asarray(values, dtype=float)
            first = self.row_is_first[c]
            a[c, self.row_group[c][first]] = values[first]
            b[c, self.row_group[c][~first]] = values[~first]
        return a, b

    def angle_rules(self, theta_offsets, locked=None):
        """
        Return the ``AngleRules`` of ``inverse`` for given theta offsets and locked rows.

        A raw angle is ``atan2(...) * free + fixed``: free = 1 and fixed = 0 for a solved
        row, free = 0 and fixed = theta offset for a locked row (q = 0), both 0 where the
        group has no such angle (one-DoF ``a``, pads).

        Parameters
        ----------
        theta_offsets : sequence of array_like, chain c of shape (ndof_c,)
            D-H angle offsets (rad) per chain.
        locked : sequence of iterable of int, optional
            Locked rows per chain.

        Returns
        -------
        AngleRules

        """
        locked = [()] * self.n_chains if locked is None else locked
        lock = [np.isin(np.arange(len(self.row_group[c])), list(locked[c]))
                for c in range(self.n_chains)]
        lock_a, lock_b = self.group_values(lock)
        off_a, off_b = self.group_values(theta_offsets)
        lock_a, lock_b = lock_a > 0, lock_b > 0
        real_b = self.two_dof | self.one_dof
        free_a = (self.two_dof & ~lock_a).astype(float)
        free_b = (real_b & ~lock_b).astype(float)
        return AngleRules(free_a, np.where(lock_a, off_a, 0.0), free_b,
                          np.where(lock_b, off_b, 0.0), (lock_a | lock_b).any(axis=0))

    def row_slots(self):
        """Per chain, each row's index into ``concatenate([a.ravel(), b.ravel()])`` of (C, G)."""
        size = self.n_chains * self.n_groups
        return [np.where(self.row_is_first[c], 0, size) + c * self.n_groups
                + self.row_group[c] for c in range(self.n_chains)]

    # ------------------------------------------------------------------------ inverse

    def inverse(self, points, rules):
        """
        Closed-form inverse of all chains (Appendix 2), either level.

        Group by group from the base, with the current frame (R, o) starting at the base
        frame, and u the group's next chain point in the current frame:

        1. ``a = atan2(u_y, u_x)``: after ``Rz(a)`` the point lies in the x-z plane;
        2. the flexion frame is ``R . Rz(a) . W``;
        3. ``b = atan2(u_y, u_x)`` of the point in the flexion frame (for a two-DoF group the
           paper's ``atan2(z, x / cos a)``, without the division that fails near 90 deg);
        4. the joint frame is the flexion frame turned by ``Rz(b)``; the point there is
           ``(L, ~0, d)``: the bone length and, for a one-DoF group, the offset d;
        5. the next frame is the joint frame turned by the closing twist ``Rx(alpha)``, its
           origin the end of the bone ``(L, 0, d)``: the next chain point, except where an
           angle is locked, which leaves part of the point unreached (it is then carried into
           the next bone).

        The raw angles follow ``rules`` (locked angles are fixed, not solved).

        Parameters
        ----------
        points : ndarray, shape (N, C, G + 1, 3)
            Chain points (m) in each chain's base frame, ``points[:, c, pads[c]]`` at the
            origin and the pad points equal to it (``points[:, :, 0]`` is not read).
        rules : AngleRules
            From ``angle_rules``.

        Returns
        -------
        ChainInverse

        """
        points = np.asarray(points, dtype=float)
        n, c, g_count = points.shape[0], self.n_chains, self.n_groups
        a = np.empty((n, c, g_count))
        b = np.empty((n, c, g_count))
        L = np.empty((n, c, g_count))
        d = np.empty((n, c, g_count))
        flex_R = np.empty((n, c, g_count, 3, 3))
        joint_R = np.empty((n, c, g_count, 3, 3))
        origin = np.empty((n, c, g_count, 3))
        R = np.broadcast_to(np.eye(3), (n, c, 3, 3))
        o = np.zeros((n, c, 3))
        for g in range(g_count):
            target = points[:, :, g + 1] - o                    # the next point, from o
            u = in_frame(target, R)
            a[..., g] = _angle(u, rules.free_a[:, g], rules.fixed_a[:, g])
            flex = R @ rot_z(a[..., g]) @ self.W[:, g]
            _void_where_nan(flex, a[..., g])
            u = in_frame(target, flex)
            b[..., g] = _angle(u, rules.free_b[:, g], rules.fixed_b[:, g])
            joint = flex @ rot_z(b[..., g])
            _void_where_nan(joint, b[..., g])
            u = in_frame(target, joint)
            L[..., g] = u[..., 0]
            d[..., g] = u[..., 2] * self.one_dof[:, g]
            flex_R[:, :, g], joint_R[:, :, g], origin[:, :, g] = flex, joint, o
            o = o + _bone(joint, L[..., g], d[..., g])
            R = joint @ self.twist[:, g]
        return ChainInverse(a, b, L, d, flex_R, joint_R, origin)

    # ------------------------------------------------------------------------ forward

    def forward(self, a, b, lengths, offsets):
        """
        Forward kinematics of all chains, base frames = identity.

        Group by group: the joint frame is ``R . Rz(a) . W . Rz(b)``, the next chain point
        is the end of its bone ``(L, 0, d)`` (d of one-DoF groups only), and the next frame
        is the joint frame turned by the closing twist ``Rx(alpha)``.

        Parameters
        ----------
        a, b : ndarray, shape (N, C, G)
            Raw D-H angles (rad): first angle of two-DoF groups (0 elsewhere) and flexion.
        lengths, offsets : ndarray, shape (N, C, G) or (C, G)
            Bone length L and offset d (m; d is ignored for two-DoF groups); 0 in pads.

        Returns
        -------
        points : ndarray, shape (N, C, G + 1, 3)
            Chain points (m); ``points[:, :, 0]`` is the origin.
        joint_R : ndarray, shape (N, C, G, 3, 3)
            Joint frame rotations (its origin is ``points[:, :, g]``).

        """
        a = np.asarray(a, dtype=float)
        b = np.asarray(b, dtype=float)
        n, c, g_count = a.shape
        lengths = np.broadcast_to(lengths, (n, c, g_count))
        offsets = np.broadcast_to(offsets, (n, c, g_count)) * self.one_dof
        points = np.zeros((n, c, g_count + 1, 3))
        joint_R = np.empty((n, c, g_count, 3, 3))
        R = np.broadcast_to(np.eye(3), (n, c, 3, 3))
        for g in range(g_count):
            joint = R @ rot_z(a[..., g]) @ self.W[:, g] @ rot_z(b[..., g])
            joint[np.isnan(a[..., g]) | np.isnan(b[..., g])] = np.nan
            joint_R[:, :, g] = joint
            points[:, :, g + 1] = points[:, :, g] + _bone(joint, lengths[..., g],
                                                          offsets[..., g])
            R = joint @ self.twist[:, g]
        return points, joint_R


def _bone(R, length, offset):
    """Return the bones ``(L, 0, d)`` of joint frames R (..., 3, 3) in the base frame (..., 3)."""
    return R[..., 0] * length[..., None] + R[..., 2] * offset[..., None]
