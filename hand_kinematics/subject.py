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
Identify a real subject from motion: a bundle adjustment of the skeletal model.

Units: metres and radians; coordinates are right-hand-normalised {BH}.

The paper's identification takes every bone length from the anthropometric table x hand
length and every skin offset ||h|| from a measurement. A real subject matches neither. Here
every such quantity is estimated from the reference and dynamic trials together, digit by
digit (given {BH}, the digits share no parameter):

- unknowns: the subject parameters p of the digit (base rotation and origin, bone lengths,
  out-of-plane offsets d, the h vector of every joint marker in its segment frame) and the
  raw D-H angles theta_t of every frame t, started from the closed form;
- residuals: model markers ``X-hat(theta_t, p)`` (``kinematics.digit_model``) minus the
  measured markers, in units of the marker noise, with a Huber loss against swaps and
  occlusion edges; and prior terms ``(p - p_prior) / sigma`` from the anthropometric table and
  the default offsets, so that a parameter the motion never excites stays at its prior;
- solver: Levenberg-Marquardt on the normal equations, with the per-frame angles eliminated
  by their Schur complement (the Jacobian is block-sparse: each frame's residuals depend on
  its own angles and on p), so thousands of frames cost a few small dense solves.

The posterior covariance of p is the inverse of the reduced normal matrix at the solution,
scaled by the measured residual variance. A parameter whose posterior standard deviation is
close to its prior's was not determined by the motion (``ParameterEstimate.determined``).
"""

from dataclasses import dataclass
import logging
from typing import Dict, List, Optional, Sequence, Tuple

from hand_kinematics.kinematics.dh import LAYOUTS
from hand_kinematics.kinematics.digit_model import (
    DigitStructure, left_jacobian, marker_jacobian_tilt, rotation_from_vector)
from hand_kinematics.kinematics.hand_model import (
    cross_columns, DigitGeometry, FrameNormal, HandModel)
from hand_kinematics.model.names import DIGIT_CHAINS, DIGITS
import numpy as np


@dataclass(frozen=True)
class SubjectPriors:
    """
    Prior standard deviations of the subject parameters (what a real subject varies by).

    Attributes
    ----------
    bone_fraction : float
        Bone length, as a fraction of its table length (default 0.08: people differ by
        5-10 % per bone, and the hand length is measured to +-2 %).
    offset : float
        Skin offset ||h|| about its default (m).
    offset_axial : float
        Component of h along its joint's flexion axis (m), about 0: the marker sits on the
        joint's dorsal midline. It also fixes where a hinge's centre lies along its axis,
        which no motion determines.
    out_of_plane : float
        Out-of-plane offset d of a one-DoF joint (m), about 0.
    origin : float
        Base origin (the first joint centre) about its reference-posture estimate (m).
    rotation : float
        Base rotation about its reference-posture estimate (rad).
    tilt : float
        Tilt of each joint axis from the D-H table's direction (rad), about 0: real finger
        axes are oblique by a few degrees.
    marker_noise : float
        Assumed marker noise (m per coordinate) before it is measured from the residuals;
        also the scale of the robust loss.

    """

    bone_fraction: float = 0.08
    offset: float = 0.003
    offset_axial: float = 0.002
    out_of_plane: float = 0.003
    origin: float = 0.008
    rotation: float = 0.15
    tilt: float = 0.1
    marker_noise: float = 0.0005

    def __post_init__(self):
        """Check every standard deviation is a positive finite number."""
        for name in ('bone_fraction', 'offset', 'offset_axial', 'out_of_plane', 'origin',
                     'rotation', 'tilt', 'marker_noise'):
            value = getattr(self, name)
            if not isinstance(value, (int, float)) or not np.isfinite(value) or value <= 0:
                raise ValueError(f'SubjectPriors.{name} must be a positive number, '
                                 f'got {value!r}')


class DigitParameters:
    """
    The parameter vector p of one digit: names, packing, priors and the model Jacobian.

    p = [w (3): base rotation increment about the base frame's own axes, o (3): base origin,
    l (n): bone lengths, d (one-DoF groups), h (3 per marker with a CoR), t (2 per D-H row):
    the tilt of each row's axis (``digit_model.digit_forward``)].

    Two kinds of parameter no motion can determine are held (``fixed``), so that the
    problem has no flat direction: the base rotation about its own z axis (the first joint's
    axis: the same as a change of that joint's angle offset), and, for the marker of a
    one-DoF hinge (PIP, DIP), the component of h along the hinge axis (where a hinge's centre
    lies along its axis is a convention: here the foot of the marker on the axis). The
    along-axis offset d of the hinge is then determined. The axis tilts of locked rows
    (model variants) are held too: those rows never turn.
    """

    def __init__(self, digit: str, start: DigitGeometry, prior_lengths: np.ndarray,
                 prior_offsets: np.ndarray, priors: SubjectPriors,
                 locked: Tuple[int, ...] = ()):
        self.digit = digit
        self.structure = DigitStructure.of(LAYOUTS[digit])
        self.start = start
        chain = DIGIT_CHAINS[digit]
        n = len(chain.bones)
        self.n = n
        self.d_groups = np.flatnonzero(self.structure.one_dof)
        self.h_points = np.flatnonzero(~np.isnan(start.marker_offsets).any(axis=1))
        names = [f'{digit}.base_rotation_{a}' for a in 'xyz']
        names += [f'{digit}.base_origin_{a}' for a in 'xyz']
        names += [f'{digit}.l_{b}' for b in chain.bones]
        names += [f'{digit}.d_{chain.bones[g]}' for g in self.d_groups]
        cor_names = chain.cor_names
        names += [f'{cor_names[k]}.h_{a}' for k in self.h_points for a in 'xyz']
        rows = LAYOUTS[digit].names
        names += [f'{r}.tilt_{a}' for r in rows for a in 'xy']
        self.names = names
        self.size = len(names)
        self.sl_w, self.sl_o = slice(0, 3), slice(3, 6)
        self.sl_l = slice(6, 6 + n)
        self.sl_d = slice(6 + n, 6 + n + len(self.d_groups))
        self.sl_h = slice(self.sl_d.stop, self.sl_d.stop + 3 * len(self.h_points))
        self.sl_t = slice(self.sl_h.stop, self.size)
        self.n_rows = len(rows)
        tilts = (np.zeros((self.n_rows, 2)) if start.tilts is None
                 else np.asarray(start.tilts, dtype=float))
        self.tilt_reference = np.asarray(start.tilt_reference, dtype=float)
        self.p0 = np.concatenate([
            np.zeros(3), start.base2bh[:3, 3], start.lengths, start.offsets[self.d_groups],
            start.marker_offsets[self.h_points].ravel(), tilts.ravel()])
        self.prior_lengths = np.asarray(prior_lengths, dtype=float)
        self.prior_offsets = np.asarray(prior_offsets, dtype=float)   # ||h|| per h point
        self.priors = priors
        # Prior standard deviation of each parameter (for the determinability report).
        sd = np.empty(self.size)
        sd[self.sl_w] = priors.rotation
        sd[self.sl_o] = priors.origin
        sd[self.sl_l] = priors.bone_fraction * self.prior_lengths
        sd[self.sl_d] = priors.out_of_plane
        sd[self.sl_h] = priors.offset
        sd[self.sl_t] = priors.tilt
        self.prior_sd = sd
        fixed = np.zeros(self.size, dtype=bool)
        fixed[self.sl_w.start + 2] = True
        for r in locked:
            fixed[self.sl_t.start + 2 * r:self.sl_t.start + 2 * r + 2] = True
        for i, k in enumerate(self.h_points):
            if self.structure.one_dof[k]:
                fixed[self.sl_h.start + 3 * i + 2] = True
        #: Parameters held at their start value (see the class docstring).
        self.fixed = fixed
        self.p0[self.sl_h.start + 2::3][fixed[self.sl_h.start + 2::3]] = 0.0
        #: The flexion axis of each marker's joint in the marker's segment frame, in the
        #: reference posture (h's axial prior is along it), shape (len(h_points), 3).
        self.axial = self.axial_directions(self.p0)

    def axial_directions(self, p: np.ndarray) -> np.ndarray:
        """Return each marker's joint's flexion axis in its segment frame at the reference."""
        pose = self.forward(p, self.tilt_reference[None])
        return np.array([pose.segment_R[0, k].T @ pose.joint_R[0, k][:, 2]
                         for k in self.h_points])

    def geometry(self, p: np.ndarray) -> DigitGeometry:
        """Return the geometry of parameter vector ``p``."""
        base = np.eye(4)
        base[:3, :3] = self.start.base2bh[:3, :3] @ rotation_from_vector(p[self.sl_w])
        base[:3, 3] = p[self.sl_o]
        offsets = np.zeros(self.n)
        offsets[self.d_groups] = p[self.sl_d]
        h = np.full((self.n, 3), np.nan)
        h[self.h_points] = p[self.sl_h].reshape(-1, 3)
        return DigitGeometry(base, p[self.sl_l].copy(), offsets, h,
                             p[self.sl_t].reshape(-1, 2).copy(), self.tilt_reference)

    def forward(self, p, theta):
        """Return the ``DigitPose`` of ``theta`` (N, ndof) with parameters ``p``."""
        return self.geometry(p).forward(self.structure, theta)

    def jacobian_p(self, p, pose, points):
        """Return d markers / d p of the chain points ``points`` (ints), (N, K, 3, P)."""
        N = pose.markers.shape[0]
        J = np.zeros((N, len(points), 3, self.size))
        origin = pose.points[:, :1]
        X = pose.markers[:, points]
        # R = R0 exp([w]x): an increment dw turns the base by R J_r(w) dw in {BH}, with the
        # right Jacobian J_r(w) = J_l(-w).
        R = self.geometry(p).base2bh[:3, :3]
        J[..., self.sl_w] = cross_columns(X - origin) @ (R @ left_jacobian(-p[self.sl_w]))
        J[..., self.sl_o] = np.eye(3)
        for g in range(self.n):
            moved = points >= g + 1
            J[..., self.sl_l.start + g][:, moved] = pose.joint_R[:, None, g, :, 0]
        for i, g in enumerate(self.d_groups):
            moved = points >= g + 1
            J[..., self.sl_d.start + i][:, moved] = pose.joint_R[:, None, g, :, 2]
        for i, k in enumerate(self.h_points):
            where = np.flatnonzero(points == k)
            if len(where):
                col = self.sl_h.start + 3 * i
                J[:, where[0], :, col:col + 3] = pose.segment_R[:, k]
        jt = marker_jacobian_tilt(self.structure, pose, pose.markers,
                                  p[self.sl_t].reshape(-1, 2))[:, points]
        J[..., self.sl_t] = jt.reshape(jt.shape[:3] + (-1,))
        return J

    def prior_residuals(self, p):
        """Return the prior residuals (whitened) and their Jacobian (R, P)."""
        pr = self.priors
        rows, jac = [], []

        def add(value, grad):
            rows.append(value)
            jac.append(grad)

        eye = np.eye(self.size)
        for i in range(3):
            add(p[i] / pr.rotation, eye[i] / pr.rotation)
        for i in range(3):
            j = self.sl_o.start + i
            add((p[j] - self.p0[j]) / pr.origin, eye[j] / pr.origin)
        for g in range(self.n):
            j = self.sl_l.start + g
            s = pr.bone_fraction * self.prior_lengths[g]
            add((p[j] - self.prior_lengths[g]) / s, eye[j] / s)
        for i in range(len(self.d_groups)):
            j = self.sl_d.start + i
            add(p[j] / pr.out_of_plane, eye[j] / pr.out_of_plane)
        for j in range(self.sl_t.start, self.sl_t.stop):
            add(p[j] / pr.tilt, eye[j] / pr.tilt)
        h = p[self.sl_h].reshape(-1, 3)
        for i in range(len(self.h_points)):
            cols = slice(self.sl_h.start + 3 * i, self.sl_h.start + 3 * i + 3)
            norm = np.linalg.norm(h[i])
            grad = np.zeros(self.size)
            grad[cols] = h[i] / max(norm, 1e-9) / pr.offset
            add((norm - self.prior_offsets[i]) / pr.offset, grad)
            grad = np.zeros(self.size)
            grad[cols] = self.axial[i] / pr.offset_axial
            add(h[i] @ self.axial[i] / pr.offset_axial, grad)
        return np.array(rows), np.array(jac)


@dataclass
class HandFit:
    """
    Result of the bundle adjustment of the whole hand.

    Attributes
    ----------
    parameters : dict
        ``{digit: DigitParameters}`` (names, priors).
    p : dict
        ``{digit: ndarray (P_c,)}`` estimated parameters.
    covariance : dict
        ``{digit: ndarray (P_c, P_c)}`` posterior covariance of each digit's parameters.
    theta : ndarray, shape (T, 26)
        Fitted raw D-H angles of every frame used (rad).
    E_R, E_t : ndarray, shape (T, 3, 3) and (T, 3)
        Fitted per-frame corrections of {BH}.
    residuals : ndarray, shape (T, 25)
        Marker residual norms (m); NaN where not observed or not modelled.
    noise : float
        Measured marker noise per coordinate (m), from the inlier residuals corrected for
        the fitted degrees of freedom.
    iterations : int
        Levenberg-Marquardt iterations run.
    converged : bool
        Whether the relative cost decrease fell below the tolerance.
    outlier_fraction : float
        Fraction of marker observations the robust loss down-weighted.
    nominal_covariance : dict
        ``{digit: ndarray (P_c, P_c)}``: the posterior covariance had the noise been at least
        ``REPORT_NOISE_FLOOR`` (what decides ``ParameterEstimate.determined``).

    """

    parameters: Dict[str, DigitParameters]
    p: Dict[str, np.ndarray]
    covariance: Dict[str, np.ndarray]
    theta: np.ndarray
    E_R: np.ndarray
    E_t: np.ndarray
    residuals: np.ndarray
    noise: float
    iterations: int
    converged: bool
    outlier_fraction: float
    nominal_covariance: Dict[str, np.ndarray] = None

    def geometries(self) -> Dict[str, DigitGeometry]:
        """Return ``{digit: DigitGeometry}`` of the estimate."""
        return {d: self.parameters[d].geometry(self.p[d]) for d in self.p}

    def standard_deviations(self, nominal: bool = False) -> Dict[str, np.ndarray]:
        """Return ``{digit: ndarray (P_c,)}`` posterior standard deviations."""
        cov = self.nominal_covariance if nominal else self.covariance
        return {d: np.sqrt(np.clip(np.diag(c), 0.0, None)) for d, c in cov.items()}


_LOG = logging.getLogger(__name__)
#: Smallest noise (m) the data are weighted with (noise-free simulations).
NOISE_FLOOR = 5e-5
#: Smallest noise (m) at which determinability is judged.
REPORT_NOISE_FLOOR = 2e-4
#: Smallest Huber threshold (m): residuals below it always count in full.
HUBER_FLOOR = 0.001
#: Re-weighting rounds of the robust loss at most, and LM iterations per round at most.
IRLS_ROUNDS = 8
ROUND_ITERATIONS = 8
#: The Levenberg-Marquardt loop has converged when no parameter moves by more than this
#: fraction of its prior standard deviation in a step.
STEP_TOLERANCE = 1e-2
#: ... or when a step lowers the cost (in units of the noise variance, a chi-square) by less
#: than this: a change the data cannot tell from noise.
CHI2_TOLERANCE = 0.5


def _huber_weights(norm, threshold):
    """IRLS weights of a Huber loss on residual norms (in units of the threshold's scale)."""
    w = np.ones_like(norm)
    big = norm > threshold
    w[big] = threshold / norm[big]
    return w


class _Normal:
    """The normal equations of one linearisation: per-frame blocks and the p blocks."""

    def __init__(self, model, parameters, p, ev, r, weights, sigma):
        T = weights.shape[0]
        w = weights / (sigma * sigma)
        self.frames = FrameNormal(model, model.jacobian(ev), np.nan_to_num(r), w)
        self.offsets, self.columns = {}, {}
        P = 0
        for digit in DIGITS:
            self.offsets[digit] = P
            self.columns[digit] = slice(P, P + parameters[digit].size)
            P += parameters[digit].size
        self.P = P
        rf = np.nan_to_num(r)
        self.B_E = np.zeros((T, 6, P))
        self.B_q = {}
        self.C = np.zeros((P, P))
        self.gp = np.zeros(P)
        for digit in DIGITS:
            s = model.slots[digit]
            par = parameters[digit]
            cols = self.columns[digit]
            Jp = ev.E_R[:, None] @ par.jacobian_p(p[digit], ev.poses[digit], s.points)
            Jp[..., par.fixed] = 0.0
            Jp = Jp.reshape(T, -1, par.size)                           # (T, 3K, P_c)
            self.B_E[:, :, cols] = self.frames.JwE[digit].swapaxes(1, 2) @ Jp
            self.B_q[digit] = self.frames.Jwq[digit].swapaxes(1, 2) @ Jp
            wk = w[:, s.landmarks].repeat(3, axis=1)[..., None]
            Jpw = (Jp * wk).reshape(-1, par.size)
            self.C[cols, cols] = Jpw.T @ Jp.reshape(-1, par.size)
            self.gp[cols] = Jpw.T @ rf[:, s.landmarks].reshape(-1)
            pr, Jpr = par.prior_residuals(p[digit])
            Jpr[:, par.fixed] = 0.0
            self.C[cols, cols] += Jpr.T @ Jpr
            self.gp[cols] += Jpr.T @ pr
            # Held parameters: unit curvature, no gradient, so their step is zero.
            held = np.flatnonzero(par.fixed) + cols.start
            self.C[held, :] = 0.0
            self.C[:, held] = 0.0
            self.C[held, held] = 1.0
            self.gp[held] = 0.0

    def _reduced(self, lam):
        """
        Return the reduced normal matrix S (P, P) = C - sum_t B_t^T A_t^-1 B_t (A damped).

        With ``A = [[A_EE, A_Eq], [A_qE, D]]`` and D block-diagonal by digit,
        ``B^T A^-1 B = sum_c B_qc^T D_c^-1 B_qc + V^T R^-1 V`` where
        ``R = A_EE - sum_c A_Eqc D_c^-1 A_qEc`` and ``V = B_E - sum_c A_Eqc D_c^-1 B_qc``: small
        per-frame inverses and a few large matrix products.
        """
        f = self.frames
        A_EE, D = f.damped(lam)
        T, P = self.B_E.shape[0], self.P
        S = self.C.copy()
        R = A_EE.copy()
        V = self.B_E.copy()
        for digit, B in self.B_q.items():
            cols = self.columns[digit]
            D_inv = np.linalg.inv(D[digit])
            G = D_inv @ B                                              # (T, m, P_c)
            m = B.shape[1]
            S[cols, cols] -= B.reshape(T * m, -1).T @ G.reshape(T * m, -1)
            A_Eq = f.A_Eq[digit]
            R -= A_Eq @ (D_inv @ A_Eq.swapaxes(1, 2))
            V[:, :, cols] -= A_Eq @ G
        H = np.linalg.inv(R) @ V                                       # (T, 6, P)
        S -= V.reshape(T * 6, P).T @ H.reshape(T * 6, P)
        return S

    def _B_times(self, dp):
        """Return B dp per frame, by block: ((T, 6), {digit: (T, m)})."""
        x_E = self.B_E @ dp
        x_q = {d: B @ dp[self.columns[d]] for d, B in self.B_q.items()}
        return x_E, x_q

    def _Bt_times(self, y_E, y_q):
        """Return sum_t B_t^T y_t (P,) of per-frame blocks y ((T, 6), {digit: (T, m)})."""
        T, P = self.B_E.shape[0], self.P
        out = self.B_E.reshape(T * 6, P).T @ y_E.reshape(-1)
        for digit, B in self.B_q.items():
            out[self.columns[digit]] += B.reshape(-1, B.shape[2]).T @ y_q[digit].reshape(-1)
        return out

    def _frame_solve(self, rhs_E, rhs_q, lam):
        """Solve A_t x_t = rhs_t for one right-hand side per frame."""
        x_E, x_q = self.frames.solve(rhs_E[..., None], {d: r[..., None]
                                                        for d, r in rhs_q.items()}, lam)
        return x_E[..., 0], {d: x[..., 0] for d, x in x_q.items()}

    def solve(self, lam):
        """Return the damped Gauss-Newton step (dp (P,), du (T, U))."""
        f = self.frames
        S = self._reduced(lam)
        y_E, y_q = self._frame_solve(f.g_E, f.g_q, lam)                # A^-1 g
        S = S + lam * np.diag(np.diag(self.C)) + 1e-12 * np.eye(self.P)
        dp = -np.linalg.solve(S, self.gp - self._Bt_times(y_E, y_q))
        b_E, b_q = self._B_times(dp)
        du_E, du_q = self._frame_solve(f.g_E + b_E, {d: g + b_q[d] for d, g in f.g_q.items()},
                                       lam)
        return dp, f.assemble(-du_E, {d: -x for d, x in du_q.items()})

    def covariance(self):
        """Return the covariance of p (P, P): the inverse of the reduced normal matrix."""
        return np.linalg.inv(self._reduced(1e-12))


def fit_hand(parameters: Dict[str, DigitParameters], cluster: np.ndarray,
             locked: Dict[str, tuple], measured: np.ndarray, theta0: np.ndarray,
             max_iterations: int = 60, tolerance: float = 1e-7,
             huber: float = 3.0) -> HandFit:
    """
    Bundle-adjust the hand model over all frames: subject parameters and per-frame unknowns.

    Parameters
    ----------
    parameters : dict
        ``{digit: DigitParameters}``: starts and priors.
    cluster : ndarray, shape (3, 3)
        BH0, BHx, BHy in right-hand-normalised {BH} (m).
    locked : dict
        ``{digit: rows}`` held at their start angles (model variants).
    measured : ndarray, shape (T, 25, 3)
        Measured markers in the closed form's {BH} of each frame (m); NaN where missing.
    theta0 : ndarray, shape (T, 26)
        Start angles (raw D-H, rad), e.g. from the closed form; finite.
    max_iterations : int
        Levenberg-Marquardt iterations at most.
    tolerance : float
        Stop when the relative decrease of the cost is below this.
    huber : float
        Huber threshold on each marker's residual norm, in units of the assumed noise.

    Returns
    -------
    HandFit

    """
    T = measured.shape[0]
    sigma = next(iter(parameters.values())).priors.marker_noise
    state = {'sigma': sigma}
    X = np.asarray(measured, dtype=float)
    p = {d: par.p0.copy() for d, par in parameters.items()}

    def model_of(p):
        return HandModel({d: par.geometry(p[d]) for d, par in parameters.items()},
                         cluster, locked)

    model = model_of(p)
    observed = np.isfinite(X).all(axis=-1) & model.modelled[None]
    theta = np.array(theta0, dtype=float)
    E_R = np.broadcast_to(np.eye(3), (T, 3, 3)).copy()
    E_t = np.zeros((T, 3))

    def evaluate(model, p, theta, E_R, E_t, weights=None):
        sigma = state['sigma']
        ev = model.evaluate(theta, E_R, E_t)
        r = np.where(observed[..., None], ev.markers - X, 0.0)
        norm = np.sqrt((r * r).sum(axis=-1))
        if weights is None:
            weights = _huber_weights(norm, max(huber * sigma, HUBER_FLOOR)) * observed
        data = (weights * norm * norm).sum() / sigma ** 2
        prior = 0.0
        for d, par in parameters.items():
            pr, _ = par.prior_residuals(p[d])
            prior += pr @ pr
        return data + prior, ev, r, weights

    # Iteratively re-weighted: Levenberg-Marquardt to convergence with the Huber weights and
    # the noise held, then the noise measured and new weights at the solution, until both
    # settle. The measured noise sets the data's weight against the priors.
    cost, ev, r, w = evaluate(model, p, theta, E_R, E_t)
    lam = 1e-3
    converged = False
    iteration = 0
    for _ in range(IRLS_ROUNDS):
        inner_converged = False
        inner = 0
        while iteration < max_iterations and inner < ROUND_ITERATIONS:
            iteration += 1
            inner += 1
            normal = _Normal(model, parameters, p, ev, r, w, state['sigma'])
            while True:
                dp, du = normal.solve(lam)
                p_trial = {d: p[d] + dp[normal.columns[d]] for d in parameters}
                trial_model = model_of(p_trial)
                trial = HandModel.step(theta, E_R, E_t, du, trial_model.slots)
                new_cost, new_ev, new_r, _ = evaluate(trial_model, p_trial, *trial, weights=w)
                if new_cost < cost or lam > 1e8:
                    break
                lam *= 10.0
            if not new_cost < cost:
                inner_converged = True
                break
            decrease = cost - new_cost
            step, name = max((float(abs(dp[normal.offsets[d] + i]) / par.prior_sd[i]),
                              par.names[i]) for d, par in parameters.items()
                             for i in range(par.size))
            _LOG.debug('iteration %d: cost %.6g -> %.6g, damping %.1e, largest step %.2e prior '
                       'sd (%s)', iteration, cost, new_cost, lam, step, name)
            model, p, ev, r, cost = trial_model, p_trial, new_ev, new_r, new_cost
            theta, E_R, E_t = trial
            lam = max(lam / 10.0, 1e-9)
            if (decrease < tolerance * (cost + decrease) or step < STEP_TOLERANCE
                    or decrease < CHI2_TOLERANCE):
                inner_converged = True
                break
        old_w, old_sigma = w, state['sigma']
        noise = _noise(r, observed, max(huber * old_sigma, HUBER_FLOOR), model.size)
        state['sigma'] = max(noise, NOISE_FLOOR)
        cost, ev, r, w = evaluate(model, p, theta, E_R, E_t)
        settled = (np.abs(w - old_w).max() < 0.05
                   and abs(state['sigma'] - old_sigma) < 0.1 * old_sigma)
        if inner_converged and settled:
            converged = True
            break
        if iteration >= max_iterations:
            break
    sigma = state['sigma']
    norm = np.where(observed, np.sqrt((r * r).sum(axis=-1)), np.nan)
    inlier = observed & (np.nan_to_num(norm) < max(huber * sigma, HUBER_FLOOR))
    noise = _noise(r, observed, max(huber * sigma, HUBER_FLOOR), model.size)
    covariance, nominal = {}, {}
    # The posterior at the measured noise, and at a realistic noise (at least
    # REPORT_NOISE_FLOOR) to judge what the motion determines: noise-free data would make
    # every direction look determined.
    for target, s in ((covariance, max(noise, 1e-6)), (nominal, max(noise, REPORT_NOISE_FLOOR))):
        normal = _Normal(model, parameters, p, ev, r, w, s)
        cov = normal.covariance()
        for d, par in parameters.items():
            o = normal.offsets[d]
            target[d] = cov[o:o + par.size, o:o + par.size]
    fit = HandFit(parameters, p, covariance, theta, E_R, E_t, norm, noise, iteration,
                  converged, float(1.0 - inlier.sum() / max(observed.sum(), 1)))
    fit.nominal_covariance = nominal
    return fit


def _noise(r, observed, threshold, unknowns_per_frame):
    """
    Return the marker noise per coordinate (m) measured from residuals r (T, 25, 3).

    The sum of squared inlier residuals (norm below ``threshold``) over the residual degrees
    of freedom (observations minus the per-frame unknowns; the subject parameters are few),
    scaled up for the trimmed outliers.
    """
    norm = np.sqrt((r * r).sum(axis=-1))
    inlier = observed & (norm < threshold)
    dof = 3.0 * observed.sum() - float(r.shape[0] * unknowns_per_frame)
    trimmed = observed.sum() / max(inlier.sum(), 1)
    return float(np.sqrt((norm[inlier] ** 2).sum() / max(dof, 1.0) * trimmed))


# ------------------------------------------------------------------------ identification

#: Largest marker spread (m, distance from its mean) for the reference to count as still.
STILLNESS_THRESHOLD = 0.003
#: A parameter whose posterior standard deviation exceeds this fraction of its prior's was
#: not determined by the motion.
DETERMINED_FRACTION = 0.5
#: At most this many frames of the dynamic trials enter the bundle adjustment (evenly spaced);
#: at 100 Hz, consecutive frames add little but time.
MAX_DYNAMIC_FRAMES = 4000
#: At most this many reference frames enter it.
MAX_REFERENCE_FRAMES = 200
#: Fewest valid frames per digit over all trials.
MIN_DIGIT_FRAMES = 50

#: The motion that determines each kind of parameter (for the "undetermined" report).
MOTION_HINTS = {
    'thumb': 'thumb opposition and circumduction (protocol task THUMB)',
    'palm_arc': 'cupping the palm: ring and little CMC flexion (protocol task THUMB, or a grasp)',
    'mcp': 'MCP flexion with straight IPs (protocol task MCP) and spreading (SPREAD)',
    'ip': 'PIP/DIP curls with the MCP still (protocol task CURL)',
}


@dataclass(frozen=True)
class ParameterEstimate:
    """
    One identified subject parameter (SI units: m).

    Attributes
    ----------
    name : str
        E.g. ``'index.l_pp'`` (bone length), ``'index_pip.h'`` (skin offset ||h||),
        ``'ring_cmc.centre_x'`` (the first joint's centre in {BH}).
    value, sd, prior_sd : float
        Estimate, posterior and prior standard deviation (m).
    prior : float
        Prior mean (m); NaN where the prior is the reference-posture estimate.
    nominal_sd : float
        The posterior standard deviation had the marker noise been at least
        ``REPORT_NOISE_FLOOR`` (m): what the motion, not the noise level, determines.

    """

    name: str
    value: float
    sd: float
    prior_sd: float
    prior: float
    nominal_sd: float = float('nan')

    @property
    def determined(self) -> bool:
        """Whether the motion determined the parameter (posterior well below prior)."""
        sd = self.sd if not np.isfinite(self.nominal_sd) else self.nominal_sd
        return sd < DETERMINED_FRACTION * self.prior_sd

    def motion_hint(self) -> str:
        """Return the recorded motion that determines this parameter."""
        digit = self.name.split('.')[0].split('_')[0]
        if digit == 'thumb':
            return MOTION_HINTS['thumb']
        if self.name.endswith(('l_mc',)) or '_cmc.' in self.name:
            return MOTION_HINTS['palm_arc']
        if self.name.endswith('l_pp') or '_mcp.' in self.name:
            return MOTION_HINTS['mcp']
        return MOTION_HINTS['ip']


def still_reference(markers: np.ndarray,
                    threshold: float = STILLNESS_THRESHOLD) -> Tuple[bool, str, float]:
    """
    Check that a reference trial is still.

    Parameters
    ----------
    markers : ndarray, shape (N, 25, 3)
        The reference trial in {W} (m).
    threshold : float
        Largest distance (m) of a marker from its mean for the hand to count as still.

    Returns
    -------
    still : bool
    worst : str
        The landmark that moved most.
    spread : float
        Its largest distance from its mean (m).

    """
    m = np.asarray(markers, dtype=float)
    present = np.isfinite(m).all(axis=2)
    with np.errstate(invalid='ignore'):
        mean = np.nanmean(m, axis=0)
        spread = np.linalg.norm(m - mean, axis=-1)
        per_marker = np.nanmax(np.where(present, spread, np.nan), axis=0)
    from hand_kinematics.model.names import LANDMARKS
    if not np.isfinite(per_marker).any():
        return False, LANDMARKS[0], float('nan')
    worst = int(np.nanargmax(per_marker))
    return bool(per_marker[worst] <= threshold), LANDMARKS[worst], float(per_marker[worst])


class IdentificationError(ValueError):
    """Identification refused; the message names the trial, digit or joint at fault."""


@dataclass(frozen=True)
class ReferenceCheck:
    """
    How well a calibration reproduces its own reference trial (closed form).

    Attributes
    ----------
    q_mean : ndarray, shape (26,)
        Mean joint angles over the reference (rad); zero by definition for a consistent model.
    marker_rms : float
        RMS of ||X - X-hat|| over the reference (m).
    marker_max : float
        Largest ||X - X-hat|| (m).
    gap_frames : dict
        ``{cor_name: frames}`` where the CoR's two circles do not meet (gap > ``GAP_TOLERANCE``).
    gap_max : dict
        ``{cor_name: m}`` largest gap (of the closed form, which the refinement starts from).
    refine_steps : int
        The estimator checked: 0 the closed form, more the refined estimate.

    """

    q_mean: np.ndarray
    marker_rms: float
    marker_max: float
    gap_frames: Dict[str, int]
    gap_max: Dict[str, float]
    refine_steps: int = 0


#: A circle gap above this (m) counts as circles that do not meet.
GAP_TOLERANCE = 1e-4
#: The reference fits when its mean angles stay within this (rad) ...
REFERENCE_ANGLE_TOLERANCE = np.radians(1.0)
#: ... and its marker error RMS within this (m).
REFERENCE_MARKER_TOLERANCE = 0.0015
#: The closed form, an approximation of an identified model (it ignores axis tilts), may
#: depart this much (rad) from zero in the reference before a warning says so.
CLOSED_FORM_ANGLE_TOLERANCE = np.radians(3.0)


def reference_check(calibration, reference: np.ndarray, refine_steps: int = 0) -> ReferenceCheck:
    """
    Process a reference trial with its own calibration and measure the misfit.

    Parameters
    ----------
    calibration : Calibration
        The identified model.
    reference : ndarray, shape (N, 25, 3)
        The reference trial (m) in {W}.
    refine_steps : int
        The estimator to check (``HandPipeline``'s ``refine_steps``): 0 the closed form.

    """
    from hand_kinematics.model.names import CORS, landmark_index
    from hand_kinematics.pipeline import HandPipeline, RECONSTRUCTED
    result = HandPipeline(calibration, refine_steps=refine_steps).process(reference)
    recon = [landmark_index(m) for m in RECONSTRUCTED]
    err = result.errors[:, recon]
    with np.errstate(invalid='ignore'):
        q_mean = np.nanmean(result.q, axis=0) if np.isfinite(result.q).any() else \
            np.full(result.q.shape[1], np.nan)
        gaps = np.nan_to_num(result.cor_gap)
    frames = {c: int((gaps[:, i] > GAP_TOLERANCE).sum()) for i, c in enumerate(CORS)}
    gmax = {c: float(gaps[:, i].max()) if len(gaps) else 0.0 for i, c in enumerate(CORS)}
    finite = err[np.isfinite(err)]
    return ReferenceCheck(q_mean, float(np.sqrt(np.mean(finite ** 2))) if len(finite) else
                          float('nan'), float(finite.max()) if len(finite) else float('nan'),
                          frames, gmax, int(refine_steps))


def reference_warnings(check: ReferenceCheck,
                       angle_tolerance: float = REFERENCE_ANGLE_TOLERANCE) -> List[str]:
    """Return the warnings of a ``ReferenceCheck`` (empty when the reference fits)."""
    from hand_kinematics.model.names import JOINTS
    out = []
    how = 'closed form' if not check.refine_steps else 'refined estimate'
    bad = [(JOINTS[j], np.degrees(v)) for j, v in enumerate(check.q_mean)
           if np.isfinite(v) and abs(v) > angle_tolerance]
    if bad:
        out.append(f'the model ({how}) does not reproduce its reference posture: '
                   + ', '.join(f'{n} {v:+.1f} deg' for n, v in bad) + ' (0 expected)')
    if np.isfinite(check.marker_rms) and check.marker_rms > REFERENCE_MARKER_TOLERANCE:
        out.append(f'the model ({how}) does not fit its reference trial: marker error RMS '
                   f'{check.marker_rms * 1e3:.2f} mm, max {check.marker_max * 1e3:.2f} mm')
    missed = [(c, n, check.gap_max[c]) for c, n in check.gap_frames.items() if n]
    if missed:
        out.append('circles do not meet (the bone length cannot reach the marker circle) in '
                   'the reference: ' + ', '.join(f'{c} in {n} frames (gap up to '
                                                 f'{g * 1e3:.1f} mm)' for c, n, g in missed)
                   + '; the bone lengths or skin offsets do not fit this subject: identify '
                   'from motion (docs/protocol.md)')
    return out


@dataclass
class SubjectIdentification:
    """
    The outcome of ``identify_subject``.

    Attributes
    ----------
    calibration : Calibration
        The identified model (``identification['method'] == 'motion'``).
    estimates : tuple of ParameterEstimate
        Every reported parameter with its uncertainty.
    warnings : tuple of str
        What people should know: undetermined parameters, protocol gaps, occluded stretches,
        a reference that the model does not fit.
    reference : ReferenceCheck
        How the calibration reproduces its own reference trial.
    coverage : Coverage
        What the dynamic trials cover of the protocol.
    fit : HandFit
        The bundle adjustment (all details).
    frames : dict
        ``{'reference': n, 'dynamic': n}`` frames that entered the bundle adjustment.

    """

    calibration: object
    estimates: tuple
    warnings: tuple
    reference: ReferenceCheck
    coverage: object
    fit: HandFit
    frames: Dict[str, int]

    @property
    def undetermined(self) -> Tuple[ParameterEstimate, ...]:
        """Return the estimates the motion did not determine."""
        return tuple(e for e in self.estimates if not e.determined)


def _subsample(n, limit):
    """Return evenly spaced indices of at most ``limit`` of ``n`` items."""
    if n <= limit:
        return np.arange(n)
    return np.unique(np.linspace(0, n - 1, limit).round().astype(int))


def _estimates(fit: HandFit) -> Tuple[ParameterEstimate, ...]:
    """Report bone lengths, ||h||, first-joint centres and d with their uncertainties."""
    out = []
    for digit, par in fit.parameters.items():
        p = fit.p[digit]
        cov, nominal = fit.covariance[digit], fit.nominal_covariance[digit]
        chain = DIGIT_CHAINS[digit]
        first = f'{digit}_{chain.joints[0]}'

        def entry(name, j, prior):
            return ParameterEstimate(name, float(p[j]), float(np.sqrt(max(cov[j, j], 0.0))),
                                     float(par.prior_sd[j]), prior,
                                     float(np.sqrt(max(nominal[j, j], 0.0))))
        for i, axis in enumerate('xyz'):
            out.append(entry(f'{first}.centre_{axis}', par.sl_o.start + i, float('nan')))
        for g, bone in enumerate(chain.bones):
            out.append(entry(f'{digit}.l_{bone}', par.sl_l.start + g,
                             float(par.prior_lengths[g])))
        for i, g in enumerate(par.d_groups):
            out.append(entry(f'{digit}.d_{chain.bones[g]}', par.sl_d.start + i, 0.0))
        h = p[par.sl_h].reshape(-1, 3)
        for i, k in enumerate(par.h_points):
            cols = slice(par.sl_h.start + 3 * i, par.sl_h.start + 3 * i + 3)
            u = h[i] / np.linalg.norm(h[i])
            out.append(ParameterEstimate(
                f'{chain.cor_names[k]}.h', float(np.linalg.norm(h[i])),
                float(np.sqrt(max(u @ cov[cols, cols] @ u, 0.0))), par.priors.offset,
                float(par.prior_offsets[i]),
                float(np.sqrt(max(u @ nominal[cols, cols] @ u, 0.0)))))
    return tuple(out)


def _in_plane_norm(h, axial):
    """Return the distance of a marker from its CoR in the joint's flexion plane (m)."""
    along = h @ axial
    return float(np.sqrt(max(h @ h - along * along, 0.0)))


def _calibration_from_fit(cal0, fit: HandFit, reference_rows: np.ndarray, reference,
                          estimates, frames):
    """Return the calibration of a bundle adjustment (model = fit, zero = the reference)."""
    import copy
    import dataclasses
    from hand_kinematics.pipeline import DIGIT_INDEX, HandPipeline
    digits = {}
    offsets = dict(cal0.offsets)
    for digit in DIGITS:
        par = fit.parameters[digit]
        g = par.geometry(fit.p[digit])
        dc = copy.deepcopy(cal0.digits[digit])
        idx = DIGIT_INDEX[digit]
        dc.skeletal_base = g.base2bh
        dc.bone_lengths = np.asarray(g.lengths, dtype=float)
        dc.d_poly = [[float(v)] for v in g.offsets]
        dc.marker_offsets = g.marker_offsets
        dc.axis_tilts = np.asarray(g.tilts, dtype=float)
        # The tilts stay defined at the reference angles the fit used.
        dc.axis_tilt_reference = np.asarray(g.tilt_reference, dtype=float)
        dc.skeletal_theta_offset = fit.theta[reference_rows, idx.joint_slice].mean(axis=0)
        if digit in ('ring', 'little'):
            # The CMC joint, which carries no marker, is where the surface chain starts too.
            dc.surface_base = dc.surface_base.copy()
            dc.surface_base[:3, 3] = g.base2bh[:3, 3]
        axial = par.axial_directions(fit.p[digit])
        chain = DIGIT_CHAINS[digit]
        for i, k in enumerate(par.h_points):
            offsets[chain.cor_names[k]] = _in_plane_norm(g.marker_offsets[k], axial[i])
        digits[digit] = dc
    identification = {
        'method': 'motion',
        'marker_noise': float(fit.noise),
        'residual_rms': float(np.sqrt(np.nanmean(fit.residuals ** 2))),
        'frames': dict(frames),
        'iterations': int(fit.iterations),
        'converged': bool(fit.converged),
        'parameters': {e.name: {'value': e.value, 'sd': e.sd, 'prior_sd': e.prior_sd,
                                'unit': 'm'} for e in estimates},
        'undetermined': [e.name for e in estimates if not e.determined],
    }
    cal = dataclasses.replace(cal0, digits=digits, offsets=offsets,
                              identification=identification, info=dict(cal0.info))
    # The surface angles Q are zero in the reference too (their bases did not change, but the
    # ring/little chains now start at the identified CMC joint).
    result = HandPipeline(cal).process(reference)
    with np.errstate(invalid='ignore'):
        Q_mean = np.nanmean(result.Q, axis=0)
    for digit in DIGITS:
        sl = DIGIT_INDEX[digit].joint_slice
        if np.isfinite(Q_mean[sl]).all():
            cal.digits[digit].surface_theta_offset = (cal.digits[digit].surface_theta_offset
                                                      + Q_mean[sl])
    return cal


def identify_subject(reference: np.ndarray, dynamic: Sequence[np.ndarray],
                     hand_length: float, side: str = 'right',
                     offsets: Optional[dict] = None, thumb_dof: int = 6,
                     palm_arc: str = '2dof', cor_order: str = 'proximal',
                     bh_fit: str = 'palm', priors: SubjectPriors = SubjectPriors(),
                     names: Optional[Sequence[str]] = None,
                     max_dynamic_frames: int = MAX_DYNAMIC_FRAMES,
                     stillness_threshold: float = STILLNESS_THRESHOLD) -> SubjectIdentification:
    """
    Identify a subject from its reference posture and dynamic trials (bundle adjustment).

    Parameters
    ----------
    reference : ndarray, shape (N, 25, 3)
        The still reference posture S1 (m) in {W}, ``LANDMARKS`` order.
    dynamic : sequence of ndarray, shape (N_i, 25, 3)
        Dynamic trials (m) in {W}: the calibration protocol (docs/protocol.md), and any
        other motion of the same hand with the same markers.
    hand_length : float
        Hand length HL (m): scales the anthropometric table, the bones' prior.
    side : {'right', 'left'}
        The hand that wears the markers.
    offsets : dict, optional
        ``{cor_name: ||h|| (m)}``: the skin offsets' prior (default the packaged ones).
    thumb_dof, palm_arc, cor_order, bh_fit
        The model variant, as in ``identification.identify_reference``.
    priors : SubjectPriors
        Prior standard deviations.
    names : sequence of str, optional
        A name per dynamic trial for messages (default ``dynamic[i]``).
    max_dynamic_frames : int
        At most this many dynamic frames (evenly spaced) enter the bundle adjustment.
    stillness_threshold : float
        Largest marker spread (m) in the reference for it to count as still.

    Returns
    -------
    SubjectIdentification

    Raises
    ------
    IdentificationError
        Naming the trial, digit or joint: a moving reference, too little motion, a trial of
        the other hand, markers swapped between digits, a digit occluded throughout.
    ValueError
        For bad arguments (shapes, units, model variant), as ``identify_reference``.

    """
    import time
    from hand_kinematics.identification import identify_reference
    from hand_kinematics.model.anthropometry import bone_lengths_from_hand_length
    from hand_kinematics.model.offsets import default_offsets, validate_offsets
    from hand_kinematics.pipeline import DIGIT_INDEX, HandPipeline, to_bh
    from hand_kinematics import protocol
    from hand_kinematics.refinement import DEFAULT_ITERATIONS
    t_start = time.perf_counter()
    reference = np.asarray(reference, dtype=float)
    dynamic = [np.asarray(t, dtype=float) for t in dynamic]
    names = list(names) if names is not None else [f'dynamic[{i}]' for i in range(len(dynamic))]
    if len(names) != len(dynamic):
        raise ValueError(f'names: expected {len(dynamic)} names, got {len(names)}')
    if not dynamic:
        raise IdentificationError(
            'identification from motion needs dynamic trials (the calibration protocol, '
            'docs/protocol.md); with the reference alone use the table-based identification')
    for name, t in zip(names, dynamic):
        if t.ndim != 3 or t.shape[1:] != (25, 3):
            raise ValueError(f'{name}: expected markers of shape (N, 25, 3), got {t.shape}')
    still, worst, spread = still_reference(reference, stillness_threshold)
    if not still:
        raise IdentificationError(
            f'reference: the hand was not still (marker {worst} moved {spread * 1e3:.1f} mm '
            f'from its mean; at most {stillness_threshold * 1e3:.1f} mm): record the '
            'reference posture S1 with the hand still and flat')
    prior_offsets = validate_offsets(dict(default_offsets() if offsets is None else offsets))
    cal0 = identify_reference(reference, hand_length, side, prior_offsets, thumb_dof,
                              palm_arc, cor_order, bh_fit)
    pipe = HandPipeline(cal0)
    results = [pipe.process(t) for t in dynamic]
    errors, warnings = protocol.check_trials(names, dynamic, results, cal0.palm_template, side,
                                             pipe)
    if errors:
        raise IdentificationError('; '.join(errors))
    q_dyn = np.concatenate([r.q for r in results])
    n_valid = int(np.isfinite(q_dyn).all(axis=1).sum())
    if n_valid < protocol.MIN_DYNAMIC_FRAMES or protocol.motion_amount(q_dyn) < \
            protocol.MIN_MOTION:
        raise IdentificationError(
            f'too little motion: the dynamic trials ({", ".join(names)}) have {n_valid} '
            f'valid frames and no joint flexes through more than '
            f'{np.degrees(protocol.motion_amount(q_dyn)):.1f} deg (need '
            f'{protocol.MIN_DYNAMIC_FRAMES} frames and {np.degrees(protocol.MIN_MOTION):.0f}'
            ' deg): record the calibration protocol (docs/protocol.md)')
    # Frames: the reference (at most MAX_REFERENCE_FRAMES) and the dynamic trials.
    ref_result = pipe.process(reference)
    ref_rows = _subsample(len(reference), MAX_REFERENCE_FRAMES)
    ref_rows = ref_rows[ref_result.bh_valid[ref_rows]]
    dyn_markers = np.concatenate(dynamic)
    dyn_result_rows = np.flatnonzero(np.concatenate([r.bh_valid for r in results]))
    dyn_rows = dyn_result_rows[_subsample(len(dyn_result_rows), max_dynamic_frames)]
    markers = np.concatenate([reference[ref_rows], dyn_markers[dyn_rows]])
    bh2w = np.concatenate([ref_result.bh2w[ref_rows],
                           np.concatenate([r.bh2w for r in results])[dyn_rows]])
    q0 = np.concatenate([ref_result.q[ref_rows], q_dyn[dyn_rows]])
    valid = np.concatenate([ref_result.digit_valid[ref_rows],
                            np.concatenate([r.digit_valid for r in results])[dyn_rows]])
    X = to_bh(markers, bh2w, side)
    table = bone_lengths_from_hand_length(hand_length)
    theta0 = np.empty_like(q0)
    parameters, locked = {}, {}
    for c, digit in enumerate(DIGITS):
        idx = DIGIT_INDEX[digit]
        dc = cal0.digits[digit]
        if valid[:, c].sum() < MIN_DIGIT_FRAMES:
            raise IdentificationError(
                f'the {digit} is valid (every marker present) in only {valid[:, c].sum()} '
                f'frames of the trials; need {MIN_DIGIT_FRAMES}: check the labels and '
                'occlusions of its markers')
        off = dc.skeletal_theta_offset
        th = q0[:, idx.joint_slice] + off
        # An invalid digit's markers do not enter the fit in that frame.
        rows = np.flatnonzero(~valid[:, c])
        for i in idx.marker_idx:
            if i >= 0:
                X[rows, i] = np.nan
        th = np.where(np.isfinite(th), th, off)
        theta0[:, idx.joint_slice] = th
        locked[digit] = cal0.locked_rows(digit)
        chain = DIGIT_CHAINS[digit]
        start = DigitGeometry(
            np.asarray(dc.skeletal_base, dtype=float), np.asarray(dc.bone_lengths, float),
            np.where(np.asarray(LAYOUTS[digit].dofs) == 1,
                     [p[-1] for p in dc.d_poly], 0.0),
            np.asarray(dc.marker_offsets, dtype=float), None, np.asarray(off, dtype=float))
        h_points = np.flatnonzero(~np.isnan(start.marker_offsets).any(axis=1))
        parameters[digit] = DigitParameters(
            digit, start, np.array([table[digit][b] for b in chain.bones]),
            np.array([prior_offsets[chain.cor_names[k]] for k in h_points]), priors,
            locked[digit])
    from hand_kinematics.kinematics.frames import SIDE_REFLECTION
    cluster = np.asarray(cal0.palm_template, dtype=float)[:3] @ SIDE_REFLECTION[side]
    fit = fit_hand(parameters, cluster, locked, X, theta0)
    # Per trial, markers that the fitted model cannot explain: swapped or moved markers.
    trial_of_row = np.concatenate([np.full(len(ref_rows), -1),
                                   np.searchsorted(np.cumsum([len(t) for t in dynamic]),
                                                   dyn_rows, side='right')])
    problems = []
    for i, name in enumerate(names):
        rows = trial_of_row == i
        if rows.any():
            with np.errstate(invalid='ignore'):
                median = protocol.quiet_nanmedian(fit.residuals[rows], axis=0)
            message = protocol.misfitting_markers(
                name, median, max(protocol.MAX_MEDIAN_RESIDUAL, 10.0 * fit.noise))
            if message:
                problems.append(message)
    if problems:
        raise IdentificationError('; '.join(problems))
    estimates = _estimates(fit)
    frames = {'reference': int(len(ref_rows)), 'dynamic': int(len(dyn_rows)),
              'dynamic_recorded': int(len(dyn_markers))}
    cal = _calibration_from_fit(cal0, fit, np.arange(len(ref_rows)), reference, estimates,
                                frames)
    cal.info['dynamic_frames'] = int(len(dyn_markers))
    cal.regression = _regression(cal, dynamic)
    # Protocol coverage, judged on the identified model's (refined) angles: the table model's
    # closed form misreads a real subject's postures.
    refined = HandPipeline(cal, refine_steps=DEFAULT_ITERATIONS)
    cover = protocol.coverage(np.concatenate([refined.process(t).q for t in dynamic]))
    if not cover.complete:
        warnings.append(cover.summary())
    check = reference_check(cal, reference, DEFAULT_ITERATIONS)
    warnings += reference_warnings(check)
    closed = reference_check(cal, reference, 0)
    warnings += [w for w in reference_warnings(closed, CLOSED_FORM_ANGLE_TOLERANCE)
                 if 'circles do not meet' not in w]
    undetermined = [e for e in estimates if not e.determined]
    if undetermined:
        by_hint = {}
        for e in undetermined:
            by_hint.setdefault(e.motion_hint(), []).append(e.name)
        warnings.append('not determined by the motion (they stay near their priors): '
                        + '; '.join(f'{", ".join(v)} -> record {k}'
                                    for k, v in by_hint.items()))
    if not fit.converged:
        warnings.append(f'the bundle adjustment stopped after {fit.iterations} iterations '
                        'without converging')
    cal.info['identification_seconds'] = round(time.perf_counter() - t_start, 2)
    return SubjectIdentification(cal, estimates, tuple(warnings), check, cover, fit, frames)


def _regression(calibration, trials):
    """Return the q-Q regression of the paper's Figures 9-10 over the dynamic trials."""
    from hand_kinematics.identification import q_Q_regression
    from hand_kinematics.pipeline import HandPipeline
    pipe = HandPipeline(calibration)
    results = [pipe.process(t) for t in trials]
    return q_Q_regression(np.concatenate([r.q for r in results]),
                          np.concatenate([r.Q for r in results]))
