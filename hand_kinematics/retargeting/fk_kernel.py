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
The task-space retargeting's per-frame arithmetic as compiled kernels (numba).

Two kernels: the robot FK with point Jacobians, and the whole frame's solve.

Units: metres and radians (m for a prismatic joint).

:func:`points_and_jacobians` is ``robot_model.PointSet.evaluate_reference`` (the readable
numpy reference: batched Rodrigues rotations per tree level, then ``a x (p - o)`` Jacobian
columns) written as loops over scalars, for the few links of a hand: each link's root
transform is its parent's times the joint origin times the joint motion
(``R_j = cos t I + (1 - cos t) a a^T + sin t [a]x`` for a revolute joint, ``t a`` for a
prismatic one), links in breadth-first order so that a parent is always done before its
children. A mimic joint's value is ``multiplier * q[master] + offset`` and its Jacobian
column adds to its master's, as in the reference.

:func:`solve_frame` is ``task_space.TaskSpaceRetargeter.solve_reference`` (the damped
Gauss-Newton loop with box limits, active set and trust region) on that FK, the same steps
in the same order; only the per-frame set-up (targets, pinch blend, rows and weights) stays
in Python.

Tests (``test/test_retargeting.py``) hold the FK and Jacobians equal to the reference to
1e-9 on every shipped robot, and the solved commands equal to 1e-6 rad: the FKs differ by
round-off (1e-16 m), which the damped normal equations raise to about 1e-7 rad, and a stop
decided on a cost tie at round-off may take one iteration more or less.

Loaded through ``hand_kinematics.compiled`` (nopython, ``cache=True``; the numpy reference
where numba is unavailable or ``HAND_KINEMATICS_KERNEL=numpy``): callers check
``compiled.kernel_available()`` first (``PointSet.kernel``), as without numba the functions
here are plain Python.
"""

from hand_kinematics.compiled import jit
import numpy as np

__all__ = ['points_and_jacobians', 'solve_frame']

#: ``kind`` codes of a link's parent joint.
FIXED, REVOLUTE, PRISMATIC = 0, 1, 2


@jit
def points_and_jacobians(q, kind, col, mult, off, parent, R_o, t_o, axis, idx, pair_target,
                         pair_link, base, Rb0, pb0):
    """
    Positions and Jacobians of some links' origins, in a base frame.

    Parameters
    ----------
    q : ndarray, shape (n,)
        Independent joint values (rad / m).
    kind : ndarray of int64, shape (L,)
        Each link's parent joint: ``FIXED``, ``REVOLUTE`` or ``PRISMATIC`` (root: ``FIXED``).
    col : ndarray of int64, shape (L,)
        The independent joint that drives the link's parent joint (its master for a mimic
        joint), -1 for a fixed joint.
    mult, off : ndarray, shape (L,)
        Joint value ``mult * q[col] + off`` (1, 0 unless mimic).
    parent : ndarray of int64, shape (L,)
        Parent link (internal breadth-first order, a parent before its children).
    R_o : ndarray, shape (L, 3, 3)
        Joint origin rotations, parent link frame.
    t_o : ndarray, shape (L, 3)
        Joint origins (m), parent link frame.
    axis : ndarray, shape (L, 3)
        Unit joint axes, joint frame.
    idx : ndarray of int64, shape (m,)
        The links whose origins are wanted.
    pair_target, pair_link : ndarray of int64, shape (P,)
        (target row in ``idx``, link whose parent joint moves it) pairs, movable joints below
        the base only.
    base : int
        Link whose frame the results are in when it moves with ``q``, else -1.
    Rb0 : ndarray, shape (3, 3)
        The base frame's rotation when ``base`` is -1.
    pb0 : ndarray, shape (3,)
        The base frame's origin when ``base`` is -1 (m).

    Returns
    -------
    pos : ndarray, shape (m, 3)
        Link origins (m), base frame.
    jac : ndarray, shape (m, 3, n)
        d pos / d q, base frame.

    """
    nl = parent.shape[0]
    n = q.shape[0]
    R = np.empty((nl, 3, 3))
    p = np.empty((nl, 3))
    for r in range(3):
        p[0, r] = 0.0
        for c in range(3):
            R[0, r, c] = 1.0 if r == c else 0.0
    Rl = np.empty((3, 3))      # parent link -> link rotation
    tl = np.empty(3)
    for i in range(1, nl):
        k = kind[i]
        theta = 0.0
        if k != FIXED:
            theta = mult[i] * q[col[i]] + off[i]
        if k == REVOLUTE:
            ct, st = np.cos(theta), np.sin(theta)
            ax, ay, az = axis[i, 0], axis[i, 1], axis[i, 2]
            vt = 1.0 - ct
            Rj00, Rj01, Rj02 = ct + vt * ax * ax, vt * ax * ay - st * az, vt * ax * az + st * ay
            Rj10, Rj11, Rj12 = vt * ax * ay + st * az, ct + vt * ay * ay, vt * ay * az - st * ax
            Rj20, Rj21, Rj22 = vt * ax * az - st * ay, vt * ay * az + st * ax, ct + vt * az * az
            for r in range(3):
                o0, o1, o2 = R_o[i, r, 0], R_o[i, r, 1], R_o[i, r, 2]
                Rl[r, 0] = o0 * Rj00 + o1 * Rj10 + o2 * Rj20
                Rl[r, 1] = o0 * Rj01 + o1 * Rj11 + o2 * Rj21
                Rl[r, 2] = o0 * Rj02 + o1 * Rj12 + o2 * Rj22
                tl[r] = t_o[i, r]
        else:
            for r in range(3):
                tl[r] = t_o[i, r]
                for c in range(3):
                    Rl[r, c] = R_o[i, r, c]
            if k == PRISMATIC:
                for r in range(3):
                    tl[r] += theta * (R_o[i, r, 0] * axis[i, 0] + R_o[i, r, 1] * axis[i, 1]
                                      + R_o[i, r, 2] * axis[i, 2])
        j = parent[i]
        for r in range(3):
            p[i, r] = (p[j, r] + R[j, r, 0] * tl[0] + R[j, r, 1] * tl[1]
                       + R[j, r, 2] * tl[2])
            for c in range(3):
                R[i, r, c] = R[j, r, 0] * Rl[0, c] + R[j, r, 1] * Rl[1, c] + R[j, r, 2] * Rl[2, c]
    Rb = Rb0
    pb = pb0
    if base >= 0:
        Rb = R[base]
        pb = p[base]
    m = idx.shape[0]
    pos = np.empty((m, 3))
    for t in range(m):
        d0 = p[idx[t], 0] - pb[0]
        d1 = p[idx[t], 1] - pb[1]
        d2 = p[idx[t], 2] - pb[2]
        for c in range(3):         # (p - pb) @ Rb: into the base frame
            pos[t, c] = d0 * Rb[0, c] + d1 * Rb[1, c] + d2 * Rb[2, c]
    jac = np.zeros((m, 3, n))
    w = np.empty(3)
    for e in range(pair_target.shape[0]):
        t, k = pair_target[e], pair_link[e]
        a0 = R[k, 0, 0] * axis[k, 0] + R[k, 0, 1] * axis[k, 1] + R[k, 0, 2] * axis[k, 2]
        a1 = R[k, 1, 0] * axis[k, 0] + R[k, 1, 1] * axis[k, 1] + R[k, 1, 2] * axis[k, 2]
        a2 = R[k, 2, 0] * axis[k, 0] + R[k, 2, 1] * axis[k, 1] + R[k, 2, 2] * axis[k, 2]
        if kind[k] == PRISMATIC:
            w[0], w[1], w[2] = a0, a1, a2
        else:
            l0 = p[idx[t], 0] - p[k, 0]
            l1 = p[idx[t], 1] - p[k, 1]
            l2 = p[idx[t], 2] - p[k, 2]
            w[0] = a1 * l2 - a2 * l1
            w[1] = a2 * l0 - a0 * l2
            w[2] = a0 * l1 - a1 * l0
        g = mult[k]
        jc = col[k]
        for c in range(3):
            jac[t, c, jc] += g * (w[0] * Rb[0, c] + w[1] * Rb[1, c] + w[2] * Rb[2, c])
    return pos, jac


@jit
def solve_frame(q_prev, free, target, tip_rows, vec_rows, vec_t, sw, thumb, ws, wr, rest,
                lower, upper, max_iterations, tolerance, max_step, kind, col, mult, off,
                parent, R_o, t_o, axis, idx, pair_target, pair_link, base, Rb0, pb0):
    """
    One frame's task-space solve: ``task_space.TaskSpaceRetargeter.solve_reference`` compiled.

    The damped Gauss-Newton loop with box limits, active set and trust region, on the
    residual rows of the fingertip targets and the thumb -> finger vectors, with the FK of
    :func:`points_and_jacobians` (whose trailing arguments, ``kind`` to ``pb0``, are passed
    through).

    Parameters
    ----------
    q_prev : ndarray, shape (n,)
        The warm start, the previous command (rad).
    free : ndarray of bool, shape (n,)
        Joints that may move (the others hold).
    target : ndarray, shape (F, 3)
        Fingertip targets (m, base frame).
    tip_rows, vec_rows : ndarray of int64
        Fingers with a tip row, fingers with a thumb -> finger vector row.
    vec_t : ndarray, shape (V, 3)
        The vectors' targets (m).
    sw : ndarray, shape (T + V,)
        Square roots of the rows' weights.
    thumb : int
        The thumb's finger index (-1: none, then ``vec_rows`` is empty).
    ws : float
        Weight of ``||q - q_prev||^2``.
    wr : ndarray, shape (n,)
        Per-joint weights of ``(q - rest)^2``.
    rest, lower, upper : ndarray, shape (n,)
        Rest posture and limits (rad).
    max_iterations : int
        Most solver iterations.
    tolerance : float
        rad: a taken step moving no joint more than this ends the loop.
    max_step : float
        Trust region: the largest joint change of one iteration (rad).
    kind, col, mult, off, parent : ndarray, shape (L,)
        As :func:`points_and_jacobians`.
    R_o : ndarray, shape (L, 3, 3)
        As :func:`points_and_jacobians`.
    t_o, axis : ndarray, shape (L, 3)
        As :func:`points_and_jacobians`.
    idx, pair_target, pair_link : ndarray of int64
        As :func:`points_and_jacobians`.
    base : int
        As :func:`points_and_jacobians`.
    Rb0 : ndarray, shape (3, 3)
        As :func:`points_and_jacobians`.
    pb0 : ndarray, shape (3,)
        As :func:`points_and_jacobians`.

    Returns
    -------
    q : ndarray, shape (n,)
        The solution (rad), within the limits (not yet NaN-guarded or held).
    iterations : int

    """
    n = q_prev.shape[0]
    q = q_prev.copy()
    r, J = _residual(q, target, tip_rows, vec_rows, vec_t, sw, thumb, kind, col, mult, off,
                     parent, R_o, t_o, axis, idx, pair_target, pair_link, base, Rb0, pb0)
    c = _cost(r, q, q_prev, ws, wr, rest)
    lam = 1e-6
    it = 0
    g = np.empty(n)
    act = np.empty(n, dtype=np.bool_)
    for it in range(1, max_iterations + 1):
        for j in range(n):
            s = 0.0
            for k in range(r.shape[0]):
                s += J[k, j] * r[k]
            g[j] = s + ws * (q[j] - q_prev[j]) + wr[j] * (q[j] - rest[j])
        na = 0
        for j in range(n):
            at_lo = q[j] <= lower[j] + 1e-12 and g[j] > 0
            at_hi = q[j] >= upper[j] - 1e-12 and g[j] < 0
            act[j] = free[j] and not at_lo and not at_hi
            if act[j]:
                na += 1
        if na == 0:
            break
        cols = np.empty(na, dtype=np.int64)
        a = 0
        for j in range(n):
            if act[j]:
                cols[a] = j
                a += 1
        H = np.empty((na, na))
        ga = np.empty(na)
        for u in range(na):
            ju = cols[u]
            ga[u] = g[ju]
            for v in range(u, na):
                jv = cols[v]
                s = 0.0
                for k in range(r.shape[0]):
                    s += J[k, ju] * J[k, jv]
                H[u, v] = s
                H[v, u] = s
            H[u, u] += ws + wr[ju] + lam
        sol = np.linalg.solve(H, ga)
        step = np.zeros(n)
        biggest = 0.0
        for u in range(na):
            step[cols[u]] = -sol[u]
            if abs(sol[u]) > biggest:
                biggest = abs(sol[u])
        if biggest > max_step:
            for j in range(n):
                step[j] *= max_step / biggest
        q_new = np.empty(n)
        for j in range(n):
            q_new[j] = min(max(q[j] + step[j], lower[j]), upper[j])
        r_new, J_new = _residual(q_new, target, tip_rows, vec_rows, vec_t, sw, thumb, kind,
                                 col, mult, off, parent, R_o, t_o, axis, idx, pair_target,
                                 pair_link, base, Rb0, pb0)
        c_new = _cost(r_new, q_new, q_prev, ws, wr, rest)
        if c_new <= c:
            moved = 0.0
            for j in range(n):
                if abs(q_new[j] - q[j]) > moved:
                    moved = abs(q_new[j] - q[j])
            gain = c - c_new
            q, r, J, c = q_new, r_new, J_new, c_new
            lam = max(lam * 0.3, 1e-9)
            if moved < tolerance or gain <= 1e-3 * c:
                break
        else:
            lam *= 10.0
            if lam > 1e3:
                break
    return q, it


@jit
def _residual(q, target, tip_rows, vec_rows, vec_t, sw, thumb, kind, col, mult, off, parent,
              R_o, t_o, axis, idx, pair_target, pair_link, base, Rb0, pb0):
    """Return the weighted residual (3 rows,) and its Jacobian (3 rows, n)."""
    pos, jac = points_and_jacobians(q, kind, col, mult, off, parent, R_o, t_o, axis, idx,
                                    pair_target, pair_link, base, Rb0, pb0)
    n = q.shape[0]
    nt, nv = tip_rows.shape[0], vec_rows.shape[0]
    r = np.empty(3 * (nt + nv))
    J = np.empty((3 * (nt + nv), n))
    for a in range(nt):
        f = tip_rows[a]
        for c in range(3):
            r[3 * a + c] = (pos[f, c] - target[f, c]) * sw[a]
            for j in range(n):
                J[3 * a + c, j] = jac[f, c, j] * sw[a]
    for b in range(nv):
        f = vec_rows[b]
        w = sw[nt + b]
        for c in range(3):
            row = 3 * (nt + b) + c
            r[row] = (pos[f, c] - pos[thumb, c] - vec_t[b, c]) * w
            for j in range(n):
                J[row, j] = (jac[f, c, j] - jac[thumb, c, j]) * w
    return r, J


@jit
def _cost(r, q, q_prev, ws, wr, rest):
    """Return ``r.r + ws |q - q_prev|^2 + sum wr (q - rest)^2``."""
    s = 0.0
    for k in range(r.shape[0]):
        s += r[k] * r[k]
    d = 0.0
    e = 0.0
    for j in range(q.shape[0]):
        d += (q[j] - q_prev[j]) ** 2
        e += wr[j] * (q[j] - rest[j]) ** 2
    return s + ws * d + e
