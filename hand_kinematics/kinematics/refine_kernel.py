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
The per-frame refinement as one compiled kernel (numba, through ``hand_kinematics.compiled``).

Units: metres and radians; coordinates are right-hand-normalised {BH}.

This is ``refinement.Refiner.refine`` with ``refinement.fit_frames`` frame by frame, written
as loops over scalars: the same model (``kinematics.digit_model.digit_forward`` with axis
tilts, the cluster template and the {BH} correction E of ``kinematics.hand_model``), the same
Jacobian (``axis x (X - pivot)`` per row, ``[-[v]x | I]`` for E), the same damped normal
equations solved by eliminating each digit's angles with its own block
(``hand_model.FrameNormal``), the same Levenberg-Marquardt rule (a step that does not lower
the cost is not taken and the damping grows tenfold, else it shrinks tenfold down to 1e-9;
a frame stops once a step changes its cost by at most ``tolerance`` of itself, or its damping
reaches 1e6, or after ``steps`` steps), and the same outputs in the corrected {BH}. The numpy
code stays the readable reference; a test holds the two equal to 1e-9.

Each frame is independent: one function (``_refine_frame``) does one frame, and the serial
and the parallel (``prange``) batch run it unchanged, so results do not depend on which ran.
The model's constants are packed once per calibration (:func:`kernel_constants`). The same
model evaluation also serves the tilted validation path (:func:`model_markers`,
``Refiner.model_markers``).

Timing (``benchmarks/bench_refine_kernel.py``): a refined frame in tens of microseconds
(numpy: about 5-9 ms); the first compile takes tens of seconds, after which numba's cache
(``cache=True``) loads in milliseconds.

Callers check ``compiled.kernel_available()`` first: without numba the functions here are
plain Python (correct, but far slower than the numpy reference).
"""

from typing import Dict, NamedTuple, Optional, Sequence, Tuple

from hand_kinematics.compiled import jit, prange
from hand_kinematics.kinematics.digit_model import tilt_matrices
from hand_kinematics.model.names import DIGITS, JOINTS, LANDMARKS
import numpy as np

__all__ = ['KernelConstants', 'kernel_constants', 'KernelResult', 'model_markers',
           'PARALLEL_MIN_FRAMES', 'refine_frames', 'warm_up']

#: Largest sizes over the digits: joint groups, D-H rows and chain points.
MAX_GROUPS = 4
MAX_ROWS = 6
MAX_POINTS = MAX_GROUPS + 1
#: Batches of at least this many frames run on every core (``prange``); smaller ones, the
#: live single frame among them, in the calling thread (no thread-pool launch).
PARALLEL_MIN_FRAMES = 32
#: The largest float (what ``numpy.nan_to_num`` makes of +inf).
_BIG = float(np.finfo(float).max)


class KernelConstants(NamedTuple):
    """
    One calibration's model as flat arrays for the kernel (5 digits, padded).

    Attributes
    ----------
    n_groups : ndarray of int, shape (5,)
        Joint groups (bones) of each digit.
    dofs : ndarray of int, shape (5, 4)
        DoF of each group.
    row_group : ndarray of int, shape (5, 6)
        Group of each D-H row.
    seg_group : ndarray of int, shape (5, 5)
        Group whose frame each chain point's marker rides (-1: the base frame).
    joint_start : ndarray of int, shape (5,)
        Column of each digit's first row in the 26 ``JOINTS``.
    n_free : ndarray of int, shape (5,)
        Free (not locked) rows of each digit.
    free_rows : ndarray of int, shape (5, 6)
        Those rows (first ``n_free``), in order: the unknowns after the 6 of E.
    landmark : ndarray of int, shape (5, 5)
        Landmark of each chain point's marker; -1 where the point carries none.
    cor_slot : ndarray of int, shape (5, 5)
        ``CORS`` slot of each chain point; -1 where none (ring/little CMC, the tips).
    tilted : ndarray of bool, shape (5,)
        Digits with tilted joint axes.
    twist : ndarray, shape (5, 6, 2)
        cos, sin of each row's twist alpha.
    base : ndarray, shape (5, 4, 4)
        Skeletal base frame of each digit in {BH} (m).
    lengths : ndarray, shape (5, 4)
        Bone lengths l (m).
    h : ndarray, shape (5, 5, 3)
        Marker offset of each point in its segment frame (m); the tips' row is 0.
    tilt_zero : ndarray, shape (5, 6, 3, 3)
        ``Rz(o) A`` of each tilted row: its frame at the reference angle o, tilted.
    tilt_back : ndarray, shape (5, 6, 3, 3)
        ``A^T`` of each tilted row.
    tilt_reference : ndarray, shape (5, 6)
        Reference angle o of each row (rad).
    d_poly : ndarray, shape (5, 4, P)
        Coefficients (highest power first, zero-padded) of ``d_k(q_k)`` per group (m).
    d_column : ndarray of int, shape (5, 4)
        ``JOINTS`` column of the q each group's d is evaluated at; -1: d = 0 (two-DoF groups).
    cluster : ndarray, shape (3, 3)
        BH0, BHx, BHy template (m).
    modelled : ndarray of bool, shape (25,)
        Landmarks the model reconstructs.
    reflection : ndarray, shape (3, 3)
        Normalised {BH} to real {BH} (the left hand's mirror).
    theta_offset : ndarray, shape (26,)
        Raw D-H angle at q = 0 of each joint (rad).

    """

    n_groups: np.ndarray
    dofs: np.ndarray
    row_group: np.ndarray
    seg_group: np.ndarray
    joint_start: np.ndarray
    n_free: np.ndarray
    free_rows: np.ndarray
    landmark: np.ndarray
    cor_slot: np.ndarray
    tilted: np.ndarray
    twist: np.ndarray
    base: np.ndarray
    lengths: np.ndarray
    h: np.ndarray
    tilt_zero: np.ndarray
    tilt_back: np.ndarray
    tilt_reference: np.ndarray
    d_poly: np.ndarray
    d_column: np.ndarray
    cluster: np.ndarray
    modelled: np.ndarray
    reflection: np.ndarray
    theta_offset: np.ndarray


def _rz(angle: float) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def kernel_constants(model, theta_offset: np.ndarray, reflection: np.ndarray,
                     cor_slots: Dict[str, Sequence[int]],
                     d_polys: Optional[Dict[str, Sequence[np.ndarray]]] = None
                     ) -> KernelConstants:
    """
    Pack a hand model's constants for the kernel (once per calibration).

    Parameters
    ----------
    model : kinematics.hand_model.HandModel
        The calibrated model; its geometries' offsets must be constant (one per group).
    theta_offset : ndarray, shape (26,)
        Raw D-H angle at q = 0 of each joint (rad).
    reflection : ndarray, shape (3, 3)
        Normalised {BH} to real {BH} (``frames.SIDE_REFLECTION[side]``).
    cor_slots : dict
        ``{digit: CORS slot of each of its joints' points (-1 none)}`` (``DigitIndex``).
    d_polys : dict, optional
        ``{digit: coefficient array per group}`` of ``d_k(q_k)`` (highest power first),
        evaluated per frame at the closed-form q; default the geometries' constant offsets.

    Returns
    -------
    KernelConstants

    """
    n = len(DIGITS)
    degree = 1
    if d_polys is not None:
        degree = max(len(c) for d in DIGITS for c in d_polys[d])
    out = {
        'n_groups': np.zeros(n, dtype=np.int64),
        'dofs': np.zeros((n, MAX_GROUPS), dtype=np.int64),
        'row_group': np.zeros((n, MAX_ROWS), dtype=np.int64),
        'seg_group': np.full((n, MAX_POINTS), -1, dtype=np.int64),
        'joint_start': np.zeros(n, dtype=np.int64),
        'n_free': np.zeros(n, dtype=np.int64),
        'free_rows': np.zeros((n, MAX_ROWS), dtype=np.int64),
        'landmark': np.full((n, MAX_POINTS), -1, dtype=np.int64),
        'cor_slot': np.full((n, MAX_POINTS), -1, dtype=np.int64),
        'tilted': np.zeros(n, dtype=np.bool_),
        'twist': np.zeros((n, MAX_ROWS, 2)),
        'base': np.zeros((n, 4, 4)),
        'lengths': np.zeros((n, MAX_GROUPS)),
        'h': np.zeros((n, MAX_POINTS, 3)),
        'tilt_zero': np.zeros((n, MAX_ROWS, 3, 3)),
        'tilt_back': np.zeros((n, MAX_ROWS, 3, 3)),
        'tilt_reference': np.zeros((n, MAX_ROWS)),
        'd_poly': np.zeros((n, MAX_GROUPS, degree)),
        'd_column': np.full((n, MAX_GROUPS), -1, dtype=np.int64),
    }
    for c, digit in enumerate(DIGITS):
        s = model.slots[digit]
        g = model.geometries[digit]
        if np.ndim(g.offsets) != 1:
            raise ValueError('kernel_constants: the model has per-frame offsets d; give '
                             'd_polys instead')
        layout = s.structure.layout
        dofs = np.asarray(layout.dofs)
        ng, nr = len(dofs), int(dofs.sum())
        out['n_groups'][c] = ng
        out['dofs'][c, :ng] = dofs
        out['row_group'][c, :nr] = s.structure.row_group
        out['seg_group'][c, :ng + 1] = s.structure.seg_group
        out['joint_start'][c] = s.joint_slice.start
        out['n_free'][c] = len(s.free_rows)
        out['free_rows'][c, :len(s.free_rows)] = s.free_rows
        out['landmark'][c, s.points] = s.landmarks
        out['cor_slot'][c, :len(cor_slots[digit])] = cor_slots[digit]
        out['twist'][c, :nr, 0] = np.cos(layout.alphas)
        out['twist'][c, :nr, 1] = np.sin(layout.alphas)
        out['base'][c] = g.base2bh
        out['lengths'][c, :ng] = g.lengths
        h = np.asarray(g.marker_offsets, dtype=float)
        out['h'][c, :ng] = np.nan_to_num(h)
        tilted = g.tilts is not None and bool(np.any(g.tilts))
        out['tilted'][c] = tilted
        if tilted:
            A = tilt_matrices(np.asarray(g.tilts, dtype=float))
            reference = np.asarray(g.tilt_reference, dtype=float)
            out['tilt_reference'][c, :nr] = reference
            for row in range(nr):
                out['tilt_zero'][c, row] = _rz(reference[row]) @ A[row]
                out['tilt_back'][c, row] = A[row].T
        row = 0
        for k, dof in enumerate(dofs):
            row += dof
            if dof != 1:
                continue
            out['d_column'][c, k] = s.joint_slice.start + row - 1
            if d_polys is None:
                out['d_poly'][c, k, -1] = float(np.asarray(g.offsets)[k])
            else:
                coeffs = np.asarray(d_polys[digit][k], dtype=float)
                out['d_poly'][c, k, degree - len(coeffs):] = coeffs
    modelled = np.ascontiguousarray(model.modelled, dtype=np.bool_)
    return KernelConstants(
        cluster=np.ascontiguousarray(model.cluster, dtype=float), modelled=modelled,
        reflection=np.ascontiguousarray(reflection, dtype=float),
        theta_offset=np.ascontiguousarray(theta_offset, dtype=float), **out)


# --- small dense helpers (3 x 3, and the LU solve of the damped blocks) ---------------------

@jit
def _right_rz(R, angle):
    """R <- R Rz(angle) in place: only columns 0 and 1 change."""
    c, s = np.cos(angle), np.sin(angle)
    for i in range(3):
        a, b = R[i, 0], R[i, 1]
        R[i, 0] = a * c + b * s
        R[i, 1] = b * c - a * s


@jit
def _right_rx(R, c, s):
    """R <- R Rx(alpha) in place (c, s its cosine and sine): only columns 1 and 2 change."""
    for i in range(3):
        a, b = R[i, 1], R[i, 2]
        R[i, 1] = a * c + b * s
        R[i, 2] = b * c - a * s


@jit
def _matmul3(A, B, out):
    """Write A B into out (3 x 3; out must not be A or B)."""
    for i in range(3):
        for j in range(3):
            out[i, j] = A[i, 0] * B[0, j] + A[i, 1] * B[1, j] + A[i, 2] * B[2, j]


@jit
def _lu_solve(A, B, n, m):
    """
    Solve A X = B in place (Gaussian elimination, partial pivoting): B (n x m) becomes X.

    Only the leading n x n of A and n x m of B are used; A is overwritten.
    """
    for k in range(n):
        p = k
        big = abs(A[k, k])
        for i in range(k + 1, n):
            if abs(A[i, k]) > big:
                big = abs(A[i, k])
                p = i
        if p != k:
            for j in range(n):
                A[k, j], A[p, j] = A[p, j], A[k, j]
            for j in range(m):
                B[k, j], B[p, j] = B[p, j], B[k, j]
        pivot = A[k, k]
        for i in range(k + 1, n):
            f = A[i, k] / pivot
            if f != 0.0:
                for j in range(k + 1, n):
                    A[i, j] -= f * A[k, j]
                for j in range(m):
                    B[i, j] -= f * B[k, j]
    for k in range(n - 1, -1, -1):
        for j in range(m):
            v = B[k, j]
            for i in range(k + 1, n):
                v -= A[k, i] * B[i, j]
            B[k, j] = v / A[k, k]


# --- the model ------------------------------------------------------------------------------

@jit
def _evaluate(theta, d_off, n_groups, dofs, seg_group, joint_start, landmark, tilted, twist,
              base, lengths, h, tilt_zero, tilt_back, tilt_reference, cluster,
              points, joint_R, axes, pivots, local, R, tmp):
    """
    Evaluate every digit (``digit_model.digit_forward``) and the cluster template.

    Writes the chain points (5, 5, 3), joint frames (5, 4, 3, 3), row axes and pivots
    (5, 6, 3) and the local (before E) model markers (25, 3) of the modelled landmarks.
    R and tmp (3, 3) are scratch.
    """
    for i in range(3):
        for j in range(3):
            local[i, j] = cluster[i, j]
    for c in range(n_groups.shape[0]):
        for i in range(3):
            for j in range(3):
                R[i, j] = base[c, i, j]
        p0, p1, p2 = base[c, 0, 3], base[c, 1, 3], base[c, 2, 3]
        points[c, 0, 0], points[c, 0, 1], points[c, 0, 2] = p0, p1, p2
        start = joint_start[c]
        row = 0
        for g in range(n_groups[c]):
            dof = dofs[c, g]
            for k in range(dof):
                pivots[c, row, 0], pivots[c, row, 1], pivots[c, row, 2] = p0, p1, p2
                if tilted[c]:
                    # Rz(o) A Rz(theta - o) A^T: about the tilted axis, from the reference.
                    _matmul3(R, tilt_zero[c, row], tmp)
                    for i in range(3):
                        axes[c, row, i] = tmp[i, 2]
                    _right_rz(tmp, theta[start + row] - tilt_reference[c, row])
                    _matmul3(tmp, tilt_back[c, row], R)
                else:
                    for i in range(3):
                        axes[c, row, i] = R[i, 2]
                    _right_rz(R, theta[start + row])
                if k + 1 < dof:
                    _right_rx(R, twist[c, row, 0], twist[c, row, 1])
                row += 1
            for i in range(3):
                for j in range(3):
                    joint_R[c, g, i, j] = R[i, j]
            length = lengths[c, g]
            if dof == 1:
                d = d_off[c, g]
                p0 = p0 + (length * R[0, 0] + d * R[0, 2])
                p1 = p1 + (length * R[1, 0] + d * R[1, 2])
                p2 = p2 + (length * R[2, 0] + d * R[2, 2])
            else:
                p0 = p0 + length * R[0, 0]
                p1 = p1 + length * R[1, 0]
                p2 = p2 + length * R[2, 0]
            points[c, g + 1, 0], points[c, g + 1, 1], points[c, g + 1, 2] = p0, p1, p2
            _right_rx(R, twist[c, row - 1, 0], twist[c, row - 1, 1])
        for k in range(n_groups[c] + 1):
            lm = landmark[c, k]
            if lm < 0:
                continue
            sg = seg_group[c, k]
            for i in range(3):
                if sg < 0:
                    off = base[c, i, 0] * h[c, k, 0] + base[c, i, 1] * h[c, k, 1] \
                        + base[c, i, 2] * h[c, k, 2]
                else:
                    off = joint_R[c, sg, i, 0] * h[c, k, 0] + joint_R[c, sg, i, 1] * h[c, k, 1] \
                        + joint_R[c, sg, i, 2] * h[c, k, 2]
                local[lm, i] = points[c, k, i] + off


@jit
def _cost(local, E_R, E_t, X, observed):
    """Return the sum of squared residuals ``E . local - X`` over the observed markers."""
    total = 0.0
    for lm in range(observed.shape[0]):
        if not observed[lm]:
            continue
        for i in range(3):
            r = (E_R[i, 0] * local[lm, 0] + E_R[i, 1] * local[lm, 1]
                 + E_R[i, 2] * local[lm, 2] + E_t[i]) - X[lm, i]
            total += r * r
    return total


@jit
def _accumulate_E(v0, v1, v2, r0, r1, r2, A_EE, g_E):
    """
    Add one marker's ``J_E^T J_E`` and ``J_E^T r`` to the {BH} correction's block.

    ``J_E = [-[v]x | I]`` (``hand_model.cross_columns``) with v = E_R X, so
    ``J_E^T J_E = [[|v|^2 I - v v^T, [v]x], [-[v]x, I]]`` (symmetric) and
    ``J_E^T r = [v x r, r]``.
    """
    vv = v0 * v0 + v1 * v1 + v2 * v2
    A_EE[0, 0] += vv - v0 * v0
    A_EE[1, 1] += vv - v1 * v1
    A_EE[2, 2] += vv - v2 * v2
    A_EE[0, 1] -= v0 * v1
    A_EE[1, 0] -= v0 * v1
    A_EE[0, 2] -= v0 * v2
    A_EE[2, 0] -= v0 * v2
    A_EE[1, 2] -= v1 * v2
    A_EE[2, 1] -= v1 * v2
    A_EE[0, 4] -= v2
    A_EE[0, 5] += v1
    A_EE[1, 3] += v2
    A_EE[1, 5] -= v0
    A_EE[2, 3] -= v1
    A_EE[2, 4] += v0
    A_EE[4, 0] -= v2
    A_EE[5, 0] += v1
    A_EE[3, 1] += v2
    A_EE[5, 1] -= v0
    A_EE[3, 2] -= v1
    A_EE[4, 2] += v0
    A_EE[3, 3] += 1.0
    A_EE[4, 4] += 1.0
    A_EE[5, 5] += 1.0
    g_E[0] += v1 * r2 - v2 * r1
    g_E[1] += v2 * r0 - v0 * r2
    g_E[2] += v0 * r1 - v1 * r0
    g_E[3] += r0
    g_E[4] += r1
    g_E[5] += r2


@jit
def _normal_equations(local, axes, pivots, E_R, E_t, X, observed, n_groups, row_group,
                      seg_group, landmark, n_free, free_rows, A_EE, g_E, A_Eq, D, g_q, Jq):
    """
    Build the undamped normal equations of one frame, by block (``hand_model.FrameNormal``).

    A_EE (6, 6) and g_E (6,) of the {BH} correction; per digit A_Eq (5, 6, 6), its angle
    block D (5, 6, 6) and g_q (5, 6), over its free rows (first ``n_free``). Jq (3, 6) is
    scratch.
    """
    A_EE[:, :] = 0.0
    g_E[:] = 0.0
    A_Eq[:, :, :] = 0.0
    D[:, :, :] = 0.0
    g_q[:, :] = 0.0
    for lm in range(3):                          # the cluster: E alone
        if not observed[lm]:
            continue
        v0 = E_R[0, 0] * local[lm, 0] + E_R[0, 1] * local[lm, 1] + E_R[0, 2] * local[lm, 2]
        v1 = E_R[1, 0] * local[lm, 0] + E_R[1, 1] * local[lm, 1] + E_R[1, 2] * local[lm, 2]
        v2 = E_R[2, 0] * local[lm, 0] + E_R[2, 1] * local[lm, 1] + E_R[2, 2] * local[lm, 2]
        _accumulate_E(v0, v1, v2, (v0 + E_t[0]) - X[lm, 0], (v1 + E_t[1]) - X[lm, 1],
                      (v2 + E_t[2]) - X[lm, 2], A_EE, g_E)
    for c in range(n_groups.shape[0]):
        m = n_free[c]
        for k in range(n_groups[c] + 1):
            lm = landmark[c, k]
            if lm < 0 or not observed[lm]:
                continue
            v0 = E_R[0, 0] * local[lm, 0] + E_R[0, 1] * local[lm, 1] + E_R[0, 2] * local[lm, 2]
            v1 = E_R[1, 0] * local[lm, 0] + E_R[1, 1] * local[lm, 1] + E_R[1, 2] * local[lm, 2]
            v2 = E_R[2, 0] * local[lm, 0] + E_R[2, 1] * local[lm, 1] + E_R[2, 2] * local[lm, 2]
            r0 = (v0 + E_t[0]) - X[lm, 0]
            r1 = (v1 + E_t[1]) - X[lm, 1]
            r2 = (v2 + E_t[2]) - X[lm, 2]
            _accumulate_E(v0, v1, v2, r0, r1, r2, A_EE, g_E)
            # d marker / d theta of each free row that moves it: E_R (axis x (X - pivot)).
            # Those rows are the first mk free rows (rows of the groups up to the marker's).
            mk = 0
            while mk < m and row_group[c, free_rows[c, mk]] <= seg_group[c, k]:
                row = free_rows[c, mk]
                l0 = local[lm, 0] - pivots[c, row, 0]
                l1 = local[lm, 1] - pivots[c, row, 1]
                l2 = local[lm, 2] - pivots[c, row, 2]
                x0 = axes[c, row, 1] * l2 - axes[c, row, 2] * l1
                x1 = axes[c, row, 2] * l0 - axes[c, row, 0] * l2
                x2 = axes[c, row, 0] * l1 - axes[c, row, 1] * l0
                for i in range(3):
                    Jq[i, mk] = E_R[i, 0] * x0 + E_R[i, 1] * x1 + E_R[i, 2] * x2
                mk += 1
            for a in range(mk):
                j0, j1, j2 = Jq[0, a], Jq[1, a], Jq[2, a]
                g_q[c, a] += j0 * r0 + j1 * r1 + j2 * r2
                for b in range(a + 1):
                    D[c, a, b] += j0 * Jq[0, b] + j1 * Jq[1, b] + j2 * Jq[2, b]
                # J_E^T Jq: [v x Jq, Jq].
                A_Eq[c, 0, a] += v1 * j2 - v2 * j1
                A_Eq[c, 1, a] += v2 * j0 - v0 * j2
                A_Eq[c, 2, a] += v0 * j1 - v1 * j0
                A_Eq[c, 3, a] += j0
                A_Eq[c, 4, a] += j1
                A_Eq[c, 5, a] += j2
        for a in range(m):                       # D is symmetric: its upper triangle
            for b in range(a + 1, m):
                D[c, a, b] = D[c, b, a]


@jit
def _damped_step(A_EE, g_E, A_Eq, D, g_q, n_free, lam, du, reduced, rhs, M, B):
    """
    Write the Marquardt-damped Gauss-Newton step du (6 + free rows) of one frame.

    Each block M gets ``lam * diag(M) + 1e-12`` on its diagonal; each digit's angles are
    eliminated with its block, then the reduced 6 x 6 system of E is solved. Scratch:
    reduced (6, 6), rhs (6, 1), M (6, 6), B (5, 6, 7) (per digit ``[W | Z] = D^-1 [A_qE |
    -g_q]``).
    """
    n_digits = n_free.shape[0]
    for a in range(6):
        for b in range(6):
            reduced[a, b] = A_EE[a, b]
        reduced[a, a] += lam * A_EE[a, a] + 1e-12
        rhs[a, 0] = -g_E[a]
    for c in range(n_digits):
        m = n_free[c]
        if m == 0:
            continue
        for a in range(m):
            for b in range(m):
                M[a, b] = D[c, a, b]
            M[a, a] += lam * D[c, a, a] + 1e-12
            for e in range(6):
                B[c, a, e] = A_Eq[c, e, a]
            B[c, a, 6] = -g_q[c, a]
        _lu_solve(M, B[c], m, 7)
        for e in range(6):
            for f in range(6):
                s = 0.0
                for a in range(m):
                    s += A_Eq[c, e, a] * B[c, a, f]
                reduced[e, f] -= s
            s = 0.0
            for a in range(m):
                s += A_Eq[c, e, a] * B[c, a, 6]
            rhs[e, 0] -= s
    _lu_solve(reduced, rhs, 6, 1)
    for e in range(6):
        du[e] = rhs[e, 0]
    column = 6
    for c in range(n_digits):
        for a in range(n_free[c]):
            s = B[c, a, 6]
            for e in range(6):
                s -= B[c, a, e] * rhs[e, 0]
            du[column + a] = s
        column += n_free[c]


@jit
def _apply_step(du, theta, E_R, E_t, joint_start, n_free, free_rows, theta_new, E_R_new,
                E_t_new, W):
    """
    Write (theta, E_R, E_t) after ``du``: ``exp([dw]x) E_R``, ``E_t + dt``, rows + dq.

    ``exp`` by Rodrigues' formula as ``digit_model.rotation_from_vector``; W (3, 3) scratch.
    """
    w0, w1, w2 = du[0], du[1], du[2]
    angle = np.sqrt(w0 * w0 + w1 * w1 + w2 * w2)
    if angle < 1e-6:
        sa, ca = 1.0, 0.5
    else:
        sa = np.sin(angle) / angle
        ca = (1.0 - np.cos(angle)) / (angle * angle)
    W[0, 0] = 1.0 - ca * (w1 * w1 + w2 * w2)
    W[1, 1] = 1.0 - ca * (w0 * w0 + w2 * w2)
    W[2, 2] = 1.0 - ca * (w0 * w0 + w1 * w1)
    W[0, 1] = -sa * w2 + ca * w0 * w1
    W[1, 0] = sa * w2 + ca * w0 * w1
    W[0, 2] = sa * w1 + ca * w0 * w2
    W[2, 0] = -sa * w1 + ca * w0 * w2
    W[1, 2] = -sa * w0 + ca * w1 * w2
    W[2, 1] = sa * w0 + ca * w1 * w2
    _matmul3(W, E_R, E_R_new)
    for i in range(3):
        E_t_new[i] = E_t[i] + du[3 + i]
    for j in range(theta.shape[0]):
        theta_new[j] = theta[j]
    column = 6
    for c in range(n_free.shape[0]):
        for a in range(n_free[c]):
            theta_new[joint_start[c] + free_rows[c, a]] += du[column + a]
        column += n_free[c]


# --- one frame --------------------------------------------------------------------------------

@jit
def _refine_frame(t, X, q, valid, steps, damping, tolerance,
                  n_groups, dofs, row_group, seg_group, joint_start, n_free, free_rows,
                  landmark, cor_slot, tilted, twist, base, lengths, h, tilt_zero, tilt_back,
                  tilt_reference, d_poly, d_column, cluster, modelled, reflection,
                  theta_offset, bh2w,
                  q_out, cors, cor_frames, hat, skel_d, bh2w_out, X_out, cost_out, steps_out):
    """Refine frame t (``Refiner.refine`` of one frame); writes row t of every output."""
    n_digits = n_groups.shape[0]
    n_joints = theta_offset.shape[0]
    n_lm = X.shape[1]
    nan = np.nan
    # The start: the closed form, its invalid angles at the reference posture.
    theta = np.empty((2, n_joints))
    for j in range(n_joints):
        v = q[t, j] + theta_offset[j]
        theta[0, j] = v if np.isfinite(v) else theta_offset[j]
    # d at the closed-form q (NaN as 0, as numpy.nan_to_num), held during the steps.
    d_off = np.zeros((n_digits, dofs.shape[1]))
    for c in range(n_digits):
        for g in range(n_groups[c]):
            col = d_column[c, g]
            if col < 0:
                continue
            x = q[t, col]
            if np.isnan(x):
                x = 0.0
            elif x > _BIG:
                x = _BIG
            elif x < -_BIG:
                x = -_BIG
            v = 0.0
            for k in range(d_poly.shape[2]):
                v = v * x + d_poly[c, g, k]
            d_off[c, g] = v
    # Observed: modelled, finite, and not of a digit left out (invalid or implausible).
    observed = np.empty(n_lm, dtype=np.bool_)
    for lm in range(n_lm):
        observed[lm] = modelled[lm] and np.isfinite(X[t, lm, 0]) \
            and np.isfinite(X[t, lm, 1]) and np.isfinite(X[t, lm, 2])
    for c in range(n_digits):
        if not valid[t, c]:
            for k in range(n_groups[c] + 1):
                if landmark[c, k] >= 0:
                    observed[landmark[c, k]] = False
    Xt = X[t]
    # Two states (current and trial), swapped when a step is taken.
    E_R = np.zeros((2, 3, 3))
    E_t = np.zeros((2, 3))
    for i in range(3):
        E_R[0, i, i] = 1.0
    points = np.empty((2, n_digits, dofs.shape[1] + 1, 3))
    joint_R = np.empty((2, n_digits, dofs.shape[1], 3, 3))
    axes = np.empty((2, n_digits, row_group.shape[1], 3))
    pivots = np.empty((2, n_digits, row_group.shape[1], 3))
    local = np.full((2, n_lm, 3), nan)
    R3 = np.empty((2, 3, 3))                     # 3 x 3 scratch
    cur = 0
    _evaluate(theta[cur], d_off, n_groups, dofs, seg_group, joint_start, landmark, tilted,
              twist, base, lengths, h, tilt_zero, tilt_back, tilt_reference, cluster,
              points[cur], joint_R[cur], axes[cur], pivots[cur], local[cur], R3[0], R3[1])
    cost = _cost(local[cur], E_R[cur], E_t[cur], Xt, observed)
    lam = damping
    size = 6
    for c in range(n_digits):
        size += n_free[c]
    du = np.empty(size)
    A_EE = np.empty((6, 6))
    g_E = np.empty(6)
    A_Eq = np.empty((n_digits, 6, row_group.shape[1]))
    D = np.empty((n_digits, row_group.shape[1], row_group.shape[1]))
    g_q = np.empty((n_digits, row_group.shape[1]))
    Jq = np.empty((3, row_group.shape[1]))
    reduced = np.empty((6, 6))
    rhs = np.empty((6, 1))
    M = np.empty((row_group.shape[1], row_group.shape[1]))
    B = np.empty((n_digits, row_group.shape[1], 7))
    fresh = False                                 # the normal equations are at ``cur``
    taken = 0
    for _ in range(steps):
        taken += 1
        if not fresh:
            _normal_equations(local[cur], axes[cur], pivots[cur], E_R[cur], E_t[cur], Xt,
                              observed, n_groups, row_group, seg_group, landmark, n_free,
                              free_rows, A_EE, g_E, A_Eq, D, g_q, Jq)
            fresh = True
        _damped_step(A_EE, g_E, A_Eq, D, g_q, n_free, lam, du, reduced, rhs, M, B)
        nxt = 1 - cur
        _apply_step(du, theta[cur], E_R[cur], E_t[cur], joint_start, n_free, free_rows,
                    theta[nxt], E_R[nxt], E_t[nxt], R3[0])
        _evaluate(theta[nxt], d_off, n_groups, dofs, seg_group, joint_start, landmark,
                  tilted, twist, base, lengths, h, tilt_zero, tilt_back, tilt_reference,
                  cluster, points[nxt], joint_R[nxt], axes[nxt], pivots[nxt], local[nxt],
                  R3[0], R3[1])
        new_cost = _cost(local[nxt], E_R[nxt], E_t[nxt], Xt, observed)
        # Converged when a step changes the cost by less than the tolerance either way.
        converged = abs(cost - new_cost) <= tolerance * cost + 1e-30
        if new_cost <= cost:
            cur = nxt
            cost = new_cost
            fresh = False
            lam = max(lam * 0.1, 1e-9)
        else:
            lam = lam * 10.0
        if converged or not lam < 1e6:
            break
    cost_out[t] = cost
    steps_out[t] = taken
    _outputs(t, X, valid, n_groups, dofs, joint_start, landmark, cor_slot, reflection,
             theta_offset, theta[cur], d_off, E_R[cur], E_t[cur], points[cur], joint_R[cur],
             local[cur], bh2w, q_out, cors, cor_frames, hat, skel_d, bh2w_out, X_out,
             R3[0], R3[1])


@jit
def _outputs(t, X, valid, n_groups, dofs, joint_start, landmark, cor_slot, reflection,
             theta_offset, theta, d_off, E_R, E_t, points, joint_R, local, bh2w,
             q_out, cors, cor_frames, hat, skel_d, bh2w_out, X_out, RF, FRF):
    """Write frame t's results, as ``Refiner.refine`` returns them (corrected {BH})."""
    nan = np.nan
    F = reflection
    for j in range(theta.shape[0]):
        q_out[t, j] = theta[j] - theta_offset[j]
        skel_d[t, j] = 0.0
    cors[t, :, :] = nan
    cor_frames[t, :, :, :] = nan
    hat[t, :, :] = nan
    for c in range(n_groups.shape[0]):
        good = valid[t, c]
        start = joint_start[c]
        row = 0
        for g in range(n_groups[c]):
            row += dofs[c, g]
            if not good:
                for r in range(dofs[c, g]):
                    q_out[t, start + row - 1 - r] = nan
            elif dofs[c, g] == 1:
                skel_d[t, start + row - 1] = d_off[c, g]
        if not good:
            continue
        for k in range(n_groups[c] + 1):
            lm = landmark[c, k]
            if lm >= 0:
                for i in range(3):
                    hat[t, lm, i] = local[lm, i]
            slot = cor_slot[c, k]
            if slot < 0:
                continue
            for i in range(3):
                cors[t, slot, i] = points[c, k, i]
            # F R F, and the point in real {BH} (p F, row vector).
            _matmul3(F, joint_R[c, k], RF)
            _matmul3(RF, F, FRF)
            for i in range(3):
                for j in range(3):
                    cor_frames[t, slot, i, j] = FRF[i, j]
                cor_frames[t, slot, i, 3] = points[c, k, 0] * F[0, i] \
                    + points[c, k, 1] * F[1, i] + points[c, k, 2] * F[2, i]
                cor_frames[t, slot, 3, i] = 0.0
            cor_frames[t, slot, 3, 3] = 1.0
    # The corrected {BH}: bh2w E, with E = [[F E_R F, F^T E_t], [0, 1]] in real {BH}.
    _matmul3(F, E_R, RF)
    _matmul3(RF, F, FRF)
    for i in range(4):
        b0, b1, b2, b3 = bh2w[t, i, 0], bh2w[t, i, 1], bh2w[t, i, 2], bh2w[t, i, 3]
        for j in range(3):
            bh2w_out[t, i, j] = b0 * FRF[0, j] + b1 * FRF[1, j] + b2 * FRF[2, j] + b3 * 0.0
        e0 = E_t[0] * F[0, 0] + E_t[1] * F[1, 0] + E_t[2] * F[2, 0]
        e1 = E_t[0] * F[0, 1] + E_t[1] * F[1, 1] + E_t[2] * F[2, 1]
        e2 = E_t[0] * F[0, 2] + E_t[1] * F[1, 2] + E_t[2] * F[2, 2]
        bh2w_out[t, i, 3] = b0 * e0 + b1 * e1 + b2 * e2 + b3 * 1.0
    # The measured markers in the corrected {BH}: E^-1 X = E_R^T (X - E_t).
    for lm in range(X.shape[1]):
        a0 = X[t, lm, 0] - E_t[0]
        a1 = X[t, lm, 1] - E_t[1]
        a2 = X[t, lm, 2] - E_t[2]
        for j in range(3):
            X_out[t, lm, j] = a0 * E_R[0, j] + a1 * E_R[1, j] + a2 * E_R[2, j]


# --- batches ----------------------------------------------------------------------------------

@jit
def _refine_serial(X, q, valid, steps, damping, tolerance, n_groups, dofs, row_group,
                   seg_group, joint_start, n_free, free_rows, landmark, cor_slot, tilted, twist,
                   base, lengths, h, tilt_zero, tilt_back, tilt_reference, d_poly, d_column,
                   cluster, modelled, reflection, theta_offset, bh2w,
                   q_out, cors, cor_frames, hat, skel_d, bh2w_out, X_out, cost_out, steps_out):
    for t in range(X.shape[0]):
        _refine_frame(t, X, q, valid, steps, damping, tolerance, n_groups, dofs, row_group,
                      seg_group, joint_start, n_free, free_rows, landmark, cor_slot, tilted,
                      twist, base, lengths, h, tilt_zero, tilt_back, tilt_reference, d_poly,
                      d_column, cluster, modelled, reflection, theta_offset, bh2w,
                      q_out, cors, cor_frames, hat, skel_d, bh2w_out, X_out, cost_out,
                      steps_out)


@jit(parallel=True)
def _refine_parallel(X, q, valid, steps, damping, tolerance, n_groups, dofs, row_group,
                     seg_group, joint_start, n_free, free_rows, landmark, cor_slot, tilted,
                     twist, base, lengths, h, tilt_zero, tilt_back, tilt_reference, d_poly,
                     d_column, cluster, modelled, reflection, theta_offset, bh2w,
                     q_out, cors, cor_frames, hat, skel_d, bh2w_out, X_out, cost_out,
                     steps_out):
    for t in prange(X.shape[0]):
        _refine_frame(t, X, q, valid, steps, damping, tolerance, n_groups, dofs, row_group,
                      seg_group, joint_start, n_free, free_rows, landmark, cor_slot, tilted,
                      twist, base, lengths, h, tilt_zero, tilt_back, tilt_reference, d_poly,
                      d_column, cluster, modelled, reflection, theta_offset, bh2w,
                      q_out, cors, cor_frames, hat, skel_d, bh2w_out, X_out, cost_out,
                      steps_out)


@jit
def _model_markers(theta, n_groups, dofs, seg_group, joint_start, landmark, tilted, twist,
                   base, lengths, h, tilt_zero, tilt_back, tilt_reference, d_poly, d_column,
                   cluster, out):
    """Write the local model markers (N, 25, 3) of raw angles theta (N, 26); d at q = 0."""
    n_digits = n_groups.shape[0]
    d_off = np.zeros((n_digits, dofs.shape[1]))
    for c in range(n_digits):
        for g in range(n_groups[c]):
            if d_column[c, g] >= 0:
                d_off[c, g] = d_poly[c, g, d_poly.shape[2] - 1]
    points = np.empty((n_digits, dofs.shape[1] + 1, 3))
    joint_R = np.empty((n_digits, dofs.shape[1], 3, 3))
    axes = np.empty((n_digits, twist.shape[1], 3))
    pivots = np.empty((n_digits, twist.shape[1], 3))
    R = np.empty((3, 3))
    tmp = np.empty((3, 3))
    out[:, :, :] = np.nan
    for t in range(theta.shape[0]):
        _evaluate(theta[t], d_off, n_groups, dofs, seg_group, joint_start, landmark, tilted,
                  twist, base, lengths, h, tilt_zero, tilt_back, tilt_reference, cluster,
                  points, joint_R, axes, pivots, out[t], R, tmp)


def model_markers(constants: KernelConstants, theta: np.ndarray) -> np.ndarray:
    """
    Return the model markers X-hat of raw angles (``Refiner.model_markers``) by the kernel.

    Parameters
    ----------
    constants : KernelConstants
        The calibration's packed model; a polynomial ``d_k(q_k)`` is taken at q = 0 (its
        constant term), as ``refinement.geometries_from_calibration`` without q does.
    theta : ndarray, shape (N, 26)
        Raw D-H angles (rad); a NaN angle makes its digit's distal markers NaN.

    Returns
    -------
    ndarray, shape (N, 25, 3)
        In normalised {BH} (m): the cluster template and every digit's model markers; NaN
        where a landmark is not modelled (BTx, BTy).

    """
    theta = np.ascontiguousarray(theta, dtype=np.float64)
    if theta.ndim != 2 or theta.shape[1] != len(JOINTS):
        raise ValueError(f'model_markers: theta must be (N, {len(JOINTS)}), got {theta.shape}')
    k = constants
    out = np.empty((len(theta), len(LANDMARKS), 3))
    _model_markers(theta, k.n_groups, k.dofs, k.seg_group, k.joint_start, k.landmark,
                   k.tilted, k.twist, k.base, k.lengths, k.h, k.tilt_zero, k.tilt_back,
                   k.tilt_reference, k.d_poly, k.d_column, k.cluster, out)
    return out


class KernelResult(NamedTuple):
    """
    Refined frames from the kernel (N frames), as ``Refiner.refine`` returns them.

    Attributes
    ----------
    q : ndarray, shape (N, 26)
        Joint angles (rad); NaN for digits left out.
    cors : ndarray, shape (N, 15, 3)
        CoRs in normalised corrected {BH} (m).
    cor2bh : ndarray, shape (N, 15, 4, 4)
        Their joint frames in the real corrected {BH}.
    markers_hat : ndarray, shape (N, 25, 3)
        Model markers X-hat in normalised corrected {BH} (m).
    skeletal_d : ndarray, shape (N, 26)
        d of each one-DoF joint (m), 0 elsewhere.
    bh2w : ndarray, shape (N, 4, 4)
        The corrected {BH} in {W}.
    X : ndarray, shape (N, 25, 3)
        The measured markers in normalised corrected {BH} (m).
    cost : ndarray, shape (N,)
        Final sum of squared marker residuals (m^2).
    steps : ndarray of int, shape (N,)
        Steps tried per frame.

    """

    q: np.ndarray
    cors: np.ndarray
    cor2bh: np.ndarray
    markers_hat: np.ndarray
    skeletal_d: np.ndarray
    bh2w: np.ndarray
    X: np.ndarray
    cost: np.ndarray
    steps: np.ndarray


def refine_frames(constants: KernelConstants, X: np.ndarray, q: np.ndarray,
                  digit_valid: np.ndarray, bh2w: np.ndarray, steps: int,
                  damping: float = 1e-3, tolerance: float = 1e-6,
                  parallel: Optional[bool] = None) -> KernelResult:
    """
    Refine closed-form frames with the compiled kernel (``Refiner.refine``'s contract).

    Parameters
    ----------
    constants : KernelConstants
        The calibration's packed model (:func:`kernel_constants`).
    X : ndarray, shape (N, 25, 3)
        Markers in the closed form's normalised {BH} (m); NaN where missing.
    q : ndarray, shape (N, 26)
        Closed-form joint angles (rad); NaN for invalid digits.
    digit_valid : ndarray of bool, shape (N, 5)
        Digits to fit (the others are left out and come back NaN).
    bh2w : ndarray, shape (N, 4, 4)
        The closed form's {BH} in {W}.
    steps : int
        Most Gauss-Newton steps per frame.
    damping : float
        Initial Levenberg-Marquardt damping (relative to the normal matrix diagonal).
    tolerance : float
        Relative cost change below which a frame has converged.
    parallel : bool, optional
        Run the frames on every core; default for batches of ``PARALLEL_MIN_FRAMES`` or more
        where numba's threading layer is thread-safe (TBB or OpenMP; after ``warm_up``).

    Returns
    -------
    KernelResult

    """
    X = np.ascontiguousarray(X, dtype=np.float64)
    q = np.ascontiguousarray(q, dtype=np.float64)
    valid = np.ascontiguousarray(digit_valid, dtype=np.bool_)
    bh2w = np.ascontiguousarray(bh2w, dtype=np.float64)
    n = X.shape[0]
    if X.shape != (n, len(LANDMARKS), 3) or q.shape != (n, len(JOINTS)) \
            or valid.shape != (n, len(DIGITS)) or bh2w.shape != (n, 4, 4):
        raise ValueError(f'refine_frames: shapes X {X.shape}, q {q.shape}, digit_valid '
                         f'{valid.shape}, bh2w {bh2w.shape} do not match (N, 25, 3), (N, 26), '
                         '(N, 5), (N, 4, 4)')
    out = KernelResult(
        np.empty((n, len(JOINTS))), np.empty((n, 15, 3)), np.empty((n, 15, 4, 4)),
        np.empty((n, len(LANDMARKS), 3)), np.empty((n, len(JOINTS))), np.empty((n, 4, 4)),
        np.empty((n, len(LANDMARKS), 3)), np.empty(n), np.empty(n, dtype=np.int64))
    if parallel is None:
        parallel = n >= PARALLEL_MIN_FRAMES and _threads_safe()
    run = _refine_parallel if parallel else _refine_serial
    run(X, q, valid, int(steps), float(damping), float(tolerance), *constants, bh2w, *out)
    return out


def _threads_safe() -> bool:
    """
    Return True if numba's threading layer may be launched from several threads at once.

    The ``workqueue`` layer (used where neither TBB nor OpenMP is available) is not: the
    pipeline may be called from several threads (the ROS node), so batches then run serially
    unless ``parallel=True`` is asked for. Unknown before the first parallel launch (False).
    """
    try:
        import numba
        return numba.threading_layer() != 'workqueue'
    except Exception:  # noqa: BLE001 - no parallel launch yet, or numba missing
        return False


def warm_up(constants: KernelConstants) -> Tuple[float, ...]:
    """
    Compile (or load from numba's cache) every entry point with one dummy frame each.

    Returns
    -------
    tuple of float
        The dummy frames' costs (for nothing but keeping the calls honest).

    """
    X = np.zeros((1, len(LANDMARKS), 3))
    q = np.zeros((1, len(JOINTS)))
    valid = np.ones((1, len(DIGITS)), dtype=np.bool_)
    bh2w = np.eye(4)[None]
    model_markers(constants, q)
    return tuple(float(refine_frames(constants, X, q, valid, bh2w, 1, parallel=p).cost[0])
                 for p in (False, True))
