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
one-dimensional operands, and a batch runs long inner loops (hence per-chain constants tiled
over the frames, and the bones summed in a point-first scratch). The scratch stack and its
views are built once per thread for one frame and for the last batch size.

A single frame has its own passes (``_inverse_single``, ``_forward_single``), the same steps
in fewer calls: every product is of flat views (turns tiled over the rows they turn, one
``exp`` per inverse turn), and the stack holds one copy of the rows of R per frame it returns,
each turned only as far as its frame, so no frame is stored in the loop.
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
                            'free_a fixed_a free_b fixed_b flags locked negated imaginary',
                            defaults=(None, None))):
    """
    Raw angle rules of ``StackedChains.inverse`` (from ``angle_rules``), (C, G) each.

    ``flags`` is ``(scale_a, shift_a, scale_b, shift_b)``: per group, whether any chain needs
    the multiplication by ``free`` / the addition of ``fixed`` (``inverse`` skips the additions
    no chain needs; its multiplication by ``-free`` also negates, so it always runs);
    ``locked`` (tuple of bool per group) whether any chain has a locked angle there.
    ``negated`` holds ``-free_a``, ``-fixed_a``, ``-free_b``, ``-fixed_b`` per group (tuples of
    G arrays (C,)), the form ``inverse`` uses for a batch; ``imaginary`` the same times i
    (complex) per group, ``(-i free_a, -i fixed_a or None, -i free_b, -i fixed_b or None)``
    (None: no addition), the form it uses for one frame (it derives either when None).
    """

    __slots__ = ()

    @classmethod
    def of(cls, free_a, fixed_a, free_b, fixed_b, locked):
        """Return the rules with their flags; ``locked`` (C, G) of bool."""
        arrays = (free_a, fixed_a, free_b, fixed_b)
        flags = tuple(tuple(bool(v) for v in (x != ref).any(axis=0))
                      for x, ref in zip(arrays, (1.0, 0.0, 1.0, 0.0)))
        negated = _negated(arrays)
        return cls(*arrays, flags, tuple(bool(v) for v in np.asarray(locked).any(axis=0)),
                   negated, _imaginary(negated, flags))


def _negated(arrays):
    """Return ``-x.T`` of each (C, G) array as a tuple of its G rows (C,)."""
    return tuple(tuple(np.ascontiguousarray(-np.asarray(x, dtype=float).T)) for x in arrays)


def _imaginary(negated, flags):
    """Return ``AngleRules.imaginary`` from ``negated`` and ``flags``."""
    (free_a, fixed_a, free_b, fixed_b), shift_a, shift_b = negated, flags[1], flags[3]
    return tuple((1j * free_a[g], 1j * fixed_a[g] if shift_a[g] else None, 1j * free_b[g],
                  1j * fixed_b[g] if shift_b[g] else None) for g in range(len(free_a)))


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
        # stack's rows (one frame tiles them over the rows it turns, to multiply flat views).
        self._turn_a = np.ascontiguousarray(_turn(alpha_first).T)
        self._turn_b = np.ascontiguousarray(_turn(alpha_after).T)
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
        one frame; the one-frame ``inverse`` keeps its own, per kind of frames wanted, see
        ``_inverse_single``); larger batches get scratch that is freed after the call, so a
        long recording leaves no memory behind. The outputs are always new arrays.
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
        """Scratch stack of a batch's ``inverse`` and its per-group views (``_workspace``)."""
        c, g_count = self.n_chains, self.n_groups
        lead = (n, c)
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
        turn_a, turn_b = _tiled(self._turn_a, n), _tiled(self._turn_b, n)
        ws.eye, ws.eye_src = stack[g_count:], _EYE[:, None, None, :]
        ws.rot = stack[g_count:].view('V24')[..., 0]                # the rows of R, (3, N, C)
        ws.rot12 = z12[g_count:]
        # -a, -b (N, C, G): negated raw angles, flipped once at the end.
        ws.angles = np.empty((2, n, c, g_count))
        ang_a, ang_b = ws.angles
        ws.turn = turn = np.empty(lead, dtype=complex)              # exp(-i angle)
        ws.turn_re, ws.turn_im = turn.real, turn.imag
        ws.steps = [(ys[g], xs[g], ang_a[..., g], ang_b[..., g], z01[g:], z12[g:],
                     z12[g + 1:], turn_a[g], turn_b[g], stack[g], stack[g + 1])
                    for g in range(g_count)]
        ws.tip_x, ws.tip_z = xs[:g_count], stack[:g_count, ..., 2]
        ws.one = self._one_t[:, None]
        ws.n = n
        return ws

    def _build_inverse_single(self, want_flex, want_joint):
        """
        Scratch of ``inverse`` for one frame: the rows of R once per stored frame.

        The stack is the G point rows, then per group k, last group first, a copy of the rows
        of R that ends as joint frame k and one that ends as flexion frame k (either only if
        wanted). Group g's Rz(a) and W turn the rows g ... up to its copies, its Rz(b) the
        same rows but its flexion copy, its closing twist the rows g + 1 ... up to group
        g + 1's copies: each a flat view of consecutive rows.
        """
        c, g_count = self.n_chains, self.n_groups
        block = 3 * (want_flex + want_joint)                        # rows of one group's copies
        n_rows = g_count + block * g_count
        ws = _Scratch()
        ws.stack = stack = np.empty((n_rows, c, 3))
        # The points 1 ... G after a zero row, (G + 1, C, 3): the first G rows of the stack
        # are its differences (one subtraction of flat operands).
        ws.chain = chain = np.zeros((g_count + 1, c, 3))
        ws.load = chain[1:].transpose(1, 0, 2)[None]                # (1, C, G, 3)
        size = g_count * c * 3
        ws.diff = chain.reshape(-1)[c * 3:], chain.reshape(-1)[:size], stack.reshape(-1)[:size]
        ws.eye = stack[g_count:].reshape(-1) if block else None
        ws.eye_src = np.tile(_EYE[:, None], (block // 3 * g_count, c, 1)).ravel()
        # The atan2 of each angle as a complex number (imaginary part 0) times -i free, plus
        # -i fixed: exp's argument, -a, -b (negated raw angles) in its imaginary part, NaN
        # or 0 in its real part (so that exp does not warn), (2, C, G).
        atan = np.zeros((2, c, g_count), dtype=complex)
        ws.args = args = np.zeros((2, c, g_count), dtype=complex)
        imag = args.imag
        ws.args_im_out = imag[:, None]                              # (2, 1, C, G)
        ws.turn = np.empty(c, dtype=complex)
        xs, ys = stack[..., 0], stack[..., 1]
        z01 = stack[..., :2].view(complex)[..., 0]                  # x + iy, (rows, C)
        z12 = stack[..., 1:].view(complex)[..., 0]                  # y + iz
        ws.steps = []
        for g in range(g_count):
            end_a = g_count + block * (g_count - g)                 # after group g's copies
            end_b, end_next = end_a - 3 * want_flex, end_a - block
            tile = np.empty((end_a - g, c), dtype=complex)          # exp(-i t) over the rows
            ws.steps.append((g, ys[g], xs[g], atan[0, :, g], atan.real[0, :, g], args[0, :, g],
                             atan[1, :, g], atan.real[1, :, g], args[1, :, g], tile,
                             _flat(z01[g:end_a]), _flat(tile),
                             _flat(z01[g:end_b]), _flat(tile[:end_b - g]),
                             _flat(z12[g:end_a]), np.tile(self._turn_a[g], end_a - g),
                             _flat(z12[g + 1:end_next]),
                             np.tile(self._turn_b[g], max(end_next - g - 1, 0)),
                             stack[g], stack[g + 1] if g + 1 < g_count else None))
        copies = stack[g_count:].reshape(g_count, block // 3, 3, c, 3)[::-1]
        copies = copies.transpose(1, 3, 0, 2, 4)[:, None]           # (kinds, 1, C, G, 3, 3)
        if want_joint:
            # A NaN in a first point's z alone leaves a but not b finite: the first joint
            # frame spreads the NaN (x, y) of the rows of R to their z, as the full 3x3 step
            # does (all copies but the first flexion frame, stored before).
            ws.rot12 = _flat(z12[g_count:n_rows - 3 * want_flex])
            ws.ones = np.ones(ws.rot12.shape, dtype=complex)
            ws.joint_out = copies[0]
        if want_flex:
            ws.flex_out = copies[-1]
        ws.tip_x_out = stack[:g_count, :, 0].T[None]                # (1, C, G)
        ws.tip_z_out = stack[:g_count, :, 2].T[None]
        ws.one = self._one[None]
        return ws

    def _build_forward(self, n):
        """Scratch rows of ``forward`` and its per-group views (see ``_workspace``)."""
        if n == 1:
            return self._build_forward_single()
        c, g_count = self.n_chains, self.n_groups
        ws = _Scratch()
        ws.rows = rows = np.empty((3, n, c, 3))                     # the rows of R
        ws.z01 = rows[..., :2].view(complex)[..., 0]                # x + iy, (3, N, C)
        ws.z12 = rows[..., 1:].view(complex)[..., 0]                # y + iz
        # -a + 0 b (NaN where b is) and -b, (N, C, G), and their exp(-i ...) per group,
        # broadcast over the rows, (G, N, C).
        ws.angles = np.empty((2, n, c, g_count))
        ws.turns = turns = np.empty((2, n, c, g_count), dtype=complex)
        flat = turns.reshape(-1)
        ws.angles_flat, ws.turns_re, ws.turns_im = ws.angles.reshape(-1), flat.real, flat.imag
        ws.eye, ws.eye_src = rows, _EYE[:, None, None, :]
        per_group = turns.transpose(0, 3, 1, 2)
        twist_a, twist_b = _tiled(self._turn_a, n), _tiled(self._turn_b, n)
        # The bones are summed group by group in a point-first scratch (G + 1, 3, N, C)
        # (point 0 stays zero), from L and d * one per group (G, N, C).
        ws.sums = np.zeros((g_count + 1, 3, n, c))
        ws.length, ws.offset = np.empty((2, g_count, n, c))
        ws.term = np.empty((3, n, c))
        ws.rows_x, ws.rows_z = rows[..., 0], rows[..., 2]
        ws.one = self._one_t[:, None]
        ws.rot = rows.view('V24')[..., 0]
        ws.steps = [(per_group[0, g], twist_a[g], per_group[1, g],
                     twist_b[g] if g + 1 < g_count else None) for g in range(g_count)]
        ws.single, ws.n = False, n
        return ws

    def _build_forward_single(self):
        """Scratch of ``forward`` for one frame: the rows of R once per joint frame."""
        c, g_count = self.n_chains, self.n_groups
        ws = _Scratch()
        # Copy k of the rows of R, (G, 3, C, 3), ends as joint frame k: group g turns the
        # copies g ... (flat views) and its closing twist the copies g + 1 ...
        ws.frames = frames = np.empty((g_count, 3, c, 3))
        z01 = frames[..., :2].view(complex)[..., 0]                 # x + iy, (G, 3, C)
        z12 = frames[..., 1:].view(complex)[..., 0]                 # y + iz
        ws.eye = frames.reshape(-1)
        ws.eye_src = np.tile(_EYE[:, None], (g_count, 1, c, 1)).ravel()
        # -a + 0 b (NaN where b is) and -b (1, C, G) and their exp(-i ...), tiled over the
        # copies and rows (2, G, G, 3, C) (group g, copy k: used for k >= g).
        ws.angles = np.empty((2, 1, c, g_count))
        ws.ang_a, ws.ang_b = ws.angles
        ws.zeros = np.zeros((1, c, g_count))
        ws.angles_flat = ws.angles.reshape(-1)
        turns = np.empty((2, 1, c, g_count), dtype=complex)
        flat = turns.reshape(-1)
        ws.turns_re, ws.turns_im = flat.real, flat.imag
        ws.tiled = tiled = np.empty((2, g_count, g_count, 3, c), dtype=complex)
        ws.tiled_src = turns[:, 0].transpose(0, 2, 1)[:, :, None, None]
        ws.steps = [(_flat(z01[g:]), _flat(tiled[0, g, g:]), _flat(z12[g:]),
                     np.tile(self._turn_a[g], 3 * (g_count - g)), _flat(tiled[1, g, g:]),
                     _flat(z12[g + 1:]) if g + 1 < g_count else None,
                     np.tile(self._turn_b[g], 3 * (g_count - g - 1)))
                    for g in range(g_count)]
        # The bones R (L, 0, d): one matmul of the joint frames and (L, 0, d) (in a scratch
        # whose y stays 0), summed in a scratch whose point 0 stays zero.
        ws.joint_out = frames.transpose(2, 0, 1, 3)[None]           # (1, C, G, 3, 3)
        ws.bone_local = np.zeros((1, c, g_count, 3, 1))
        ws.length, ws.offset = ws.bone_local[..., 0, 0], ws.bone_local[..., 2, 0]
        ws.bone = np.empty((1, c, g_count, 3, 1))
        ws.bone3 = ws.bone[..., 0]
        ws.sums = np.zeros((1, c, g_count + 1, 3))
        ws.sums_after = ws.sums[:, :, 1:]
        ws.single, ws.n = True, 1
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
        if n == 1:
            return self._inverse_single(points, rules, outputs)
        ws = self._workspace('inverse', n)
        *_, (_, shift_a, _, shift_b), locked, negated, _ = rules
        nfree_a, nfixed_a, nfree_b, nfixed_b = negated or _negated(rules[:4])
        want_flex, want_joint = 'flex_R' in outputs, 'joint_R' in outputs or 'origin' in outputs
        want_L, want_d, want_o = 'L' in outputs, 'd' in outputs, 'origin' in outputs
        if points.dtype != float or points.strides[-1] != points.itemsize:
            points = np.ascontiguousarray(points, dtype=float)
        ws.points[...] = points.view('V24')[..., 0].transpose(2, 0, 1)[1:]
        np.subtract(ws.bones, ws.before, out=ws.bones)              # overlap: numpy buffers
        ws.eye[...] = ws.eye_src
        rot, turn, turn_re, turn_im = ws.rot, ws.turn, ws.turn_re, ws.turn_im
        if want_flex:
            out_flex = np.empty((n, c, g_count, 3, 3))
            flex = _blocks(out_flex)
        if want_joint:
            out_joint = np.empty((n, c, g_count, 3, 3))
            joint = _blocks(out_joint)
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
        if want_L or want_o:
            L = np.empty((n, c, g_count))
            L.transpose(2, 0, 1)[...] = ws.tip_x
            if want_L:
                out['L'] = L
        if want_d or want_o:
            d = np.empty((n, c, g_count))
            np.multiply(ws.tip_z, ws.one, out=d.transpose(2, 0, 1))
            if want_d:
                out['d'] = d
        if want_o:
            origin = out['origin'] = np.empty((n, c, g_count, 3))
            origin[:, :, 0] = 0.0
            np.add.accumulate(_steps(out_joint[:, :, :-1], L[..., :-1], d[..., :-1]), axis=2,
                              out=origin[:, :, 1:])
        return out

    def _inverse_single(self, points, rules, outputs):
        """
        Return ``inverse`` of one frame: the same steps in fewer numpy calls.

        Each negated raw angle is the atan2 (as a complex number) times ``-i free`` plus
        ``-i fixed``, so that its real part is NaN where it is and ``exp`` gives the turn
        ``exp(-i t)`` in one call without a warning; the turn is tiled over the rows it
        turns. The wanted frames are turned in place (see ``_build_inverse_single``) and
        copied out at once.
        """
        *_, flags, locked, negated, imaginary = rules
        imaginary = imaginary or _imaginary(negated or _negated(rules[:4]), flags)
        want_flex, want_joint = 'flex_R' in outputs, 'joint_R' in outputs or 'origin' in outputs
        cache = getattr(self._scratch, 'inverse_single', None)
        if cache is None:
            cache = self._scratch.inverse_single = [None] * 4       # per (flex, joint) wanted
        kind = 2 * want_flex + want_joint
        ws = cache[kind]
        if ws is None:
            ws = cache[kind] = self._build_inverse_single(want_flex, want_joint)
        np.copyto(ws.load, points[:, :, 1:])
        np.subtract(*ws.diff[:2], out=ws.diff[2])
        if ws.eye is not None:
            ws.eye[...] = ws.eye_src
        turn = ws.turn
        for (g, y, x, atan_a, real_a, arg_a, atan_b, real_b, arg_b, tile, rows_a, tiled_a,
             rows_b, tiled_b, rows12, twist_a, rows12_next, twist_b, u, u_next), (
                free_a, fixed_a, free_b, fixed_b) in zip(ws.steps, imaginary):
            np.arctan2(y, x, out=real_a)
            np.multiply(atan_a, free_a, out=arg_a)
            if fixed_a is not None:
                arg_a += fixed_a
            np.exp(arg_a, out=turn)
            tile[...] = turn
            rows_a *= tiled_a                                       # Rz(a)
            rows12 *= twist_a                                       # W: flexion frame
            np.arctan2(y, x, out=real_b)
            np.multiply(atan_b, free_b, out=arg_b)
            if fixed_b is not None:
                arg_b += fixed_b
            np.exp(arg_b, out=turn)
            tile[...] = turn
            rows_b *= tiled_b                                       # Rz(b): joint frame
            if want_joint and not g:
                ws.rot12 *= ws.ones                                 # spread NaN (x, y) to z
            if u_next is not None:
                if locked[g]:
                    # The part of the next point u the bone does not reach starts the next bone.
                    u_next += u - u * self._tmask[g]
                rows12_next *= twist_b                              # closing twist
        a, b = np.negative(ws.args_im_out)
        out = {'a': a, 'b': b}
        if want_flex:
            out['flex_R'] = ws.flex_out.copy()
        if want_joint:
            out_joint = out['joint_R'] = ws.joint_out.copy()
        want_o = 'origin' in outputs
        if want_o or 'L' in outputs:
            L = out['L'] = ws.tip_x_out.copy()
        if want_o or 'd' in outputs:
            d = out['d'] = ws.tip_z_out.copy()
            d *= ws.one
        if want_o:
            origin = out['origin'] = np.empty(d.shape + (3,))
            origin[:, :, 0] = 0.0
            np.add.accumulate(_steps(out_joint[:, :, :-1], L[..., :-1], d[..., :-1]), axis=2,
                              out=origin[:, :, 1:])
        for key in ('L', 'd'):
            if key not in outputs:
                out.pop(key, None)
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
        if ws.single:
            return self._forward_single(ws, a, b, lengths, offsets)
        angles = ws.angles
        np.multiply(b, 0.0, out=angles[0])
        angles[0] -= a
        np.negative(b, out=angles[1])
        np.cos(ws.angles_flat, out=ws.turns_re)
        np.sin(ws.angles_flat, out=ws.turns_im)
        ws.eye[...] = ws.eye_src
        z01, z12, rot = ws.z01, ws.z12, ws.rot
        joint_R = np.empty((n, c, g_count, 3, 3))
        joint = _blocks(joint_R)
        points = np.empty((n, c, g_count + 1, 3))
        sums, term, length, offset = ws.sums, ws.term, ws.length, ws.offset
        shape = (n, c, g_count)
        np.copyto(length, np.broadcast_to(lengths, shape).transpose(2, 0, 1))
        np.multiply(np.broadcast_to(offsets, shape).transpose(2, 0, 1), ws.one, out=offset)
        for g, (turn_a, twist_a, turn_b, twist_b) in enumerate(ws.steps):
            z01 *= turn_a                                           # Rz(a)
            z12 *= twist_a                                          # W
            z01 *= turn_b                                           # Rz(b)
            joint[g] = rot
            step = np.multiply(ws.rows_x, length[g], out=sums[g + 1])     # x L + z d, summed
            step += np.multiply(ws.rows_z, offset[g], out=term)
            step += sums[g]
            if twist_b is not None:
                z12 *= twist_b                                      # closing twist
        points.transpose(2, 3, 0, 1)[...] = sums
        return points, joint_R

    def _forward_single(self, ws, a, b, lengths, offsets):
        """
        Return ``forward`` of one frame: the same steps in fewer numpy calls.

        The rows of R are turned once per joint frame (so no frame is stored) and the bones
        are summed in scratch.
        """
        ang_a = ws.ang_a
        np.multiply(b, ws.zeros, out=ang_a)
        ang_a -= a
        np.negative(b, out=ws.ang_b)
        np.cos(ws.angles_flat, out=ws.turns_re)
        np.sin(ws.angles_flat, out=ws.turns_im)
        ws.tiled[...] = ws.tiled_src
        ws.eye[...] = ws.eye_src
        for z01, turn_a, z12, twist_a, turn_b, z12_next, twist_b in ws.steps:
            z01 *= turn_a                                           # Rz(a)
            z12 *= twist_a                                          # W
            z01 *= turn_b                                           # Rz(b)
            if z12_next is not None:
                z12_next *= twist_b                                 # closing twist
        joint_R = ws.joint_out.copy()
        np.copyto(ws.length, lengths)
        np.multiply(offsets, self._one, out=ws.offset)
        np.matmul(joint_R, ws.bone_local, out=ws.bone)
        np.add.accumulate(ws.bone3, axis=2, out=ws.sums_after)
        return ws.sums.copy(), joint_R


class _Scratch:
    """Scratch arrays and views of one ``StackedChains`` pass (attributes)."""


def _blocks(frames):
    """View frames (N, C, G, 3, 3) as their rows, (G, 3, N, C) blocks of 3."""
    return frames.view('V24')[..., 0].transpose(2, 3, 0, 1)


def _flat(view):
    """Return a view's elements as a one-dimensional view (uniform strides; never a copy)."""
    return np.reshape(view, -1, copy=False)


def _tiled(turns, n):
    """Return group-first factors (G, C) tiled over N frames, (G, N, C) (long inner loops)."""
    return np.ascontiguousarray(np.broadcast_to(turns[:, None], (turns.shape[0], n)
                                                + turns.shape[1:]))


def _steps(joint_R, lengths, offsets):
    """Return each bone (L, 0, d) in the base frame, ``joint_R @ (L, 0, d)`` (N, C, G, 3)."""
    step = joint_R[..., 0] * lengths[..., None]
    step += joint_R[..., 2] * offsets[..., None]
    return step
