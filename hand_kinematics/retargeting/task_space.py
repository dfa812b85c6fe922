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
Task-space retargeting: robot joints that reproduce the human's fingertip vectors.

The method family of dex-retargeting's vector and DexPilot optimisers, solved with the
project's own FK (:mod:`robot_model`) by a damped Gauss-Newton (Levenberg-Marquardt) loop with
box limits, warm-started from the previous frame. The objective (docs/retargeting.md)::

    E(q) = sum_f  w_tip  || p_f(q) - (s R h_f + t) ||^2                    (wrist -> tip)
         + sum_f  w_f(d_f) || p_f(q) - p_thumb(q) - v_f(d_f) ||^2          (thumb -> tip)
         + w_smooth || q - q_prev ||^2 + w_rest || q - q_rest ||^2,   lower <= q <= upper

with p_f the robot fingertips in the palm (base) frame, h_f the human tips in {BH}, (s, R, t)
the human -> robot similarity (scale, rotation, translation) identified from the robot at its
rest pose and the human S1 hand (:func:`align_hands`; ``scale`` may be configured), and, for
each finger f, d_f the human thumb-to-tip distance. DexPilot-style pinch weighting: a blend
``b = smoothstep((release - d_f) / (release - pinch))`` raises the weight from
``thumb_vector_weight`` to ``pinch_weight`` and shrinks the target thumb-to-tip vector from
the scaled human one ``s R (h_f - h_thumb)`` to length ``pinch_target``, so that a human pinch
closes the robot's tips even when the hands' proportions differ.
"""

import math
from typing import NamedTuple

from hand_kinematics.model.names import DIGITS
from hand_kinematics.retargeting import fk_kernel
from hand_kinematics.retargeting.base import Retargeter
import numpy as np


#: Largest joint change (rad) of one solver iteration.
MAX_STEP = 0.25


def umeyama(src, dst, scale=None):
    """
    Fit the least-squares similarity ``dst ~ s R src + t`` (Umeyama 1991).

    Parameters
    ----------
    src, dst : ndarray, shape (k, 3)
        Corresponding points (m).
    scale : float or None
        Fixed scale; None = fitted.

    Returns
    -------
    s : float
    R : ndarray, shape (3, 3)
        Proper rotation.
    t : ndarray, shape (3,)
        m.

    """
    mu_s, mu_d = src.mean(axis=0), dst.mean(axis=0)
    a, b = src - mu_s, dst - mu_d
    U, sig, Vt = np.linalg.svd(b.T @ a / len(src))
    d = np.ones(3)
    if np.linalg.det(U) * np.linalg.det(Vt) < 0:
        d[2] = -1.0
    R = U @ np.diag(d) @ Vt
    if scale is None:
        var = (a ** 2).sum() / len(src)
        scale = float((sig * d).sum() / var)
    t = mu_d - scale * R @ mu_s
    return scale, R, t


def align_hands(robot, reference):
    """
    Human {BH} -> robot base similarity from the two hands' reference postures.

    The correspondences are, for every robot finger but the thumb (whose rest posture differs
    most between hands), its root point (first own joint) with the human digit's first CoR of
    the finger proper (MCP), and its tip with the human tip: robot at its rest posture, human
    in S1 (q = 0).

    Parameters
    ----------
    robot : RobotHand
        The robot model and its configuration.
    reference : HumanHand
        The human hand in S1 (one frame).

    Returns
    -------
    s, R, t
        See :func:`umeyama`; ``s`` is the configured scale when there is one.

    """
    from hand_kinematics.model.names import CORS
    pos, _ = robot.points.evaluate(robot.rest)
    nf = len(robot.fingers)
    src, dst = [], []
    for i, f in enumerate(robot.fingers):
        if f.name == 'thumb':
            continue
        mcp = CORS.index(f'{f.human}_mcp')
        src += [reference.cors[0, mcp], reference.tips[0, DIGITS.index(f.human)]]
        dst += [pos[nf + i], pos[i]]
    if len(src) < 4:
        raise ValueError(f'{robot.config.name}: aligning the hands needs two fingers besides '
                         'the thumb, or a configured scale and more fingers')
    return umeyama(np.array(src), np.array(dst), robot.config.scale)


class FrameProblem(NamedTuple):
    """
    One frame's least-squares problem, as the solver (compiled or reference) takes it.

    Attributes
    ----------
    q_prev : ndarray, shape (n,)
        The warm start, the previous command (rad).
    free : ndarray of bool, shape (n,)
        Joints that may move (False: the joint moves a held finger).
    target : ndarray, shape (F, 3)
        Fingertip targets (m, robot base frame), configuration finger order.
    tip_rows : ndarray of int64, shape (T,)
        Fingers whose tip is a residual row (the valid ones).
    vec_rows : ndarray of int64, shape (V,)
        Fingers whose thumb -> finger vector is a residual row.
    vec_t : ndarray, shape (V, 3)
        Those vectors' targets (m).
    sw : ndarray, shape (T + V,)
        Square roots of the rows' weights (tip rows, then vector rows).
    thumb : int
        The thumb's finger index; -1 when the robot has none (then V = 0).

    """

    q_prev: np.ndarray
    free: np.ndarray
    target: np.ndarray
    tip_rows: np.ndarray
    vec_rows: np.ndarray
    vec_t: np.ndarray
    sw: np.ndarray
    thumb: int


def smoothstep(x):
    """Return 3x^2 - 2x^3 of x clipped to [0, 1] (0 below, 1 above)."""
    if isinstance(x, float):                       # one value: no array round trip
        x = min(max(x, 0.0), 1.0)
    else:
        x = np.clip(x, 0.0, 1.0)
    return x * x * (3.0 - 2.0 * x)


class TaskSpaceRetargeter(Retargeter):
    """
    Fingertip-vector retargeting (see the module docstring).

    Parameters
    ----------
    robot : RobotHand
    reference : HumanHand
        The subject's S1 hand (``human_from_q(calibration, zeros)``), for the alignment.

    Attributes
    ----------
    scale : float
        Robot / human size (the s of the alignment).
    rotation : ndarray, shape (3, 3)
        {BH} -> robot base rotation.
    translation : ndarray, shape (3,)
        m.
    iterations : int
        Solver iterations of the last frame.
    kernel : str
        ``'numba'``: each frame is solved by the compiled ``fk_kernel.solve_frame``;
        ``'numpy'``: by :meth:`solve_reference`, the readable reference (same results to
        round-off). The robot's choice (``RobotHand(kernel=...)``, ``robot.points.kernel``).

    """

    method = 'task_space'

    def __init__(self, robot, reference):
        super().__init__(robot)
        self.scale, self.rotation, self.translation = align_hands(robot, reference)
        ts = robot.config.task_space
        self._human_idx = np.array([DIGITS.index(f.human) for f in robot.fingers])
        # Per-finger offsets that map the reference (S1, open) human hand exactly onto the
        # robot's open posture: after the similarity the hands' tips differ by mm (fingers)
        # to cm (the thumb, whose rest posture differs most), and chasing that difference
        # bent the open robot hand. They fade out as a finger leaves the open hand.
        rest_pos, _ = robot.points.evaluate(robot.rest)
        nf = len(robot.fingers)
        self.reference_tips = reference.tips[0, self._human_idx].copy()
        self.tip_offsets = rest_pos[:nf] - self.targets(self.reference_tips)
        # Posture term toward the open pose, each joint scaled by its range (a joint's cost
        # is the same for the same fraction of its range).
        span = robot.model.upper - robot.model.lower
        span = np.where(np.isfinite(span) & (span > 1e-6), span, 2.0 * np.pi)
        self.posture_scale = 1.0 / span ** 2
        self._w = ts
        names = [f.name for f in robot.fingers]
        self._thumb = names.index('thumb') if 'thumb' in names else None
        self._others = [i for i in range(len(names)) if i != self._thumb]
        self.iterations = 0
        self.kernel = robot.points.kernel
        if self.kernel == 'numba':
            # Compile (first use after an install: seconds) or load the cached solve now,
            # not on the first frame a teleoperation sends.
            nf = len(robot.fingers)
            self._solve(FrameProblem(
                robot.rest.copy(), np.zeros(robot.model.n, dtype=bool), rest_pos[:nf].copy(),
                np.arange(nf, dtype=np.int64), np.zeros(0, dtype=np.int64), np.zeros((0, 3)),
                np.ones(nf), -1 if self._thumb is None else self._thumb))

    def targets(self, tips):
        """Return robot-frame targets, shape (F, 3) (m), of human fingertips (F, 3) in {BH}."""
        return self.scale * tips @ self.rotation.T + self.translation

    def open_blend(self, tips):
        """
        Return how open each finger is, shape (..., F), 1 at the reference (S1) hand, 0 away.

        ``smoothstep(1 - ||h_f - h_f(S1)|| / open_distance)`` of the human tips ``tips``
        (..., F, 3) in {BH}, robot finger order: the share of the finger's open-hand offset
        (``tip_offsets``) in its target.
        """
        moved = np.linalg.norm(tips - self.reference_tips, axis=-1)
        return smoothstep(1.0 - moved / self._w['open_distance'])

    def tip_targets(self, tips):
        """
        Return the fingertip targets, shape (..., F, 3) (m, robot base), of human tips.

        The similarity of :meth:`targets` plus each finger's open-hand offset, in the share
        :meth:`open_blend`: the reference (flat, S1) human hand maps exactly onto the robot's
        open posture, a finger away from it onto the scaled human tip.
        """
        return self.targets(tips) + self.open_blend(tips)[..., None] * self.tip_offsets

    def solve_reference(self, problem):
        """
        Solve one frame: the readable numpy reference of the compiled ``solve_frame``.

        Parameters
        ----------
        problem : FrameProblem
            The frame's residual rows and targets (built by the per-frame step).

        Returns
        -------
        q : ndarray, shape (n,)
            The solution (rad), within the limits (before the NaN guard and the holds).
        iterations : int

        """
        robot, w = self.robot, self._w
        model = robot.model
        nf = len(robot.fingers)
        free, target = problem.free, problem.target
        tip_rows, vec_rows, vec_t = problem.tip_rows, problem.vec_rows, problem.vec_t
        th = problem.thumb
        sw = problem.sw[:, None]
        q_prev = problem.q_prev
        q = q_prev.copy()
        lam = 1e-6
        ws = w['smooth_weight']
        wr = w['rest_weight'] * self.posture_scale
        rest = robot.rest

        def residual(qq):
            pos, jac = robot.points.evaluate(qq)
            p, J = pos[:nf], jac[:nf]
            r = np.concatenate([p[tip_rows] - target[tip_rows],
                                p[vec_rows] - p[max(th, 0)] - vec_t]) * sw
            if len(vec_rows):
                Jv = J[vec_rows] - J[th][None]
            else:
                Jv = np.zeros((0, 3, model.n))
            Jr = np.concatenate([J[tip_rows], Jv]) * sw[:, :, None]
            return r.ravel(), Jr.reshape(-1, model.n)

        def cost(r, qq):
            return float(r @ r + ws * np.sum((qq - q_prev) ** 2) + np.sum(wr * (qq - rest) ** 2))

        r, J = residual(q)
        c = cost(r, q)
        it = 0
        for it in range(1, int(w['max_iterations']) + 1):
            g = J.T @ r + ws * (q - q_prev) + wr * (q - rest)
            # Active set: joints at a bound whose gradient pushes outward stay put.
            at_lo = (q <= model.lower + 1e-12) & (g > 0)
            at_hi = (q >= model.upper - 1e-12) & (g < 0)
            act = free & ~at_lo & ~at_hi
            if not act.any():
                break
            Ja = J[:, act]
            H = Ja.T @ Ja
            H.flat[::len(H) + 1] += ws + wr[act] + lam        # the diagonal
            step = np.zeros(model.n)
            step[act] = -np.linalg.solve(H, g[act])
            biggest = np.abs(step).max()
            if biggest > MAX_STEP:     # a trust region: no jumps into another basin
                step *= MAX_STEP / biggest
            q_new = model.clip(q + step)
            r_new, J_new = residual(q_new)
            c_new = cost(r_new, q_new)
            if c_new <= c:
                moved = np.abs(q_new - q).max()
                gain = c - c_new
                q, r, J, c = q_new, r_new, J_new, c_new
                lam = max(lam * 0.3, 1e-9)
                if moved < w['tolerance'] or gain <= 1e-3 * c:
                    break
            else:
                lam *= 10.0
                if lam > 1e3:
                    break
        return q, it

    def _solve(self, problem):
        """Solve ``problem`` (FrameProblem) compiled or by the reference; ``(q, iterations)``."""
        if self.kernel != 'numba':
            return self.solve_reference(problem)
        robot, w = self.robot, self._w
        return fk_kernel.solve_frame(
            problem.q_prev, problem.free, problem.target, problem.tip_rows, problem.vec_rows,
            problem.vec_t, problem.sw, problem.thumb, float(w['smooth_weight']),
            w['rest_weight'] * self.posture_scale, robot.rest, robot.model.lower,
            robot.model.upper, int(w['max_iterations']), float(w['tolerance']), MAX_STEP,
            *robot.points._kernel_args)

    def _step(self, frame):
        robot, w = self.robot, self._w
        model = robot.model
        valid_f = self.valid_fingers(frame.valid[0])
        held = robot.held_joints(valid_f)
        if held.all():
            return self.q.copy()
        free = ~held
        ok = np.array([valid_f[f.name] for f in robot.fingers])
        h = frame.tips[0, self._human_idx]                        # human tips (F, 3)
        h = np.nan_to_num(h)
        blend = self.open_blend(h)
        offsets = blend[:, None] * self.tip_offsets
        target = self.targets(h) + offsets
        # Residual rows: tips of valid fingers; thumb -> finger vectors where both are valid.
        tip_rows = np.nonzero(ok)[0]
        w_tip = np.full(len(tip_rows), w['tip_weight'])
        vec_rows, vec_t, w_vec = [], [], []
        th = self._thumb
        if th is not None and ok[th]:
            for i in self._others:
                if not ok[i]:
                    continue
                hv = h[i] - h[th]
                d = math.sqrt(float(hv @ hv))
                b = float(smoothstep((w['release_distance'] - d)
                                     / (w['release_distance'] - w['pinch_distance'])))
                v = self.scale * self.rotation @ hv
                nv = math.sqrt(float(v @ v))
                v = v + offsets[i] - offsets[th]
                unit = v / nv if nv > 1e-9 else np.zeros(3)
                vec_rows.append(i)
                vec_t.append((1.0 - b) * v + b * w['pinch_target'] * unit)
                w_vec.append((1.0 - b) * w['thumb_vector_weight'] + b * w['pinch_weight'])
        vec_rows = np.array(vec_rows, dtype=np.int64)
        vec_t = np.array(vec_t).reshape(-1, 3)
        sw = np.sqrt(np.concatenate([w_tip, np.array(w_vec)]))
        problem = FrameProblem(self.q, free, target, tip_rows, vec_rows, vec_t, sw,
                               -1 if th is None else th)
        q, it = self._solve(problem)
        q_prev = self.q
        self.iterations = it
        q = np.where(np.isfinite(q), q, q_prev)
        self.q = model.clip(np.where(held, q_prev, q))
        return self.q.copy()


__all__ = ['align_hands', 'FrameProblem', 'smoothstep', 'TaskSpaceRetargeter', 'umeyama']
