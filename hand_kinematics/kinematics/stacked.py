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
Several D-H chains solved in one vectorised pass: the one implementation of the chain math.

Units: metres and radians. ``dh.chain_inverse`` / ``dh.chain_forward`` (one chain) and the
pipeline's all-digit pass both run through ``StackedChains``.

Every joint group of Tables A1/A2 is written as the same generic step

    G = Rz(a) . W . Rz(b) . Tz(d) . Tx(L) . Rx(alpha)

where a two-DoF group has ``W = Rx(alpha_first)`` (pi/2) and ``d = 0``, and a one-DoF group has
``a = 0`` and ``W = I``. Chains with fewer groups are padded at the *start* with identity
groups (a = b = L = d = 0, all twists 0): their chain points are duplicates of the base point,
so the pad's local point is exactly zero and its step is exactly the identity. With the pads
in front every chain ends on the same point index (the tip), which keeps the distal-to-proximal
CoR recursion free of per-chain masks.

Rotations are 3x3 (columns = frame axes in the chain's base frame) plus an origin row vector,
not 4x4: a point v in the base frame has local coordinates ``(v - o) @ R`` (a transpose, not an
inverse). Arrays are batch-first with a chain axis: ``(N, C, ...)``.

The inverse carries the chain's remaining points and the rows of the current rotation as one
stack of row vectors in the current frame, so that each rotation step is one matrix product
for all of them (few numpy calls per group: the single-frame cost is call overhead).
"""

from collections import namedtuple

import numpy as np

#: Rz(theta) = cos(theta) * _EC + sin(theta) * _ES + _EI.
_EC = np.diag([1.0, 1.0, 0.0])
_ES = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 0.0]])
_EI = np.diag([0.0, 0.0, 1.0])
#: cos(theta - _SHIFT) = (cos(theta), sin(theta)).
_SHIFT = np.array([0.0, np.pi / 2])
_EYE = np.eye(3)

#: Outputs ``StackedChains.inverse`` can return.
INVERSE_OUTPUTS = ('a', 'b', 'L', 'd', 'flex_R', 'joint_R', 'origin')


class AngleRules(namedtuple('AngleRules', 'free_a fixed_a free_b fixed_b flags locked')):
    """
    Raw angle rules of ``StackedChains.inverse`` (from ``angle_rules``), (C, G) each.

    ``flags`` is ``(scale_a, shift_a, scale_b, shift_b)``: per group, whether any chain needs
    the multiplication by ``free`` / the addition of ``fixed`` (the others are skipped);
    ``locked`` (tuple of bool per group) whether any chain has a locked angle there.
    """

    __slots__ = ()

    @classmethod
    def of(cls, free_a, fixed_a, free_b, fixed_b, locked):
        """Return the rules with their flags; ``locked`` (C, G) of bool."""
        arrays = (free_a, fixed_a, free_b, fixed_b)
        flags = tuple(tuple(bool(v) for v in (x != ref).any(axis=0))
                      for x, ref in zip(arrays, (1.0, 0.0, 1.0, 0.0)))
        return cls(*arrays, flags, tuple(bool(v) for v in np.asarray(locked).any(axis=0)))


def rx(alpha):
    """Return the rotation Rx(alpha), shape (3, 3) (same entries as ``dh_transform``)."""
    ca, sa = np.cos(alpha), np.sin(alpha)
    return np.array([[1.0, 0.0, 0.0], [0.0, ca, -sa], [0.0, sa, ca]])


def _cs(theta):
    """Return cos and sin of ``theta`` (N, C) shaped (N, C, 1, 1), to scale 3x3 templates."""
    return np.cos(theta)[..., None, None], np.sin(theta)[..., None, None]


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
        first_twist = np.broadcast_to(np.eye(3), (n_chains, n_groups, 3, 3)).copy()
        self._after = first_twist.copy()   # Rx(alpha) closing each group
        self.row_group, self.row_is_first = [], []
        for c, lay in enumerate(self.layouts):
            groups, firsts = [], []
            row = 0
            for k, dof in enumerate(lay.dofs):
                g = self.pads[c] + k
                if dof == 2:
                    self.two_dof[c, g] = True
                    first_twist[c, g] = rx(lay.alphas[row])
                    groups += [g, g]
                    firsts += [True, False]
                else:
                    self.one_dof[c, g] = True
                    groups.append(g)
                    firsts.append(False)
                self._after[c, g] = rx(lay.alphas[row + dof - 1])
                row += dof
            self.row_group.append(np.array(groups, dtype=int))
            self.row_is_first.append(np.array(firsts, dtype=bool))
        # Rz(a) . W = cos(a) * _ka_c + sin(a) * _ka_s + _ka_1 (per chain and group).
        self._ka_c = _EC @ first_twist
        self._ka_s = _ES @ first_twist
        self._ka_1 = _EI @ first_twist
        # The bone's translation in the joint frame is (L, 0, d); d only for one-DoF groups.
        self._tmask = np.zeros((n_chains, n_groups, 1, 3))
        self._tmask[..., 0, 0] = 1.0
        self._tmask[..., 0, 2] = self.one_dof
        self._one = self.one_dof.astype(float)
        # The same as (C, G, 3, 9) templates for one product with (cos, sin, 1): Rz(a) . W,
        # and Rz(b) . Rx(alpha), the group's second step with its closing twist folded in.
        self._ka = np.stack([self._ka_c, self._ka_s, self._ka_1], axis=2).reshape(
            n_chains, n_groups, 3, 9)
        self._kb = np.stack([_EC @ self._after, _ES @ self._after, _EI @ self._after],
                            axis=2).reshape(n_chains, n_groups, 3, 9)
        self._after_t = np.ascontiguousarray(self._after.swapaxes(-1, -2))
        # The bone's translation (L, 0, d) in the joint frame, from the next point's
        # coordinates v' in the frame after the closing twist: v' @ _tproj, in that frame.
        tproj = self._after_t * self._tmask @ self._after
        diagonal = (tproj == tproj * np.eye(3)).all()
        self._tdiag = np.diagonal(tproj, axis1=-2, axis2=-1)[:, :, None] if diagonal else None
        self._tproj = tproj
        # d = the joint-frame z of the next point, from v': v' . _dvec (0 for two-DoF groups).
        self._dvec = self._after[..., 2, :] * self._one[..., None]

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
        Return the ``AngleRules`` ``(free_a, fixed_a, free_b, fixed_b)`` (C, G) of ``inverse``.

        A raw angle is ``atan2(...) * free + fixed``: free = 1 and fixed = 0 for a solved
        row, free = 0 and fixed = theta offset for a locked row (q = 0), both 0 where the
        group has no such angle (one-DoF ``a``, pads).

        Parameters
        ----------
        theta_offsets : sequence of array_like, chain c of shape (ndof_c,)
            D-H angle offsets (rad) per chain.
        locked : sequence of iterable of int, optional
            Locked rows per chain.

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
        return AngleRules.of(free_a, np.where(lock_a, off_a, 0.0), free_b,
                             np.where(lock_b, off_b, 0.0), lock_a | lock_b)

    def row_slots(self):
        """Per chain, each row's index into ``concatenate([a.ravel(), b.ravel()])`` of (C, G)."""
        size = self.n_chains * self.n_groups
        return [np.where(self.row_is_first[c], 0, size) + c * self.n_groups
                + self.row_group[c] for c in range(self.n_chains)]

    # ------------------------------------------------------------------------ inverse

    def inverse(self, points, rules, outputs=INVERSE_OUTPUTS):
        """
        Closed-form inverse of all chains (Appendix 2), either level.

        Each two-DoF group gives ``a = atan2(y, x)`` and ``b = atan2(z, hypot(x, y))`` of the
        next point in the current frame (computed as the atan2 in the frame rotated by a and
        W); each one-DoF group gives ``b = atan2(y, x)`` and the offset ``d = z``.

        The next point relative to the current origin, the remaining bones (point-to-point
        differences) and the rows of the current rotation are one stack of row vectors in the
        current frame, rotated by one product per step; the next point is always the stack's
        first row. The bone then ends at the next point (its translation in the joint frame
        is (L, 0, d), the next point's coordinates (L, ~0, d) with free angles), except where
        an angle is locked: the dropped part is then carried into the next bone.

        Parameters
        ----------
        points : ndarray, shape (N, C, G + 1, 3)
            Chain points (m) in each chain's base frame, ``points[:, c, pads[c]]`` at the
            origin and the pad points equal to it.
        rules : AngleRules
            From ``angle_rules``.
        outputs : collection of str
            The outputs wanted (``INVERSE_OUTPUTS``); the others are not computed.

        Returns
        -------
        dict
            ``a``, ``b`` (N, C, G) raw D-H angles (rad); ``L`` in-plane bone lengths and
            ``d`` out-of-plane offsets (0 for two-DoF groups) (N, C, G) (m); ``flex_R``
            (N, C, G, 3, 3) and ``origin`` (N, C, G, 3) (m): the flexion frame of each group
            (its z is the flexion axis, x-y the flexion plane, +y volar); ``joint_R``
            (N, C, G, 3, 3): the frame after all the group's rotations (same origin).

        """
        n, c, g_count = points.shape[0], self.n_chains, self.n_groups
        free_a, fixed_a, free_b, fixed_b, (scale_a, shift_a, scale_b, shift_b), _ = rules
        a_out, b_out = np.empty((n, c, g_count)), np.empty((n, c, g_count))
        out = {'a': a_out, 'b': b_out}
        want_flex, want_joint = 'flex_R' in outputs, 'joint_R' in outputs or 'origin' in outputs
        if want_flex:
            out['flex_R'] = flex = np.empty((n, c, g_count, 3, 3))
        if want_joint:
            joint = np.empty((n, c, g_count, 3, 3))             # joint frame . Rx(alpha)
        want_L, want_d, want_o = 'L' in outputs, 'd' in outputs, 'origin' in outputs
        if want_L or want_d or want_o:
            nxt = np.empty((n, c, g_count, 3))                   # next point, v'
        # Rows: point 1 (relative to the origin), the bones 1-2 ... (G-1)-G, the rows of R.
        T = np.empty((n, c, g_count + 3, 3))
        np.subtract(points[:, :, 2:], points[:, :, 1:-1], out=T[:, :, 1:g_count])
        T[:, :, 0] = points[:, :, 1]
        T[:, :, g_count:] = _EYE
        cs = np.empty((n, c, 1, 3))                              # (cos, sin, 1)
        cs[..., 2] = 1.0
        csv = cs[:, :, 0, :2]
        tdiag = self._tdiag
        for g in range(g_count):
            p = T[:, :, 0]
            a = np.arctan2(p[..., 1], p[..., 0], out=a_out[:, :, g])
            if scale_a[g]:
                a *= free_a[:, g]
            if shift_a[g]:
                a += fixed_a[:, g]
            np.cos(a[..., None] - _SHIFT, out=csv)
            T = T @ (cs @ self._ka[:, g]).reshape(n, c, 3, 3)   # flexion frame
            if want_flex:
                flex[:, :, g] = T[:, :, -3:]
            p = T[:, :, 0]
            b = np.arctan2(p[..., 1], p[..., 0], out=b_out[:, :, g])
            if scale_b[g]:
                b *= free_b[:, g]
            if shift_b[g]:
                b += fixed_b[:, g]
            np.cos(b[..., None] - _SHIFT, out=csv)
            T = T @ (cs @ self._kb[:, g]).reshape(n, c, 3, 3)   # joint frame . Rx(alpha)
            if want_joint:
                joint[:, :, g] = T[:, :, -3:]
            if want_L or want_d or want_o:
                nxt[:, :, g] = T[:, :, 0]
            if g + 1 < g_count:
                if rules.locked[g]:
                    # The part of the next point the bone does not reach starts the next bone.
                    v = T[:, :, 0]
                    T[:, :, 1] += v - (v * tdiag[:, g, 0] if tdiag is not None
                                       else (v[..., None, :] @ self._tproj[:, g])[..., 0, :])
                T = T[:, :, 1:]
        if want_L:
            out['L'] = nxt[..., 0]
        if want_d:
            out['d'] = (nxt[..., None, :] @ self._dvec[..., None])[..., 0, 0]
        if want_joint:
            out['joint_R'] = joint @ self._after_t
        if want_o:
            step = (nxt[..., None, :] @ self._tproj @ joint.swapaxes(-1, -2))[..., 0, :]
            origin = out['origin'] = np.zeros((n, c, g_count, 3))
            np.cumsum(step[:, :, :-1], axis=2, out=origin[:, :, 1:])
        return out

    # ------------------------------------------------------------------------ forward

    def forward(self, a, b, lengths, offsets):
        """
        Forward kinematics of all chains, base frames = identity.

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
        n, c, g_count = a.shape
        # Each group's whole step with its closing twist, M = Rz(a) W . Rz(b) Rx(alpha).
        cs = np.empty((n, c, g_count, 1, 3))
        cs[..., 2] = 1.0
        np.cos(a[..., None] - _SHIFT, out=cs[..., 0, :2])
        Ka = (cs @ self._ka).reshape(n, c, g_count, 3, 3)
        np.cos(b[..., None] - _SHIFT, out=cs[..., 0, :2])
        M = Ka @ (cs @ self._kb).reshape(n, c, g_count, 3, 3)
        # R[g] = joint frame g . Rx(alpha_g), the frame the next group starts from.
        R = np.empty((n, c, g_count, 3, 3))
        R[:, :, 0] = M[:, :, 0]
        for g in range(1, g_count):
            np.matmul(R[:, :, g - 1], M[:, :, g], out=R[:, :, g])
        # The bone (L, 0, d) in joint frame g is (L, 0, d) . Rx(alpha_g) in R[g].
        t = np.zeros((n, c, g_count, 1, 3))
        t[..., 0, 0] = lengths
        t[..., 0, 2] = offsets * self._one
        points = np.zeros((n, c, g_count + 1, 3))
        np.cumsum(((t @ self._after) @ R.swapaxes(-1, -2))[..., 0, :], axis=2,
                  out=points[:, :, 1:])
        joint_R = R @ self._after_t
        return points, joint_R
