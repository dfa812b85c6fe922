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

Both passes carry row vectors (the chain's remaining points, the rows of the current rotation)
in the current frame and turn them one elementary rotation at a time. ``v @ Rz(t)`` turns the
pair (x, y) of v, ``v @ Rx(t)`` the pair (y, z): each is one complex multiplication by
``exp(-i t)`` of a complex view of the stack (x + iy, resp. y + iz), for all rows and chains at
once. Inside, the stack is row-first, ``(rows, N, C, 3)``, and a single frame drops its batch
axis (``(rows, C, 3)``): the single-frame cost is numpy's per-call overhead, lowest for
one-dimensional operands (hence also constants tiled over the rows, and the scratch stack with
its views built once per thread for one frame and for the last batch size), and a batch runs
long inner loops (hence per-chain constants tiled over the frames, and the bones summed in a
point-first scratch).
"""

from collections import namedtuple
import threading

import numpy as np

_EYE = np.eye(3)

#: Largest batch (frames) whose scratch arrays are kept for the next call (per thread); the
#: pipeline's chunks are 1024 frames.
MAX_CACHED_FRAMES = 4096

#: Outputs ``StackedChains.inverse`` can return.
INVERSE_OUTPUTS = ('a', 'b', 'L', 'd', 'flex_R', 'joint_R', 'origin')


class AngleRules(namedtuple('AngleRules',
                            'free_a fixed_a free_b fixed_b flags locked negated',
                            defaults=(None,))):
    """
    Raw angle rules of ``StackedChains.inverse`` (from ``angle_rules``), (C, G) each.

    ``flags`` is ``(scale_a, shift_a, scale_b, shift_b)``: per group, whether any chain needs
    the multiplication by ``free`` / the addition of ``fixed`` (``inverse`` skips the additions
    no chain needs; its multiplication by ``-free`` also negates, so it always runs);
    ``locked`` (tuple of bool per group) whether any chain has a locked angle there.
    ``negated`` holds ``-free_a``, ``-fixed_a``, ``-free_b``, ``-fixed_b`` per group (tuples of
    G arrays (C,)), the form ``inverse`` uses (it derives them when ``negated`` is None).
    """

    __slots__ = ()

    @classmethod
    def of(cls, free_a, fixed_a, free_b, fixed_b, locked):
        """Return the rules with their flags; ``locked`` (C, G) of bool."""
        arrays = (free_a, fixed_a, free_b, fixed_b)
        flags = tuple(tuple(bool(v) for v in (x != ref).any(axis=0))
                      for x, ref in zip(arrays, (1.0, 0.0, 1.0, 0.0)))
        return cls(*arrays, flags, tuple(bool(v) for v in np.asarray(locked).any(axis=0)),
                   _negated(arrays))


def _negated(arrays):
    """Return ``-x.T`` of each (C, G) array as a tuple of its G rows (C,)."""
    return tuple(tuple(np.ascontiguousarray(-np.asarray(x, dtype=float).T)) for x in arrays)


def rx(alpha):
    """Return the rotation Rx(alpha), shape (3, 3) (same entries as ``dh_transform``)."""
    ca, sa = np.cos(alpha), np.sin(alpha)
    return np.array([[1.0, 0.0, 0.0], [0.0, ca, -sa], [0.0, sa, ca]])


def _turn(alpha):
    """Return ``exp(-i alpha)`` with the entries of ``rx(alpha)``: ``v @ Rx`` on (y + iz)."""
    return np.cos(alpha) - 1j * np.sin(alpha)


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
        alpha_first = np.zeros((n_chains, n_groups))    # W = Rx(alpha_first), 0: W = I
        alpha_after = np.zeros((n_chains, n_groups))    # Rx(alpha) closing each group
        self.row_group, self.row_is_first = [], []
        for c, lay in enumerate(self.layouts):
            groups, firsts = [], []
            row = 0
            for k, dof in enumerate(lay.dofs):
                g = self.pads[c] + k
                if dof == 2:
                    self.two_dof[c, g] = True
                    alpha_first[c, g] = lay.alphas[row]
                    groups += [g, g]
                    firsts += [True, False]
                else:
                    self.one_dof[c, g] = True
                    groups.append(g)
                    firsts.append(False)
                alpha_after[c, g] = lay.alphas[row + dof - 1]
                row += dof
            self.row_group.append(np.array(groups, dtype=int))
            self.row_is_first.append(np.array(firsts, dtype=bool))
        self._one = self.one_dof.astype(float)
        # The twists as complex factors on (y + iz), group-first (G, C), broadcast over a
        # stack's rows; for one frame also tiled over the rows the inverse turns (W: g ...,
        # the closing twist: g + 1 ..., of G + 3) and the forward's 3 rows, to multiply a flat
        # view without broadcasting.
        self._turn_a = np.ascontiguousarray(_turn(alpha_first).T)
        self._turn_b = np.ascontiguousarray(_turn(alpha_after).T)
        n_rows = n_groups + 3
        self._turn_a_rows = [np.tile(t, n_rows - g) for g, t in enumerate(self._turn_a)]
        self._turn_b_rows = [np.tile(t, n_rows - g - 1) for g, t in enumerate(self._turn_b)]
        self._turn_a_3 = [np.tile(t, 3) for t in self._turn_a]
        self._turn_b_3 = [np.tile(t, 3) for t in self._turn_b]
        # The bone's translation in the joint frame is (L, 0, d) of the next point's
        # coordinates u there: u * _tmask (d only for one-DoF groups), group-first (G, C, 3).
        self._tmask = np.zeros((n_groups, n_chains, 3))
        self._tmask[..., 0] = 1.0
        self._tmask[..., 2] = self._one.T
        self._one_t = np.ascontiguousarray(self._one.T)
        self._scratch = threading.local()

    def __getstate__(self):
        """Return the state without the per-thread scratch arrays."""
        state = self.__dict__.copy()
        del state['_scratch']
        return state

    def __setstate__(self, state):
        """Restore the state, with empty scratch arrays."""
        self.__dict__.update(state)
        self._scratch = threading.local()

    def _workspace(self, kind, n):
        """
        Return the scratch arrays and views of ``inverse`` or ``forward`` for N frames.

        Those of one frame and of the last batch size up to ``MAX_CACHED_FRAMES`` are built
        once per thread and reused (building the views costs about as much as the math at
        one frame); larger batches get scratch that is freed after the call, so a long
        recording leaves no memory behind. The outputs are always new arrays.
        """
        build = self._build_inverse if kind == 'inverse' else self._build_forward
        if n > MAX_CACHED_FRAMES:
            return build(n)
        key = kind if n == 1 else kind + '_batch'
        cached = getattr(self._scratch, key, None)
        if cached is None or cached.n != n:
            cached = build(n)
            setattr(self._scratch, key, cached)
        return cached

    def _build_inverse(self, n):
        """Scratch stack of ``inverse`` and its per-group views (see ``_workspace``)."""
        c, g_count = self.n_chains, self.n_groups
        single = n == 1
        lead = (c,) if single else (n, c)
        ws = _Scratch()
        # Rows: point 1 (relative to the origin), the bones 1-2 ... (G-1)-G, the rows of R.
        ws.stack = stack = np.empty((g_count + 3,) + lead + (3,))
        # The chain points 1 ... G as 24-byte items (a copy with long inner loops), then each
        # but the first minus its predecessor, in place.
        ws.points = stack[:g_count].view('V24')[..., 0]
        ws.bones, ws.before = stack[1:g_count], stack[:g_count - 1]
        xs, ys = stack[..., 0], stack[..., 1]
        z01 = stack[..., :2].view(complex)[..., 0]                  # x + iy, (rows, N, C)
        z12 = stack[..., 1:].view(complex)[..., 0]                  # y + iz
        if single:                                                  # flat: rows g ... at g * C
            z12, cut, turn_a, turn_b = z12.reshape(-1), c, self._turn_a_rows, self._turn_b_rows
            ws.eye = stack[g_count:].reshape(-1)
            ws.eye_src = np.tile(_EYE[:, None], (1, c, 1)).ravel()
        else:
            cut, turn_a, turn_b = 1, _tiled(self._turn_a, n), _tiled(self._turn_b, n)
            ws.eye, ws.eye_src = stack[g_count:], _EYE[:, None, None, :]
        ws.rot = stack[g_count:].view('V24')[..., 0]                # the rows of R, (3, N, C)
        ws.rot12 = z12[g_count * cut:]
        # -a, -b (N, C, G): negated raw angles, flipped once at the end.
        ws.angles = np.empty((2, n, c, g_count))
        ang_a, ang_b = ws.angles[:, 0] if single else ws.angles
        ws.turn = turn = np.empty(lead, dtype=complex)              # exp(-i angle)
        ws.turn_re, ws.turn_im = turn.real, turn.imag
        ws.steps = [(ys[g], xs[g], ang_a[..., g], ang_b[..., g], z01[g:], z12[g * cut:],
                     z12[(g + 1) * cut:], turn_a[g], turn_b[g], stack[g], stack[g + 1])
                    for g in range(g_count)]
        ws.tip_x, ws.tip_z = xs[:g_count], stack[:g_count, ..., 2]
        ws.one = self._one_t if single else self._one_t[:, None]
        ws.single, ws.n = single, n
        return ws

    def _build_forward(self, n):
        """Scratch rows of ``forward`` and its per-group views (see ``_workspace``)."""
        c, g_count = self.n_chains, self.n_groups
        single = n == 1
        lead = (c,) if single else (n, c)
        ws = _Scratch()
        ws.rows = rows = np.empty((3,) + lead + (3,))               # the rows of R
        z01 = rows[..., :2].view(complex)[..., 0]                   # x + iy, (3, N, C)
        z12 = rows[..., 1:].view(complex)[..., 0]                   # y + iz
        # -a + 0 b (NaN where b is) and -b, (N, C, G), and their exp(-i ...) per group: one
        # frame spreads them over the 3 rows of R, (G, 3 * C), to turn flat views of the rows
        # (one-dimensional products); a batch broadcasts them over the rows, (G, N, C).
        ws.angles = np.empty((2, n, c, g_count))
        ws.turns = turns = np.empty((2, n, c, g_count), dtype=complex)
        flat = turns.reshape(-1)
        ws.angles_flat, ws.turns_re, ws.turns_im = ws.angles.reshape(-1), flat.real, flat.imag
        if single:
            ws.z01, ws.z12 = z01.reshape(-1), z12.reshape(-1)
            ws.eye, ws.eye_src = rows.reshape(-1), np.tile(_EYE[:, None], (1, c, 1)).ravel()
            spread = np.empty((2, g_count, 3, c), dtype=complex)
            ws.spread, ws.spread_src = spread, turns[:, 0].transpose(0, 2, 1)[:, :, None]
            per_group = spread.reshape(2, g_count, 3 * c)
            twist_a, twist_b = self._turn_a_3, self._turn_b_3
        else:
            ws.z01, ws.z12 = z01, z12
            ws.eye, ws.eye_src = rows, _EYE[:, None, None, :]
            ws.spread = None
            per_group = turns.transpose(0, 3, 1, 2)
            twist_a, twist_b = _tiled(self._turn_a, n), _tiled(self._turn_b, n)
            # A batch sums the bones group by group in a point-first scratch (G + 1, 3, N, C)
            # (point 0 stays zero), from L and d * one per group (G, N, C).
            ws.sums = np.zeros((g_count + 1, 3, n, c))
            ws.length, ws.offset = np.empty((2, g_count, n, c))
            ws.term = np.empty((3, n, c))
            ws.rows_x, ws.rows_z = rows[..., 0], rows[..., 2]
            ws.one = self._one_t[:, None]
        ws.rot = rows.view('V24')[..., 0]
        ws.steps = [(per_group[0, g], twist_a[g], per_group[1, g],
                     twist_b[g] if g + 1 < g_count else None) for g in range(g_count)]
        ws.single, ws.n = single, n
        return ws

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
        current frame; each elementary rotation (Rz(a), W, Rz(b), the closing twist) turns
        the stack by one complex multiplication; the next point is always the stack's first
        remaining row. The closing twist turns only the rows after it, so the next point u
        stays in the joint frame: the bone ends there (its translation in the joint frame is
        (L, 0, d), u = (L, ~0, d) with free angles), except where an angle is locked: the
        dropped part of u is then carried into the next bone. The last group's closing twist
        is not needed. Angles are solved negated (the turn by t is
        ``exp(-i t) = cos(-t) + i sin(-t)``) and flipped once at the end.

        Parameters
        ----------
        points : ndarray, shape (N, C, G + 1, 3)
            Chain points (m) in each chain's base frame, ``points[:, c, pads[c]]`` at the
            origin and the pad points equal to it.
        rules : AngleRules
            From ``angle_rules``.
        outputs : collection of str
            The outputs wanted (``INVERSE_OUTPUTS``); the others are not computed (``a``
            and ``b`` are always returned).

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
        *_, (_, shift_a, _, shift_b), locked, negated = rules
        nfree_a, nfixed_a, nfree_b, nfixed_b = negated or _negated(rules[:4])
        want_flex, want_joint = 'flex_R' in outputs, 'joint_R' in outputs or 'origin' in outputs
        want_L, want_d, want_o = 'L' in outputs, 'd' in outputs, 'origin' in outputs
        ws = self._workspace('inverse', n)
        single = ws.single
        if points.dtype != float or points.strides[-1] != points.itemsize:
            points = np.ascontiguousarray(points, dtype=float)
        src = points.view('V24')[..., 0].transpose(2, 0, 1)[1:]
        ws.points[...] = src[:, 0] if single else src
        np.subtract(ws.bones, ws.before, out=ws.bones)              # overlap: numpy buffers
        ws.eye[...] = ws.eye_src
        rot, turn, turn_re, turn_im = ws.rot, ws.turn, ws.turn_re, ws.turn_im
        if want_flex:
            out_flex = np.empty((n, c, g_count, 3, 3))
            flex = _blocks(out_flex, single)
        if want_joint:
            out_joint = np.empty((n, c, g_count, 3, 3))
            joint = _blocks(out_joint, single)
        for g, (y, x, ang_a, ang_b, rows01, rows12, rows12_next, twist_a, twist_b, u,
                u_next) in enumerate(ws.steps):
            t = np.arctan2(y, x, out=ang_a)
            t *= nfree_a[g]
            if shift_a[g]:
                t += nfixed_a[g]
            np.cos(t, out=turn_re)
            np.sin(t, out=turn_im)
            rows01 *= turn                                          # Rz(a)
            rows12 *= twist_a                                       # W: flexion frame
            if want_flex:
                flex[g] = rot
            t = np.arctan2(y, x, out=ang_b)
            t *= nfree_b[g]
            if shift_b[g]:
                t += nfixed_b[g]
            np.cos(t, out=turn_re)
            np.sin(t, out=turn_im)
            rows01 *= turn                                          # Rz(b): joint frame
            if want_joint:
                if not g:
                    # A NaN in a first point's z alone leaves a but not b finite: spread the
                    # NaN (x, y) of the rows of R to their z, as the full 3x3 step does.
                    ws.rot12 *= 1.0
                joint[g] = rot
            if g + 1 < g_count:
                if locked[g]:
                    # The part of the next point u the bone does not reach starts the next bone.
                    u_next += u - u * self._tmask[g]
                rows12_next *= twist_b                              # closing twist
        angles = np.negative(ws.angles)
        out = {'a': angles[0], 'b': angles[1]}
        if want_flex:
            out['flex_R'] = out_flex
        if want_joint:
            out['joint_R'] = out_joint
        by_group = (slice(None), 0) if single else (slice(None),)
        if want_L or want_o:
            L = np.empty((n, c, g_count))
            L.transpose(2, 0, 1)[by_group] = ws.tip_x
            if want_L:
                out['L'] = L
        if want_d or want_o:
            d = np.empty((n, c, g_count))
            np.multiply(ws.tip_z, ws.one, out=d.transpose(2, 0, 1)[by_group])
            if want_d:
                out['d'] = d
        if want_o:
            origin = out['origin'] = np.empty((n, c, g_count, 3))
            origin[:, :, 0] = 0.0
            np.add.accumulate(_steps(out_joint[:, :, :-1], L[..., :-1], d[..., :-1]), axis=2,
                              out=origin[:, :, 1:])
        return out

    # ------------------------------------------------------------------------ forward

    def forward(self, a, b, lengths, offsets):
        """
        Forward kinematics of all chains, base frames = identity.

        The rows of the rotation are turned group by group by Rz(a), W, Rz(b) and the closing
        twist (complex multiplications, as in ``inverse``); each joint frame is stored before
        its closing twist. A NaN ``b`` is carried into that group's ``a`` so that it voids
        the whole frame, as a full 3x3 step would.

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
        ws = self._workspace('forward', n)
        angles = ws.angles
        np.multiply(b, 0.0, out=angles[0])
        angles[0] -= a
        np.negative(b, out=angles[1])
        np.cos(ws.angles_flat, out=ws.turns_re)
        np.sin(ws.angles_flat, out=ws.turns_im)
        if ws.spread is not None:
            ws.spread[...] = ws.spread_src
        ws.eye[...] = ws.eye_src
        z01, z12, rot = ws.z01, ws.z12, ws.rot
        joint_R = np.empty((n, c, g_count, 3, 3))
        joint = _blocks(joint_R, ws.single)
        points = np.empty((n, c, g_count + 1, 3))
        if ws.single:
            sums = None
        else:
            sums, term, length, offset = ws.sums, ws.term, ws.length, ws.offset
            shape = (n, c, g_count)
            np.copyto(length, np.broadcast_to(lengths, shape).transpose(2, 0, 1))
            np.multiply(np.broadcast_to(offsets, shape).transpose(2, 0, 1), ws.one, out=offset)
        for g, (turn_a, twist_a, turn_b, twist_b) in enumerate(ws.steps):
            z01 *= turn_a                                           # Rz(a)
            z12 *= twist_a                                          # W
            z01 *= turn_b                                           # Rz(b)
            joint[g] = rot
            if sums is not None:                                    # x L + z d, summed
                step = np.multiply(ws.rows_x, length[g], out=sums[g + 1])
                step += np.multiply(ws.rows_z, offset[g], out=term)
                step += sums[g]
            if twist_b is not None:
                z12 *= twist_b                                      # closing twist
        if sums is None:
            points[:, :, 0] = 0.0
            np.add.accumulate(_steps(joint_R, lengths, offsets * self._one), axis=2,
                              out=points[:, :, 1:])
        else:
            points.transpose(2, 3, 0, 1)[...] = sums
        return points, joint_R


class _Scratch:
    """Scratch arrays and views of one ``StackedChains`` pass (attributes)."""


def _blocks(frames, single):
    """View frames (N, C, G, 3, 3) as their rows, (G, 3, N, C) blocks of 3 (N = 1: (G, 3, C))."""
    blocks = frames.view('V24')[..., 0].transpose(2, 3, 0, 1)
    return blocks[:, :, 0] if single else blocks


def _tiled(turns, n):
    """Return group-first factors (G, C) tiled over N frames, (G, N, C) (long inner loops)."""
    return np.ascontiguousarray(np.broadcast_to(turns[:, None], (turns.shape[0], n)
                                                + turns.shape[1:]))


def _steps(joint_R, lengths, offsets):
    """Return each bone (L, 0, d) in the base frame, ``joint_R @ (L, 0, d)`` (N, C, G, 3)."""
    step = joint_R[..., 0] * lengths[..., None]
    step += joint_R[..., 2] * offsets[..., None]
    return step
