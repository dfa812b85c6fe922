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
The compiled per-frame kernel of the closed form: markers -> everything ``HandResult`` holds.

This is the fast path of ``pipeline.HandPipeline`` (``refine_steps=0``), compiled by numba
through ``hand_kinematics.compiled``. The numpy code (``pipeline._StackedHand``,
``kinematics.stacked``, ``kinematics.frames``, ``kinematics.joint_centres``) stays the
readable reference; this module is the same maths written one frame and one chain at a
time, on scalars, and a test holds the two equal to 1e-9 (``test/test_kernel.py``). Units:
metres and radians.

One frame runs, in the order of ``HandPipeline._process``:

1. {BH}: the three-marker cluster frame, or the rigid palm fit (Horn's quaternion: the
   largest eigenvalue of the symmetric 4x4 by Newton's method on its characteristic
   polynomial, its eigenvector from the adjugate);
2. the markers in the right-hand-normalised {BH};
3. per digit, the surface D-H inverse and the CoRs by circle intersection (distal to
   proximal, in the surface flexion planes);
4. the skeletal inverse, and ``refinements`` CoR passes (``'proximal'`` or ``'distal'``),
   each followed by the skeletal inverse;
5. the validation path (q -> X-hat with the calibrated model only), the marker errors, the
   circle gaps, the NaN masking of invalid digits and the plausibility gate;
6. the CoRs and X-hat back in {W}.

The chains are the padded layout of ``kinematics.stacked`` (C chains of G groups, identity
pads in front), and every per-calibration number is precomputed once in a
``KernelConstants`` (``kernel_constants``). Rotations are held as their three rows (columns =
frame axes), and each elementary rotation turns a pair of coordinates of a stack of row
vectors (``StackedChains.inverse`` multiplies the same rotations as 3x3 matrices).

The constants are one tuple of about 40 arrays, and numba increments and decrements the
reference count of every one of them (atomic instructions) each time a function receives the
tuple. So only the frame loops (``_closed_form``, ``_finish``) receive it, once per chunk of
frames; the helpers they call take the arrays they need, and points as (array, index)
rather than as row views, which cost the same per view.

Across the Python boundary the constants travel packed (``PackedConstants``: every field
flattened into one float, one int and one bool array, with a layout table), because numba
types and unboxes each array of a tuple argument on every call: 41 arrays in a named tuple
cost about 7 us of a 25 us single-frame call. The entry points rebuild the named tuple of
views (``_unpack``) once per call.

Calibrations with tilted joint axes give the kernel their model markers (``hats`` of
``solve``), computed by the numpy model (``Refiner.model_markers``) between the kernel's two
halves (``solve_closed_form`` and ``finish``).
"""

import math
from typing import NamedTuple

from hand_kinematics.compiled import jit, prange
from hand_kinematics.kinematics.frames import (
    _H2N, _QQ2T, MIN_CLUSTER_EDGE, MIN_CLUSTER_SINE, PALM_LANDMARKS)
from hand_kinematics.model.names import landmark_index
import numpy as np

__all__ = ['KernelConstants', 'kernel_constants', 'PackedConstants', 'pack', 'solve',
           'solve_into', 'solve_closed_form', 'finish', 'ClosedForm', 'RESULT_NAMES']

#: The kernel's outputs, in the order ``solve`` and ``finish`` return them: ``HandResult``
#: fields (``fitted`` is always False here), then the unit check's flag.
RESULT_NAMES = ('q', 'Q', 'cors', 'cor2bh', 'markers_hat', 'errors', 'bh2w', 'bh_valid',
                'digit_valid', 'gap', 'skeletal_d', 'cor_gap', 'implausible', 'any_edge_large')

#: Newton steps at most for the largest eigenvalue (from the Frobenius bound it takes about
#: six to eight).
_NEWTON_STEPS = 60
_BH0, _BHX, _BHY = (landmark_index(n) for n in ('BH0', 'BHx', 'BHy'))


class KernelConstants(NamedTuple):
    """
    Every per-calibration constant of the kernel (from ``kernel_constants``).

    C chains (digits) of G padded joint groups; K CoR-carrying groups. Angles in rad,
    lengths in m. Rotations are (3, 3) with the frame axes as columns.
    """

    point_landmark: np.ndarray      # (C, G + 1) int: landmark of each padded surface point
    marker_less: np.ndarray         # (C,) bool: the base point is the calibrated origin
    surface_origin: np.ndarray      # (C, 3): that origin in {BH}
    R_surface: np.ndarray           # (C, 3, 3) surface base rotations
    R_skeletal: np.ndarray          # (C, 3, 3) skeletal base rotations
    o_skeletal: np.ndarray          # (C, 3) skeletal base origins
    found_first: np.ndarray         # (C,) bool: first CoR found (ring, little), not fixed
    base_point: np.ndarray          # (C,) int: padded index of the chain's base point
    twist_a: np.ndarray             # (C, G, 2): cos, -sin of each group's first twist
    twist_b: np.ndarray             # (C, G, 2): cos, -sin of each group's closing twist
    one: np.ndarray                 # (C, G): 1.0 for one-DoF groups
    surface_rules: np.ndarray       # (4, C, G): free_a, fixed_a, free_b, fixed_b
    surface_locked: np.ndarray      # (G,) bool
    skeletal_rules: np.ndarray      # (4, C, G)
    skeletal_locked: np.ndarray     # (G,) bool
    cor_groups: np.ndarray          # (K,) int, distal to proximal
    marker_sq: np.ndarray           # (C, G): ||h||^2 of each group's marker
    difference: np.ndarray          # (C, G): ||h||^2 - l_g^2 (distal steps)
    difference_up: np.ndarray       # (C, G): ||h||^2 - l_(g-1)^2 (proximal steps)
    bones: np.ndarray               # (C, G)
    d_poly: np.ndarray              # (degree, C, G), highest power first
    skeletal_off_b: np.ndarray      # (C, G) flexion theta offsets (skeletal)
    h_local: np.ndarray             # (C, G - 1, 3) marker offset vectors (NaN: none)
    seg_group: np.ndarray           # (C, G - 1) int: the joint frame each marker rides
    qQ_source: np.ndarray           # (52, 3) int: (a, b, Q_a or Q_b; chain; group) of q, Q
    qQ_offset: np.ndarray           # (52,)
    qQ_digit: np.ndarray            # (52,) int
    joint_d_source: np.ndarray      # (26, 2) int: (chain, group) of each joint's d
    joint_one_dof: np.ndarray       # (26,) bool
    cor_source: np.ndarray          # (15, 3) int: (chain, point, group) of each CoR
    cor_rotation: np.ndarray        # (15, 3, 3): refl . R_skeletal of the CoR's digit
    lm_dst: np.ndarray              # (L,) int: reconstructed landmarks
    lm_source: np.ndarray           # (L, 2) int: (chain, model marker) of each
    gap_source: np.ndarray          # (15, 2) int: (pass step, chain) of each CoR's gap
    needed: np.ndarray              # (C, M) int: landmarks each digit needs
    palm_index: np.ndarray          # (5,) int: ``PALM_LANDMARKS``
    palm_template: np.ndarray       # (5, 3) in {BH}
    h2n: np.ndarray                 # (9, 16): H -> Horn's matrix
    qq2t: np.ndarray                # (16, 16): q q^T -> rotation
    options: np.ndarray             # (6,) int: reflected, palm, refinements, proximal,
    #                                 gated, tilted
    limits: np.ndarray              # (6,): plausibility limit, MIN_CLUSTER_EDGE^2,
    #                                 1 - MIN_CLUSTER_SINE^2, MIN_CLUSTER_SINE,
    #                                 MIN_CLUSTER_EDGE, (unit-check edge)^2


def _ints(x):
    return np.ascontiguousarray(x, dtype=np.int64)


def _floats(x):
    return np.ascontiguousarray(x, dtype=np.float64)


def _bools(x):
    return np.ascontiguousarray(x, dtype=np.bool_)


def _rules(rules):
    return _floats(np.stack([rules.free_a, rules.fixed_a, rules.free_b, rules.fixed_b]))


def _twist(alpha):
    """Twists alpha (C, G) (rad) -> (C, G, 2): ``cos alpha, -sin alpha``."""
    return _floats(np.stack([np.cos(alpha), -np.sin(alpha)], axis=-1))


def kernel_constants(hand, calibration, refinements: int, cor_order: str,
                     plausibility_limit, max_cluster_edge: float) -> KernelConstants:
    """
    Return the kernel's constants for one calibration and pipeline configuration.

    Parameters
    ----------
    hand : pipeline._StackedHand
        The numpy reference's constants of the same calibration (the kernel uses the same
        padded layout and the same numbers).
    calibration : Calibration
        The identified model.
    refinements : int
        CoR passes after the surface pass.
    cor_order : {'proximal', 'distal'}
        Order of those passes.
    plausibility_limit : float or None
        The gate (m); None for none.
    max_cluster_edge : float
        A BH cluster edge (m) beyond which the caller checks the units
        (``pipeline.check_marker_units``).

    Returns
    -------
    KernelConstants

    """
    chains = hand.chains
    n_c, n_g = chains.n_chains, chains.n_groups
    n_k = len(hand.cor_groups)
    marker_less = np.zeros(n_c, dtype=bool)
    marker_less[hand.marker_less] = True
    surface_origin = np.zeros((n_c, 3))
    surface_origin[hand.marker_less] = hand.surface_origin
    marker_sq = np.zeros((n_c, n_g))
    difference = np.zeros((n_c, n_g))
    difference_up = np.zeros((n_c, n_g))
    for step in hand.cor_steps:
        marker_sq[step.rows, step.group] = step.radii.marker_sq
        difference[step.rows, step.group] = step.radii.difference
    for step in hand.proximal_steps:
        difference_up[step.rows, step.group] = step.radii.difference
    # The active pass's gap slots: the surface pass is distal to proximal.
    order = cor_order if refinements else 'distal'
    n_lm = len(hand.needed[0])
    if any(len(x) != n_lm for x in hand.needed):
        raise RuntimeError('every digit must need the same number of landmarks')
    options = [calibration.side != 'right', calibration.bh_fit == 'palm', int(refinements),
               cor_order == 'proximal', plausibility_limit is not None,
               bool(calibration.tilted)]
    limit = np.inf if plausibility_limit is None else float(plausibility_limit)
    template = calibration.palm_template
    template = np.zeros((5, 3)) if template is None else template
    return KernelConstants(
        point_landmark=_ints(hand.point_landmark), marker_less=_bools(marker_less),
        surface_origin=_floats(surface_origin), R_surface=_floats(hand.R_surface),
        R_skeletal=_floats(hand.R_skeletal), o_skeletal=_floats(hand.o_skeletal),
        found_first=_bools(~hand.skeletal_from_cor), base_point=_ints(hand.base_point),
        twist_a=_twist(chains.alpha_first), twist_b=_twist(chains.alpha_after),
        one=_floats(chains.one_dof), surface_rules=_rules(hand.surface_rules),
        surface_locked=_bools(hand.surface_rules.locked),
        skeletal_rules=_rules(hand.skeletal_rules),
        skeletal_locked=_bools(hand.skeletal_rules.locked),
        cor_groups=_ints(hand.cor_groups), marker_sq=_floats(marker_sq),
        difference=_floats(difference), difference_up=_floats(difference_up),
        bones=_floats(hand.bones), d_poly=_floats(hand.d_poly),
        skeletal_off_b=_floats(hand.skeletal_off_b), h_local=_floats(hand.h_local),
        seg_group=_ints(hand.seg_group),
        qQ_source=_ints(np.stack(np.unravel_index(hand.qQ_slot, (4, n_c, n_g)), axis=1)),
        qQ_offset=_floats(hand.qQ_offset), qQ_digit=_ints(hand.qQ_digit),
        joint_d_source=_ints(np.stack(np.unravel_index(hand.joint_d_slot, (n_c, n_g)), 1)),
        joint_one_dof=_bools(hand.joint_one_dof),
        cor_source=_ints(np.stack(np.unravel_index(hand.cor_point, (n_c, n_g + 1))
                                  + (np.unravel_index(hand.cor_group, (n_c, n_g))[1],), 1)),
        cor_rotation=_floats(hand.cor_rotation), lm_dst=_ints(hand.lm_dst),
        lm_source=_ints(np.stack(np.unravel_index(hand.lm_src, (n_c, n_g)), axis=1)),
        gap_source=_ints(np.stack(np.unravel_index(hand.gap_slot[order], (n_k, n_c)), 1)),
        needed=_ints(hand.needed),
        palm_index=_ints([landmark_index(n) for n in PALM_LANDMARKS]),
        palm_template=_floats(template), h2n=_floats(_H2N), qq2t=_floats(_QQ2T),
        options=_ints(options),
        limits=_floats([limit, MIN_CLUSTER_EDGE ** 2, 1.0 - MIN_CLUSTER_SINE ** 2,
                        MIN_CLUSTER_SINE, MIN_CLUSTER_EDGE, max_cluster_edge ** 2]))


class PackedConstants(NamedTuple):
    """
    A ``KernelConstants`` in four arrays (``pack``): what the compiled entry points receive.

    Field ``i`` of ``KernelConstants`` is ``buffer[o:o + size].reshape(shape)`` with
    ``o, size, shape = layout[i, 0], layout[i, 1], layout[i, 2:2 + ndim]``, where the buffer
    is ``floats``, ``ints`` or ``bools`` by the field's dtype.
    """

    floats: np.ndarray      # (F,) float64: the float fields, flattened one after another
    ints: np.ndarray        # (I,) int64
    bools: np.ndarray       # (B,) bool
    layout: np.ndarray      # (41, 2 + _MAX_NDIM) int: offset, size, shape (padded with 1)


#: Dimensions at most of a ``KernelConstants`` field.
_MAX_NDIM = 3
_BUFFERS = (np.dtype(np.float64), np.dtype(np.int64), np.dtype(np.bool_))


def pack(constants: KernelConstants) -> PackedConstants:
    """Return ``constants`` packed for the compiled entry points (see ``PackedConstants``)."""
    parts = ([], [], [])
    sizes = [0, 0, 0]
    layout = np.ones((len(constants), 2 + _MAX_NDIM), dtype=np.int64)
    for i, (name, array) in enumerate(zip(KernelConstants._fields, constants)):
        if array.dtype not in _BUFFERS or array.ndim > _MAX_NDIM:
            raise ValueError(f'pack: field {name} is {array.dtype} of {array.ndim} '
                             f'dimensions, not one of {_BUFFERS} of <= {_MAX_NDIM}')
        b = _BUFFERS.index(array.dtype)
        layout[i, :2] = sizes[b], array.size
        layout[i, 2:2 + array.ndim] = array.shape
        parts[b].append(array.ravel())
        sizes[b] += array.size
    floats, ints, bools = (np.ascontiguousarray(np.concatenate(p) if p else np.empty(0, d),
                                                dtype=d) for p, d in zip(parts, _BUFFERS))
    return PackedConstants(floats, ints, bools, layout)


@jit
def _view1(buffer, layout, i):
    return buffer[layout[i, 0]:layout[i, 0] + layout[i, 1]]


@jit
def _view2(buffer, layout, i):
    return _view1(buffer, layout, i).reshape((layout[i, 2], layout[i, 3]))


@jit
def _view3(buffer, layout, i):
    return _view1(buffer, layout, i).reshape((layout[i, 2], layout[i, 3], layout[i, 4]))


@jit
def _unpack(f, i, b, layout):
    """Return the ``KernelConstants`` of packed buffers (views; the inverse of ``pack``)."""
    return KernelConstants(
        point_landmark=_view2(i, layout, 0), marker_less=_view1(b, layout, 1),
        surface_origin=_view2(f, layout, 2), R_surface=_view3(f, layout, 3),
        R_skeletal=_view3(f, layout, 4), o_skeletal=_view2(f, layout, 5),
        found_first=_view1(b, layout, 6), base_point=_view1(i, layout, 7),
        twist_a=_view3(f, layout, 8), twist_b=_view3(f, layout, 9),
        one=_view2(f, layout, 10), surface_rules=_view3(f, layout, 11),
        surface_locked=_view1(b, layout, 12), skeletal_rules=_view3(f, layout, 13),
        skeletal_locked=_view1(b, layout, 14), cor_groups=_view1(i, layout, 15),
        marker_sq=_view2(f, layout, 16), difference=_view2(f, layout, 17),
        difference_up=_view2(f, layout, 18), bones=_view2(f, layout, 19),
        d_poly=_view3(f, layout, 20), skeletal_off_b=_view2(f, layout, 21),
        h_local=_view3(f, layout, 22), seg_group=_view2(i, layout, 23),
        qQ_source=_view2(i, layout, 24), qQ_offset=_view1(f, layout, 25),
        qQ_digit=_view1(i, layout, 26), joint_d_source=_view2(i, layout, 27),
        joint_one_dof=_view1(b, layout, 28), cor_source=_view2(i, layout, 29),
        cor_rotation=_view3(f, layout, 30), lm_dst=_view1(i, layout, 31),
        lm_source=_view2(i, layout, 32), gap_source=_view2(i, layout, 33),
        needed=_view2(i, layout, 34), palm_index=_view1(i, layout, 35),
        palm_template=_view2(f, layout, 36), h2n=_view2(f, layout, 37),
        qq2t=_view2(f, layout, 38), options=_view1(i, layout, 39),
        limits=_view1(f, layout, 40))


# ---------------------------------------------------------------------------- helpers


@jit
def _turn_of(x, y, free, fixed):
    """
    Return ``cos t, sin t`` of the negated raw angle ``t = -(atan2(y, x) free + fixed)``.

    ``free`` is 1 (a solved angle: the turn is ``(x, -y) / |(x, y)|``, no transcendental) or 0
    (a locked angle or a pad: the constant turn by ``-fixed``).
    """
    if free != 0.0:
        r = math.sqrt(x * x + y * y)
        if r == 0.0:
            return 1.0, 0.0                                 # atan2(0, 0) = 0
        return x / r, -y / r
    if fixed == 0.0:
        return 1.0, 0.0
    return math.cos(-fixed), math.sin(-fixed)


@jit
def _chains_inverse(local, twist_a, twist_b, rules, locked, one, angles, a_out, b_out, L_out,
                    d_out, flex_out, joint_out, rows):
    """
    Closed-form inverse of all chains (``StackedChains.inverse``, one frame).

    ``local`` (C, G + 1, 3): each chain's points in its base frame, the base point at the
    origin (point 0 is not read). Writes the raw angles a, b (C, G) (only if ``angles``), L,
    d (C, G) and the flexion and joint frames' rows (C, G, 3, 3). ``rows`` (C, G + 3, 3) is
    scratch: the next point, the bones and the rows of the current rotation, turned in
    place. The chains are independent: each group step runs over all of them, so that their
    (latency-bound) steps overlap.
    """
    n_c, n_g = L_out.shape
    n_rows = n_g + 3
    for c in range(n_c):
        for r in range(n_g):
            for j in range(3):
                rows[c, r, j] = local[c, r + 1, j] - (local[c, r, j] if r > 0 else 0.0)
        for i in range(3):
            for j in range(3):
                rows[c, n_g + i, j] = 1.0 if i == j else 0.0
    for g in range(n_g):
        for c in range(n_c):
            x, y = rows[c, g, 0], rows[c, g, 1]
            free, fixed = rules[0, c, g], rules[1, c, g]
            if angles:
                a_out[c, g] = math.atan2(y, x) * free + fixed if free != 0.0 else fixed
            ct, st = _turn_of(x, y, free, fixed)
            # Identity turns (one-DoF groups' a and W, pads) are skipped: exact for finite
            # rows.
            if ct != 1.0 or st != 0.0:
                for r in range(g, n_rows):
                    u, v = rows[c, r, 0], rows[c, r, 1]             # Rz(a)
                    rows[c, r, 0] = u * ct - v * st
                    rows[c, r, 1] = u * st + v * ct
            wc, ws = twist_a[c, g, 0], twist_a[c, g, 1]
            if wc != 1.0 or ws != 0.0:
                for r in range(g, n_rows):
                    u, v = rows[c, r, 1], rows[c, r, 2]             # W: flexion frame
                    rows[c, r, 1] = u * wc - v * ws
                    rows[c, r, 2] = u * ws + v * wc
            for i in range(3):
                for j in range(3):
                    flex_out[c, g, i, j] = rows[c, n_g + i, j]
            x, y = rows[c, g, 0], rows[c, g, 1]
            free, fixed = rules[2, c, g], rules[3, c, g]
            if angles:
                b_out[c, g] = math.atan2(y, x) * free + fixed if free != 0.0 else fixed
            ct, st = _turn_of(x, y, free, fixed)
            if ct != 1.0 or st != 0.0:
                for r in range(g, n_rows):
                    u, v = rows[c, r, 0], rows[c, r, 1]             # Rz(b): joint frame
                    rows[c, r, 0] = u * ct - v * st
                    rows[c, r, 1] = u * st + v * ct
            for i in range(3):
                for j in range(3):
                    joint_out[c, g, i, j] = rows[c, n_g + i, j]
            if g + 1 < n_g:
                if locked[g]:
                    # The part of the next point the bone does not reach starts the next bone.
                    rows[c, g + 1, 0] += rows[c, g, 0] - rows[c, g, 0]
                    rows[c, g + 1, 1] += rows[c, g, 1]
                    rows[c, g + 1, 2] += rows[c, g, 2] - rows[c, g, 2] * one[c, g]
                wc, ws = twist_b[c, g, 0], twist_b[c, g, 1]
                if wc != 1.0 or ws != 0.0:
                    for r in range(g + 1, n_rows):
                        u, v = rows[c, r, 1], rows[c, r, 2]         # closing twist
                        rows[c, r, 1] = u * wc - v * ws
                        rows[c, r, 2] = u * ws + v * wc
    for c in range(n_c):
        for g in range(n_g):
            L_out[c, g] = rows[c, g, 0]
            d_out[c, g] = rows[c, g, 2] * one[c, g]


@jit
def _cor_in_plane(chains, c, g, nxt, origins, px, py, marker_sq, difference):
    """
    Intersect the circles of ``joint_centres.cor_in_plane`` for one row (volar point).

    Writes the CoR into ``chains[c, g]`` and returns the gap (m): the point at
    ``sqrt(marker_sq)`` from ``origins[c, g]`` and at the bone length from ``chains[c, nxt]``,
    in the plane through ``origins[c, g]`` spanned by the unit rows ``px`` and ``py`` (+y
    volar). Points are passed as (array, index), not as row views: each view costs numba an
    atomic reference count increment and decrement.
    """
    o0, o1, o2 = origins[c, g, 0], origins[c, g, 1], origins[c, g, 2]
    d0, d1, d2 = chains[c, nxt, 0] - o0, chains[c, nxt, 1] - o1, chains[c, nxt, 2] - o2
    bx = px[0] * d0 + px[1] * d1 + px[2] * d2
    by = py[0] * d0 + py[1] * d1 + py[2] * d2
    dist = math.sqrt(bx * bx + by * by)
    inv = 1.0 / dist
    along = (difference * inv + dist) * 0.5
    across2 = marker_sq - along * along
    gap = math.sqrt(-across2) if -across2 > 0.0 else 0.0       # NaN -> 0, as fmax
    across = math.sqrt(across2) if across2 > 0.0 else 0.0      # NaN -> 0, as fmax
    across = math.copysign(across, bx)
    along *= inv
    across *= inv
    wx = bx * along - by * across
    wy = by * along + bx * across
    chains[c, g, 0] = wx * px[0] + wy * py[0] + o0
    chains[c, g, 1] = wx * px[1] + wy * py[1] + o1
    chains[c, g, 2] = wx * px[2] + wy * py[2] + o2
    return gap


@jit
def _minor(B, r, c):
    """Return the determinant of the 4x4 ``B`` without row ``r`` and column ``c``."""
    i0, i1, i2 = (1 if r == 0 else 0), (2 if r <= 1 else 1), (3 if r <= 2 else 2)
    j0, j1, j2 = (1 if c == 0 else 0), (2 if c <= 1 else 1), (3 if c <= 2 else 2)
    return (B[i0, j0] * (B[i1, j1] * B[i2, j2] - B[i1, j2] * B[i2, j1])
            - B[i0, j1] * (B[i1, j0] * B[i2, j2] - B[i1, j2] * B[i2, j0])
            + B[i0, j2] * (B[i1, j0] * B[i2, j1] - B[i1, j1] * B[i2, j0]))


@jit
def _top_eigenvector(A, q):
    """
    Write the unit eigenvector (4,) of the largest eigenvalue of the symmetric 4x4 ``A``.

    The eigenvalue: Newton's method on ``det(lambda I - A)`` from the Frobenius norm, an
    upper bound; above the largest root every derivative of a real-rooted polynomial is
    positive, so the steps fall monotonically onto it. The eigenvector: ``A - lambda I`` has
    rank 3 and its adjugate is ``c v v^T``, so the column of the adjugate at its largest
    diagonal entry is ``v`` up to scale (Horn's matrix of a valid palm, three points or more
    and not collinear, has a simple largest eigenvalue). ``A`` is overwritten. About 5x
    faster than the cyclic Jacobi rotations it replaced, and within 1.3e-15 of
    ``numpy.linalg.eigh`` on the benchmark's palms.
    """
    # det(l I - A) = l^4 - e1 l^3 + e2 l^2 - e3 l + e4 (sums of the principal minors).
    e1 = A[0, 0] + A[1, 1] + A[2, 2] + A[3, 3]
    e2 = 0.0
    for i in range(3):
        for j in range(i + 1, 4):
            e2 += A[i, i] * A[j, j] - A[i, j] * A[j, i]
    e3 = _minor(A, 0, 0) + _minor(A, 1, 1) + _minor(A, 2, 2) + _minor(A, 3, 3)
    e4 = 0.0
    for c in range(4):
        e4 += (A[0, c] * _minor(A, 0, c)) * (1.0 if c % 2 == 0 else -1.0)
    lam = 0.0
    for i in range(4):
        for j in range(4):
            lam += A[i, j] * A[i, j]
    lam = math.sqrt(lam)
    for _ in range(_NEWTON_STEPS):
        p = (((lam - e1) * lam + e2) * lam - e3) * lam + e4
        dp = ((4.0 * lam - 3.0 * e1) * lam + 2.0 * e2) * lam - e3
        step = p / dp
        if not step > 1e-16 * abs(lam):     # converged (rounding, or NaN)
            if step > 0.0:
                lam -= step
            break
        lam -= step
    for i in range(4):
        A[i, i] -= lam
    best, largest = 0, -1.0
    for i in range(4):
        d = abs(_minor(A, i, i))
        if d > largest:
            best, largest = i, d
    norm = 0.0
    for r in range(4):
        x = _minor(A, r, best) * (1.0 if (r + best) % 2 == 0 else -1.0)
        q[r] = x
        norm += x * x
    norm = math.sqrt(norm)
    for r in range(4):
        q[r] /= norm


@jit
def _bh_palm(m, idx, t, h2n, qq2t, limits, bh):
    """Rigid palm fit of one frame (``frames.bh_from_palm``) into ``bh`` (4, 4); validity."""
    o = m[idx[0]]
    rel = np.empty((5, 3))
    for r in range(5):
        for j in range(3):
            rel[r, j] = m[idx[r], j] - o[j]
    nx2 = rel[1, 0] ** 2 + rel[1, 1] ** 2 + rel[1, 2] ** 2
    ny2 = rel[2, 0] ** 2 + rel[2, 1] ** 2 + rel[2, 2] ** 2
    dot = rel[1, 0] * rel[2, 0] + rel[1, 1] * rel[2, 1] + rel[1, 2] * rel[2, 2]
    if not (min(nx2, ny2) > limits[1] and dot * dot < nx2 * ny2 * limits[2]):
        bh[:, :] = np.nan
        return False
    s_tp = np.zeros((3, 3))
    t_sum = np.zeros(3)
    p_sum = np.zeros(3)
    count = 0.0
    for r in range(5):
        if r > 0 and not (math.isfinite(rel[r, 0]) and math.isfinite(rel[r, 1])
                          and math.isfinite(rel[r, 2])):
            continue
        count += 1.0
        for a in range(3):
            t_sum[a] += t[r, a]
            p_sum[a] += rel[r, a]
            for b in range(3):
                s_tp[a, b] += t[r, a] * rel[r, b]
    N = np.zeros((4, 4))
    for a in range(3):
        for b in range(3):
            h = s_tp[a, b] * count - t_sum[a] * p_sum[b]
            for e in range(16):
                N[e // 4, e % 4] += h * h2n[3 * a + b, e]
    q = np.empty(4)
    _top_eigenvector(N, q)
    R = np.zeros((3, 3))
    for a in range(4):
        for b in range(4):
            qq = q[a] * q[b]
            for i in range(3):
                for j in range(3):
                    R[i, j] += qq * qq2t[4 * a + b, 4 * i + j]
    for i in range(3):
        for j in range(3):
            bh[i, j] = R[i, j]
        rt = R[i, 0] * t_sum[0] + R[i, 1] * t_sum[1] + R[i, 2] * t_sum[2]
        bh[i, 3] = (p_sum[i] - rt) / count + o[i]
        bh[3, i] = 0.0
    bh[3, 3] = 1.0
    return True


@jit
def _bh_cluster(m, limits, bh):
    """Build the BH cluster frame (``frames.frame_from_cluster``) into ``bh``; validity."""
    o, px, py = m[_BH0], m[_BHX], m[_BHY]
    ex = np.empty(3)
    ey = np.empty(3)
    for j in range(3):
        ex[j] = px[j] - o[j]
        ey[j] = py[j] - o[j]
    nx = math.sqrt(ex[0] ** 2 + ex[1] ** 2 + ex[2] ** 2)
    ny = math.sqrt(ey[0] ** 2 + ey[1] ** 2 + ey[2] ** 2)
    x = ex / nx
    z = np.empty(3)
    z[0] = x[1] * ey[2] - x[2] * ey[1]
    z[1] = x[2] * ey[0] - x[0] * ey[2]
    z[2] = x[0] * ey[1] - x[1] * ey[0]
    nz = math.sqrt(z[0] ** 2 + z[1] ** 2 + z[2] ** 2)
    edge = limits[4]
    if not (nx > edge and ny > edge and nz > limits[3] * ny):
        bh[:, :] = np.nan
        return False
    z /= nz
    for j in range(3):
        bh[j, 0] = x[j]
        bh[j, 2] = z[j]
        bh[j, 3] = o[j]
        bh[3, j] = 0.0
    bh[0, 1] = z[1] * x[2] - z[2] * x[1]
    bh[1, 1] = z[2] * x[0] - z[0] * x[2]
    bh[2, 1] = z[0] * x[1] - z[1] * x[0]
    bh[3, 3] = 1.0
    return True


@jit
def _planes(R, frames, c, g, px, py):
    """Rows x, y (3,) of frame ``frames[c, g]``'s columns 0, 1 in {BH}: ``R[c] @ F[:, i]``."""
    for i in range(3):
        r0, r1, r2 = R[c, i, 0], R[c, i, 1], R[c, i, 2]
        px[i] = r0 * frames[c, g, 0, 0] + r1 * frames[c, g, 1, 0] + r2 * frames[c, g, 2, 0]
        py[i] = r0 * frames[c, g, 0, 1] + r1 * frames[c, g, 1, 1] + r2 * frames[c, g, 2, 1]


@jit
def _skeletal(R_skeletal, o_skeletal, found_first, base_point, twist_a, twist_b,
              skeletal_rules, skeletal_locked, one, cors, angles, a, b, L, d, flex, joint, local,
              rows):
    """Skeletal inverse of all chains from their CoR chains (C, G + 1, 3) in {BH}."""
    n_c, n_p = cors.shape[0], cors.shape[1]
    for c in range(n_c):
        if found_first[c]:
            o0, o1, o2 = o_skeletal[c, 0], o_skeletal[c, 1], o_skeletal[c, 2]
        else:
            bp = base_point[c]
            o0, o1, o2 = cors[c, bp, 0], cors[c, bp, 1], cors[c, bp, 2]
        for p in range(n_p):
            v0, v1, v2 = cors[c, p, 0] - o0, cors[c, p, 1] - o1, cors[c, p, 2] - o2
            for j in range(3):
                local[c, p, j] = (v0 * R_skeletal[c, 0, j] + v1 * R_skeletal[c, 1, j]
                                  + v2 * R_skeletal[c, 2, j])
    _chains_inverse(local, twist_a, twist_b, skeletal_rules, skeletal_locked, one,
                    angles, a, b, L, d, flex, joint, rows)


# ------------------------------------------------------------------------- the frame loops


@jit
def _closed_form(markers, k, start, stop, offset, bh2w, bh_valid, digit_valid, X, skel_a,
                 skel_b, skel_d, joint_R, cors, surf_a, surf_b, gaps, edge_large):
    """
    Run steps 1-4 on frames ``start`` ... ``stop`` - 1: {BH}, X, validity, the passes.

    Writes, for frame ``i``, ``bh2w[i]``, ``bh_valid[i]``, ``digit_valid[i]`` (before the
    gate), ``edge_large[i]``, and at ``j0 = i - offset``: ``X[j0]`` (markers in normalised
    {BH}), the final skeletal a, b, d (C, G), joint frames' rows (C, G, 3, 3), CoR chains
    (C, G + 1, 3) in {BH}, surface a, b and the last pass's gaps (K, C).

    The frame loop is here, not in the caller: passing the constants ``k`` (a tuple of ~40
    arrays) to a function costs numba an atomic reference count increment and decrement per
    array. Once per frame and helper that was 220 increments per frame and 2.2 of the 9.6 us a
    frame took on one core (now 60 and 7.4 us). The helpers take the arrays they need.
    """
    bones = k.bones
    cor_groups = k.cor_groups
    options = k.options
    limits = k.limits
    needed = k.needed
    marker_less = k.marker_less
    surface_origin = k.surface_origin
    point_landmark = k.point_landmark
    R_surface = k.R_surface
    twist_a = k.twist_a
    twist_b = k.twist_b
    surface_rules = k.surface_rules
    surface_locked = k.surface_locked
    one = k.one
    marker_sq = k.marker_sq
    difference = k.difference
    R_skeletal = k.R_skeletal
    found_first = k.found_first
    o_skeletal = k.o_skeletal
    difference_up = k.difference_up
    palm_index = k.palm_index
    palm_template = k.palm_template
    h2n = k.h2n
    qq2t = k.qq2t
    base_point = k.base_point
    skeletal_rules = k.skeletal_rules
    skeletal_locked = k.skeletal_locked
    n_c, n_g = bones.shape
    n_k = cor_groups.shape[0]
    reflected, palm, refinements, proximal = options[0], options[1], options[2], options[3]
    pts = np.empty((n_c, n_g + 1, 3))
    local = np.empty((n_c, n_g + 1, 3))
    rows = np.empty((n_c, n_g + 3, 3))
    L = np.empty((n_c, n_g))
    flex = np.empty((n_c, n_g, 3, 3))
    px = np.empty(3)
    py = np.empty(3)
    for i in range(start, stop):
        j0 = i - offset
        m = markers[i]
        bh = bh2w[i]
        ex0 = m[_BHX, 0] - m[_BH0, 0]
        ex1 = m[_BHX, 1] - m[_BH0, 1]
        ex2 = m[_BHX, 2] - m[_BH0, 2]
        edge_large[i] = ex0 * ex0 + ex1 * ex1 + ex2 * ex2 > limits[5]
        valid = (_bh_palm(m, palm_index, palm_template, h2n, qq2t, limits, bh) if palm
                 else _bh_cluster(m, limits, bh))
        bh_valid[i] = valid
        # Markers in the normalised {BH}: (m - o) @ R, z flipped for a left hand.
        Xi = X[j0]
        for p in range(m.shape[0]):
            v0, v1, v2 = m[p, 0] - bh[0, 3], m[p, 1] - bh[1, 3], m[p, 2] - bh[2, 3]
            for j in range(3):
                Xi[p, j] = v0 * bh[0, j] + v1 * bh[1, j] + v2 * bh[2, j]
            if reflected:
                Xi[p, 2] = -Xi[p, 2]
        for c in range(n_c):
            ok = valid
            for r in range(needed.shape[1]):
                p = needed[c, r]
                if not (math.isfinite(m[p, 0]) and math.isfinite(m[p, 1])
                        and math.isfinite(m[p, 2])):
                    ok = False
            digit_valid[i, c] = ok
        # Surface pass.
        joint = joint_R[j0]
        gap = gaps[j0]
        chains = cors[j0]
        for c in range(n_c):
            for p in range(n_g + 1):
                if p == 0 and marker_less[c]:
                    for j in range(3):
                        pts[c, p, j] = surface_origin[c, j]
                else:
                    for j in range(3):
                        pts[c, p, j] = Xi[point_landmark[c, p], j]
            for p in range(n_g + 1):
                v0, v1, v2 = pts[c, p, 0] - pts[c, 0, 0], pts[c, p, 1] - pts[c, 0, 1], \
                    pts[c, p, 2] - pts[c, 0, 2]
                for j in range(3):
                    local[c, p, j] = (v0 * R_surface[c, 0, j] + v1 * R_surface[c, 1, j]
                                      + v2 * R_surface[c, 2, j])
        _chains_inverse(local, twist_a, twist_b, surface_rules, surface_locked, one,
                        True, surf_a[j0], surf_b[j0], L, skel_d[j0], flex, joint, rows)
        chains[:, :, :] = local
        # The CoR steps, distal to proximal; each step over all chains (independent: they
        # overlap).
        for s in range(n_k):
            g = cor_groups[s]
            for c in range(n_c):
                for j in range(3):
                    px[j] = flex[c, g, j, 0]
                    py[j] = flex[c, g, j, 1]
                gap[s, c] = _cor_in_plane(chains, c, g, g + 1, local, px, py, marker_sq[c, g],
                                          difference[c, g])
        for c in range(n_c):
            # Back to {BH}: R v + the base point (in place: each point is read before written).
            for p in range(n_g + 1):
                v0, v1, v2 = chains[c, p, 0], chains[c, p, 1], chains[c, p, 2]
                for j in range(3):
                    chains[c, p, j] = (R_surface[c, j, 0] * v0 + R_surface[c, j, 1] * v1
                                       + R_surface[c, j, 2] * v2 + pts[c, 0, j])
        # Skeletal passes.
        _skeletal(R_skeletal, o_skeletal, found_first, base_point, twist_a, twist_b,
                  skeletal_rules, skeletal_locked, one, chains, refinements == 0, skel_a[j0],
                  skel_b[j0], L, skel_d[j0], flex, joint, local, rows)
        for pass_ in range(refinements):
            if not proximal:
                chains[:, :, :] = pts
            for s in range(n_k):
                for c in range(n_c):
                    if proximal:
                        g = cor_groups[n_k - 1 - s]
                        gap[s, c] = 0.0
                        if s == 0 and not found_first[c]:
                            for j in range(3):
                                chains[c, g, j] = o_skeletal[c, j]
                            continue
                        _planes(R_skeletal, joint, c, g - 1, px, py)
                        gap[s, c] = _cor_in_plane(chains, c, g, g - 1, pts, px, py,
                                                  marker_sq[c, g], difference_up[c, g])
                    else:
                        g = cor_groups[s]
                        _planes(R_skeletal, flex, c, g, px, py)
                        gap[s, c] = _cor_in_plane(chains, c, g, g + 1, pts, px, py,
                                                  marker_sq[c, g], difference[c, g])
            _skeletal(R_skeletal, o_skeletal, found_first, base_point, twist_a, twist_b,
                      skeletal_rules, skeletal_locked, one, chains, pass_ + 1 == refinements,
                      skel_a[j0], skel_b[j0], L, skel_d[j0], flex, joint, local, rows)


@jit
def _trig(t):
    """Return ``cos t, sin t`` (exactly 1, 0 at 0: no call for the fixed angles)."""
    if t == 0.0:
        return 1.0, 0.0
    return math.cos(t), math.sin(t)


@jit
def _forward(R_skeletal, o_skeletal, skeletal_off_b, d_poly, one, twist_a, twist_b, bones,
             seg_group, h_local, a, b, hats, rows, frames, local):
    """
    Run the validation path of every chain: raw skeletal angles a, b (C, G) -> X-hat.

    Writes ``hats`` (C, G, 3): points 1 ... G of each chain in {BH}, each chain point plus its
    h vector (NaN where none), the tip itself. ``rows`` (3, 3), ``frames`` (G, 3, 3) and
    ``local`` (G, 3) are scratch.
    """
    n_c, n_g = a.shape
    for c in range(n_c):
        p0 = p1 = p2 = 0.0
        for i in range(3):
            for j in range(3):
                rows[i, j] = 1.0 if i == j else 0.0
        for g in range(n_g):
            x = b[c, g] - skeletal_off_b[c, g]
            d = 0.0
            for e in range(d_poly.shape[0]):
                d = d * x + d_poly[e, c, g]
            d *= one[c, g]
            ta = -a[c, g] + b[c, g] * 0.0               # a NaN b voids the whole frame
            ca, sa = _trig(ta)
            cb, sb = _trig(-b[c, g])
            wc, ws = twist_a[c, g, 0], twist_a[c, g, 1]
            for r in range(3):
                if ca != 1.0 or sa != 0.0:
                    u, v = rows[r, 0], rows[r, 1]               # Rz(a)
                    rows[r, 0] = u * ca - v * sa
                    rows[r, 1] = u * sa + v * ca
                if wc != 1.0 or ws != 0.0:
                    u, v = rows[r, 1], rows[r, 2]               # W
                    rows[r, 1] = u * wc - v * ws
                    rows[r, 2] = u * ws + v * wc
                if cb != 1.0 or sb != 0.0:
                    u, v = rows[r, 0], rows[r, 1]               # Rz(b)
                    rows[r, 0] = u * cb - v * sb
                    rows[r, 1] = u * sb + v * cb
            for r in range(3):
                for j in range(3):
                    frames[g, r, j] = rows[r, j]
            L = bones[c, g]
            p0 += rows[0, 0] * L + rows[0, 2] * d
            p1 += rows[1, 0] * L + rows[1, 2] * d
            p2 += rows[2, 0] * L + rows[2, 2] * d
            local[g, 0], local[g, 1], local[g, 2] = p0, p1, p2
            if g + 1 < n_g:
                wc, ws = twist_b[c, g, 0], twist_b[c, g, 1]
                for r in range(3 if wc != 1.0 or ws != 0.0 else 0):
                    u, v = rows[r, 1], rows[r, 2]               # closing twist
                    rows[r, 1] = u * wc - v * ws
                    rows[r, 2] = u * ws + v * wc
        for p in range(n_g - 1):
            f = seg_group[c, p]
            h0, h1, h2 = h_local[c, p, 0], h_local[c, p, 1], h_local[c, p, 2]
            for r in range(3):
                local[p, r] += frames[f, r, 0] * h0 + frames[f, r, 1] * h1 + frames[f, r, 2] * h2
        for p in range(n_g):
            v0, v1, v2 = local[p, 0], local[p, 1], local[p, 2]
            for j in range(3):
                hats[c, p, j] = (R_skeletal[c, j, 0] * v0 + R_skeletal[c, j, 1] * v1
                                 + R_skeletal[c, j, 2] * v2 + o_skeletal[c, j])


@jit
def _finish(k, start, stop, offset, hats_given, tilted_hat, bh2w, digit_valid, X, skel_a,
            skel_b, skel_d, joint_R, cors, surf_a, surf_b, gaps, q, Q, cors_w, cor2bh,
            markers_hat, errors, gap_out, skeletal_d, cor_gap, implausible):
    """
    Run steps 5-6 on frames ``start`` ... ``stop`` - 1: validation, outputs, gate, to {W}.

    Frame ``i``'s closed-form state is at ``j0 = i - offset`` (as ``_closed_form`` wrote it);
    ``tilted_hat`` (N, 25, 3) holds given model markers if ``hats_given``.
    """
    bones = k.bones
    cor_groups = k.cor_groups
    options = k.options
    joint_d_source = k.joint_d_source
    qQ_source = k.qQ_source
    qQ_offset = k.qQ_offset
    qQ_digit = k.qQ_digit
    joint_one_dof = k.joint_one_dof
    cor_source = k.cor_source
    cor_rotation = k.cor_rotation
    lm_dst = k.lm_dst
    lm_source = k.lm_source
    gap_source = k.gap_source
    needed = k.needed
    limits = k.limits
    n_c, n_g = bones.shape
    n_k = cor_groups.shape[0]
    reflected = options[0]
    n_joints = joint_d_source.shape[0]
    R_skeletal = k.R_skeletal
    o_skeletal = k.o_skeletal
    skeletal_off_b = k.skeletal_off_b
    d_poly = k.d_poly
    one = k.one
    twist_a = k.twist_a
    twist_b = k.twist_b
    seg_group = k.seg_group
    h_local = k.h_local
    n_cor = cor_source.shape[0]
    n_m = X.shape[1]
    cors_bh = np.empty((n_cor, 3))
    hat = np.empty((n_m, 3))
    rows = np.empty((3, 3))
    model = np.empty((n_c, n_g, 3))
    frames = np.empty((n_g, 3, 3))
    local = np.empty((n_g, 3))
    for i in range(start, stop):
        j0 = i - offset
        valid = digit_valid[i]
        # Joint-space outputs.
        for j in range(qQ_source.shape[0]):
            part, c, g = qQ_source[j, 0], qQ_source[j, 1], qQ_source[j, 2]
            if part == 0:
                v = skel_a[j0, c, g]
            elif part == 1:
                v = skel_b[j0, c, g]
            elif part == 2:
                v = surf_a[j0, c, g]
            else:
                v = surf_b[j0, c, g]
            v -= qQ_offset[j]
            if not valid[qQ_digit[j]]:
                v = np.nan
            if j < n_joints:
                q[i, j] = v
            else:
                Q[i, j - n_joints] = v
        for j in range(n_joints):
            c, g = joint_d_source[j, 0], joint_d_source[j, 1]
            v = skel_d[j0, c, g] if joint_one_dof[j] else 0.0
            skeletal_d[i, j] = v if valid[qQ_digit[j]] else 0.0
        # CoRs and their joint frames in the real {BH}.
        for s in range(n_cor):
            c, p, g = cor_source[s, 0], cor_source[s, 1], cor_source[s, 2]
            if not valid[c]:
                cor2bh[i, s, :, :] = np.nan
                cors_bh[s, :] = np.nan
                continue
            for r in range(3):
                for j in range(3):
                    cor2bh[i, s, r, j] = (cor_rotation[s, r, 0] * joint_R[j0, c, g, 0, j]
                                          + cor_rotation[s, r, 1] * joint_R[j0, c, g, 1, j]
                                          + cor_rotation[s, r, 2] * joint_R[j0, c, g, 2, j])
                cor2bh[i, s, r, 3] = cors[j0, c, p, r]
                cors_bh[s, r] = cors[j0, c, p, r]
                cor2bh[i, s, 3, r] = 0.0
            cor2bh[i, s, 3, 3] = 1.0
            if reflected:
                for r in range(3):
                    cor2bh[i, s, r, 2] = -cor2bh[i, s, r, 2]
                cor2bh[i, s, 2, 3] = -cor2bh[i, s, 2, 3]
        # Model markers in {BH}.
        hat[:, :] = np.nan
        if hats_given:
            for s in range(lm_dst.shape[0]):
                p = lm_dst[s]
                for j in range(3):
                    hat[p, j] = tilted_hat[i, p, j]
        else:
            _forward(R_skeletal, o_skeletal, skeletal_off_b, d_poly, one, twist_a, twist_b, bones,
                     seg_group, h_local, skel_a[j0], skel_b[j0], model, rows, frames, local)
            for s in range(lm_dst.shape[0]):
                c, g = lm_source[s, 0], lm_source[s, 1]
                for j in range(3):
                    hat[lm_dst[s], j] = model[c, g, j]
        for s in range(lm_dst.shape[0]):
            if not valid[lm_source[s, 0]]:
                hat[lm_dst[s], :] = np.nan
        # Gaps: the largest per digit and each CoR's.
        gap = gaps[j0]
        for c in range(n_c):
            worst = gap[0, c]
            for s in range(1, n_k):
                if gap[s, c] > worst or math.isnan(gap[s, c]):
                    worst = gap[s, c]
            gap_out[i, c] = worst if valid[c] else np.nan
        for s in range(n_cor):
            step, c = gap_source[s, 0], gap_source[s, 1]
            cor_gap[i, s] = gap[step, c] if valid[c] else np.nan
        # Errors, and the gate.
        Xi = X[j0]
        for p in range(X.shape[1]):
            e0, e1, e2 = hat[p, 0] - Xi[p, 0], hat[p, 1] - Xi[p, 1], hat[p, 2] - Xi[p, 2]
            errors[i, p] = math.sqrt(e0 * e0 + e1 * e1 + e2 * e2)
        gated = options[4]
        for c in range(n_c):
            bad = False
            if gated and valid[c]:
                worst = 0.0
                for r in range(needed.shape[1]):
                    e = errors[i, needed[c, r]]
                    if e > worst:
                        worst = e
                g = gap_out[i, c]
                if g > worst:
                    worst = g
                bad = worst > limits[0]
            implausible[i, c] = bad
        for c in range(n_c):
            if implausible[i, c]:
                valid[c] = False
                for j in range(n_joints):
                    if qQ_digit[j] == c:
                        q[i, j] = np.nan
                        skeletal_d[i, j] = 0.0
                for s in range(n_cor):
                    if cor_source[s, 0] == c:
                        cors_bh[s, :] = np.nan
                        cor2bh[i, s, :, :] = np.nan
                for r in range(needed.shape[1]):
                    hat[needed[c, r], :] = np.nan
        # Back to {W}: (p @ refl) @ R^T + t.
        bh = bh2w[i]
        for s in range(cors_bh.shape[0]):
            _to_world(cors_bh, s, bh, reflected, cors_w, i)
        for p in range(hat.shape[0]):
            _to_world(hat, p, bh, reflected, markers_hat, i)


@jit
def _to_world(points, p, bh, reflected, out, i):
    """``from_bh`` of point ``points[p]`` of the normalised {BH}, into ``out[i, p]``."""
    v0, v1, v2 = points[p, 0], points[p, 1], points[p, 2]
    if reflected:
        v2 = -v2
    for j in range(3):
        out[i, p, j] = bh[j, 0] * v0 + bh[j, 1] * v1 + bh[j, 2] * v2 + bh[j, 3]


# ---------------------------------------------------------------------------- batches


class ClosedForm(NamedTuple):
    """The closed form's per-frame state between the kernel's two halves (N frames)."""

    bh2w: np.ndarray            # (N, 4, 4)
    bh_valid: np.ndarray        # (N,) bool
    digit_valid: np.ndarray     # (N, C) bool, before the gate
    X: np.ndarray               # (N, 25, 3) markers in normalised {BH}
    skel_a: np.ndarray          # (N, C, G) raw skeletal angles
    skel_b: np.ndarray
    skel_d: np.ndarray          # (N, C, G) measured skeletal offsets
    joint_R: np.ndarray         # (N, C, G, 3, 3) joint frames' rows, skeletal base frame
    cors: np.ndarray            # (N, C, G + 1, 3) CoR chains in {BH}
    surf_a: np.ndarray          # (N, C, G) raw surface angles
    surf_b: np.ndarray
    gaps: np.ndarray            # (N, K, C) the last pass's gaps
    edge_large: np.ndarray      # (N,) bool: a BH edge over 0.5 m (the unit check)


@jit
def _closed_form_arrays(n, n_m, k):
    n_c, n_g = k.bones.shape
    n_k = k.cor_groups.shape[0]
    return (np.empty((n, 4, 4)), np.empty(n, dtype=np.bool_),
            np.empty((n, n_c), dtype=np.bool_), np.empty((n, n_m, 3)),
            np.empty((n, n_c, n_g)), np.empty((n, n_c, n_g)), np.empty((n, n_c, n_g)),
            np.empty((n, n_c, n_g, 3, 3)), np.empty((n, n_c, n_g + 1, 3)),
            np.empty((n, n_c, n_g)), np.empty((n, n_c, n_g)), np.empty((n, n_k, n_c)),
            np.empty(n, dtype=np.bool_))


@jit
def _result_arrays(n, n_m, k):
    n_c = k.bones.shape[0]
    n_j = k.joint_d_source.shape[0]
    n_cor = k.cor_source.shape[0]
    # q, Q, cors, cor2bh, markers_hat, errors, gap, skeletal_d, cor_gap, implausible.
    return (np.empty((n, n_j)), np.empty((n, n_j)), np.empty((n, n_cor, 3)),
            np.empty((n, n_cor, 4, 4)), np.empty((n, n_m, 3)), np.empty((n, n_m)),
            np.empty((n, n_c)), np.empty((n, n_j)), np.empty((n, n_cor)),
            np.empty((n, n_c), dtype=np.bool_))


@jit
def _frame_outputs(n, n_c):
    """Return bh2w (N, 4, 4), bh_valid (N,), digit_valid (N, C), edge_large (N,)."""
    return (np.empty((n, 4, 4)), np.empty(n, dtype=np.bool_), np.empty((n, n_c), dtype=np.bool_),
            np.empty(n, dtype=np.bool_))


#: Frames per chunk: of a parallel batch, and of the closed-form state between the two
#: halves (it stays in the cache).
_CHUNK = 32


@jit
def _solve_frames(markers, k, start, stop, f, r):
    """Run frames ``start`` ... ``stop`` - 1, ``_CHUNK`` at a time on one scratch state."""
    s = _closed_form_arrays(min(stop - start, _CHUNK), markers.shape[1], k)
    for c0 in range(start, stop, _CHUNK):
        c1 = min(stop, c0 + _CHUNK)
        _closed_form(markers, k, c0, c1, c0, f[0], f[1], f[2], s[3], s[4], s[5], s[6], s[7],
                     s[8], s[9], s[10], s[11], f[3])
        _finish(k, c0, c1, c0, False, markers, f[0], f[2], s[3], s[4], s[5], s[6], s[7], s[8],
                s[9], s[10], s[11], r[0], r[1], r[2], r[3], r[4], r[5], r[6], r[7], r[8], r[9])


@jit
def _solve_results(f, r):
    """Return ``RESULT_NAMES``' arrays of the frame outputs ``f`` and the results ``r``."""
    return (r[0], r[1], r[2], r[3], r[4], r[5], f[0], f[1], f[2], r[6], r[7], r[8], r[9],
            f[3].any())


@jit
def _solve_outputs(markers, k):
    """Return new frame outputs ``f`` and results ``r`` for the frames ``markers``."""
    n = markers.shape[0]
    return _frame_outputs(n, k.bones.shape[0]), _result_arrays(n, markers.shape[1], k)


@jit
def _solve_serial(markers, floats, ints, bools, layout):
    k = _unpack(floats, ints, bools, layout)
    f, r = _solve_outputs(markers, k)
    _solve_frames(markers, k, 0, markers.shape[0], f, r)
    return _solve_results(f, r)


@jit(parallel=True)
def _solve_parallel(markers, k, f, r):
    n = markers.shape[0]
    for chunk in prange((n + _CHUNK - 1) // _CHUNK):
        _solve_frames(markers, k, chunk * _CHUNK, min(n, (chunk + 1) * _CHUNK), f, r)


@jit
def _closed_form_frames(markers, k, start, stop, s):
    """Run steps 1-4 on frames ``start`` ... ``stop`` - 1 into the state ``s``."""
    _closed_form(markers, k, start, stop, 0, s[0], s[1], s[2], s[3], s[4], s[5], s[6], s[7],
                 s[8], s[9], s[10], s[11], s[12])


@jit
def _finish_frames(s, hats, k, start, stop, r):
    """Run steps 5-6 on frames ``start`` ... ``stop`` - 1 into the results ``r``."""
    _finish(k, start, stop, 0, True, hats, s[0], s[2], s[3], s[4], s[5], s[6], s[7], s[8],
            s[9], s[10], s[11], r[0], r[1], r[2], r[3], r[4], r[5], r[6], r[7], r[8], r[9])


@jit
def _closed_form_serial(markers, floats, ints, bools, layout):
    k = _unpack(floats, ints, bools, layout)
    s = _closed_form_arrays(markers.shape[0], markers.shape[1], k)
    _closed_form_frames(markers, k, 0, markers.shape[0], s)
    return s


@jit(parallel=True)
def _closed_form_parallel(markers, k, s):
    n = markers.shape[0]
    for chunk in prange((n + _CHUNK - 1) // _CHUNK):
        _closed_form_frames(markers, k, chunk * _CHUNK, min(n, (chunk + 1) * _CHUNK), s)


@jit
def _finish_results(s, r):
    """Return ``RESULT_NAMES``' arrays of the closed-form state ``s`` and the results ``r``."""
    return (r[0], r[1], r[2], r[3], r[4], r[5], s[0], s[1], s[2], r[6], r[7], r[8], r[9],
            s[12].any())


@jit
def _finish_serial(s, hats, floats, ints, bools, layout):
    k = _unpack(floats, ints, bools, layout)
    n = s[0].shape[0]
    r = _result_arrays(n, hats.shape[1], k)
    _finish_frames(s, hats, k, 0, n, r)
    return _finish_results(s, r)


@jit(parallel=True)
def _finish_parallel(s, hats, k, r):
    n = s[0].shape[0]
    for chunk in prange((n + _CHUNK - 1) // _CHUNK):
        _finish_frames(s, hats, k, chunk * _CHUNK, min(n, (chunk + 1) * _CHUNK), r)


# The parallel entry points, from packed constants. (A parfor cannot take the named tuple
# built inside it, so these unpack, allocate and then call the parallel loops.) The outputs
# are allocated here, by numba, in the OS's ordinary 4 KiB pages. numpy's allocator would
# ask for huge pages (``madvise``) for outputs this large; where Linux's transparent huge
# pages are ``defrag=madvise`` (a common default) a huge page fault may wait for memory
# compaction, and after other work (memory fragmented) a batch then took 2-4 times as long,
# erratically (``docs/layout.md``).


@jit
def _packed_solve_parallel(markers, floats, ints, bools, layout):
    k = _unpack(floats, ints, bools, layout)
    f, r = _solve_outputs(markers, k)
    _solve_parallel(markers, k, f, r)
    return _solve_results(f, r)


@jit
def _packed_closed_form_parallel(markers, floats, ints, bools, layout):
    k = _unpack(floats, ints, bools, layout)
    s = _closed_form_arrays(markers.shape[0], markers.shape[1], k)
    _closed_form_parallel(markers, k, s)
    return s


@jit
def _packed_finish_parallel(s, hats, floats, ints, bools, layout):
    k = _unpack(floats, ints, bools, layout)
    r = _result_arrays(s[0].shape[0], hats.shape[1], k)
    _finish_parallel(s, hats, k, r)
    return _finish_results(s, r)


@jit
def _solve_into_serial(markers, floats, ints, bools, layout, f, r):
    _solve_frames(markers, _unpack(floats, ints, bools, layout), 0, markers.shape[0], f, r)
    return f[3].any()


@jit
def _solve_into_parallel(markers, floats, ints, bools, layout, f, r):
    _solve_parallel(markers, _unpack(floats, ints, bools, layout), f, r)
    return f[3].any()


#: Below this many frames a batch runs on one thread (the thread pool's start costs more).
PARALLEL_FRAMES = 16


def solve(markers: np.ndarray, constants: PackedConstants) -> tuple:
    """
    Run the whole closed form on marker frames (calibrations without tilted axes).

    Parameters
    ----------
    markers : ndarray of float64, shape (N, 25, 3), C-contiguous
        Markers (m) in {W}, ``LANDMARKS`` order; NaN marks a missing marker.
    constants : PackedConstants
        ``pack(kernel_constants(...))``.

    Returns
    -------
    tuple of ndarray
        ``RESULT_NAMES``: the ``HandResult`` fields (N frames) and ``any_edge_large``, a
        bool: True where a BH cluster edge of some frame exceeds 0.5 m (the caller's unit
        check; a scalar, since reducing an array costs a cold single-frame call ~10 us).

    """
    if len(markers) < PARALLEL_FRAMES:
        return _solve_serial(markers, *constants)
    return _packed_solve_parallel(markers, *constants)


def solve_into(markers: np.ndarray, constants: PackedConstants, out) -> bool:
    """
    Run ``solve`` into given arrays instead of new ones.

    Parameters
    ----------
    markers : ndarray of float64, shape (N, 25, 3), C-contiguous
        As for ``solve``.
    constants : PackedConstants
        As for ``solve``.
    out : sequence of ndarray
        ``RESULT_NAMES`` but the last: C-contiguous, writeable arrays of the dtypes and
        shapes ``solve`` returns for N frames (the caller checks them; another layout would
        make numba compile a new specialisation).

    Returns
    -------
    bool
        ``any_edge_large`` (see ``solve``).

    """
    q, Q, cors, cor2bh, hat, errors, bh2w, bh_valid, digit_valid, gap, skel_d, cor_gap, \
        implausible = out
    f = (bh2w, bh_valid, digit_valid, np.empty(len(markers), dtype=np.bool_))
    r = (q, Q, cors, cor2bh, hat, errors, gap, skel_d, cor_gap, implausible)
    entry = _solve_into_serial if len(markers) < PARALLEL_FRAMES else _solve_into_parallel
    return bool(entry(markers, *constants, f, r))


def solve_closed_form(markers: np.ndarray, constants: PackedConstants) -> ClosedForm:
    """Run steps 1-4 (to the final skeletal angles) on (N, 25, 3) markers."""
    if len(markers) < PARALLEL_FRAMES:
        return ClosedForm(*_closed_form_serial(markers, *constants))
    return ClosedForm(*_packed_closed_form_parallel(markers, *constants))


def finish(state: ClosedForm, hats: np.ndarray, constants: PackedConstants) -> tuple:
    """
    Run steps 5-6 with given model markers ``hats`` (N, 25, 3) in normalised {BH}.

    The validation path of tilted axes (``Refiner.model_markers``); returns as ``solve``.
    """
    hats = np.ascontiguousarray(hats, dtype=np.float64)
    if len(hats) < PARALLEL_FRAMES:
        return _finish_serial(tuple(state), hats, *constants)
    return _packed_finish_parallel(tuple(state), hats, *constants)
