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
The whole hand's marker model with per-frame unknowns, for least-squares fits.

Units: metres and radians; coordinates are right-hand-normalised {BH}.

The closed form finds {BH} from the palm markers alone, so their noise reaches every digit as
one rigid jitter per frame. A least-squares fit of a frame therefore estimates, besides the
joint angles, a small rigid correction E of that frame's {BH}: the model markers are
``E . X-hat``, where X-hat are the BH cluster markers (constant, their reference-posture
template) and every digit's model markers (``kinematics.digit_model``). The unknowns of one
frame are ``u = [w (3), t (3), theta of every free row]``: ``E = (exp([w]x) R_E, t_E + t)``
(a left perturbation about the {BH} origin) and the raw D-H angles of the rows that are not
locked by the model variant. The same model serves the per-frame refinement
(``hand_kinematics.refinement``) and subject identification (``hand_kinematics.subject``).
"""

import dataclasses
from dataclasses import dataclass
from typing import Dict, NamedTuple, Tuple

from hand_kinematics.kinematics.dh import LAYOUTS
from hand_kinematics.kinematics.digit_model import (
    digit_forward, DigitPose, DigitStructure, marker_jacobian_theta, rotation_from_vector,
    tilt_matrices)
from hand_kinematics.model.names import DIGIT_CHAINS, DIGITS, JOINTS, landmark_index, LANDMARKS
import numpy as np

#: The BH cluster markers: the template that defines {BH}.
CLUSTER = ('BH0', 'BHx', 'BHy')
CLUSTER_INDEX = tuple(landmark_index(n) for n in CLUSTER)


@dataclass(frozen=True)
class DigitGeometry:
    """
    The subject parameters of one digit (right-hand-normalised {BH}, m).

    Attributes
    ----------
    base2bh : ndarray, shape (4, 4)
        Skeletal base frame in {BH}.
    lengths : ndarray, shape (n,)
        Bone lengths l.
    offsets : ndarray, shape (n,) or (N, n)
        Out-of-plane offsets d of the one-DoF groups (0 for two-DoF groups); per frame where a
        calibration's ``d_k(q_k)`` is not constant.
    marker_offsets : ndarray, shape (n, 3)
        h of each chain point's marker in its segment frame; NaN rows without a marker.
    tilts : ndarray, shape (ndof, 2), optional
        Axis tilt of each D-H row (rad, ``digit_model.digit_forward``); None: none.
    tilt_reference : ndarray, shape (ndof,), optional
        Raw angle of each row where its tilt is defined (the reference posture's).

    """

    base2bh: np.ndarray
    lengths: np.ndarray
    offsets: np.ndarray
    marker_offsets: np.ndarray
    tilts: np.ndarray = None
    tilt_reference: np.ndarray = None

    def __post_init__(self):
        """Compute the tilt rotations once (they depend on the tilts only)."""
        tilted = self.tilts is not None and np.any(self.tilts)
        object.__setattr__(self, '_tilt_A', tilt_matrices(np.asarray(self.tilts, dtype=float))
                           if tilted else None)

    def forward(self, structure: DigitStructure, theta: np.ndarray) -> DigitPose:
        """Return ``digit_forward`` of raw angles ``theta`` (N, ndof) with this geometry."""
        return digit_forward(structure, theta, self.base2bh, self.lengths, self.offsets,
                             self.marker_offsets, self.tilts, self.tilt_reference,
                             self._tilt_A)


def cross_columns(v: np.ndarray) -> np.ndarray:
    """Return d(w x v)/dw for vectors v (..., 3): the columns ``e_i x v``, (..., 3, 3)."""
    out = np.zeros(v.shape[:-1] + (3, 3))
    x, y, z = v[..., 0], v[..., 1], v[..., 2]
    out[..., 1, 0], out[..., 2, 0] = -z, y
    out[..., 0, 1], out[..., 2, 1] = z, -x
    out[..., 0, 2], out[..., 1, 2] = -y, x
    return out


@dataclass(frozen=True)
class DigitSlots:
    """Where one digit sits in the hand's arrays."""

    digit: str
    structure: DigitStructure
    joint_slice: slice           # columns of the digit in the 26 JOINTS
    free_rows: np.ndarray        # digit rows that are unknowns (not locked)
    unknown_columns: np.ndarray  # their columns in u
    points: np.ndarray           # chain points that carry a marker
    landmarks: np.ndarray        # the landmark index of each of those points


class HandEvaluation(NamedTuple):
    """
    The model of a batch of frames (T frames).

    Attributes
    ----------
    markers : ndarray, shape (T, 25, 3)
        Model markers ``E . X-hat`` (m); NaN where a landmark is not modelled.
    local : ndarray, shape (T, 25, 3)
        The same before the correction E (in {BH}).
    poses : dict
        ``{digit: DigitPose}`` in {BH}.
    E_R : ndarray, shape (T, 3, 3)
    E_t : ndarray, shape (T, 3)
        The per-frame correction of {BH}.

    """

    markers: np.ndarray
    local: np.ndarray
    poses: Dict[str, DigitPose]
    E_R: np.ndarray
    E_t: np.ndarray


class HandModel:
    """
    Marker model of the whole hand: cluster template and the five digit chains.

    Parameters
    ----------
    geometries : dict
        ``{digit: DigitGeometry}``.
    cluster : ndarray, shape (3, 3)
        BH0, BHx, BHy in right-hand-normalised {BH} (m).
    locked : dict
        ``{digit: tuple of rows}`` held at their raw angle (model variants).

    """

    def __init__(self, geometries: Dict[str, DigitGeometry], cluster: np.ndarray,
                 locked: Dict[str, Tuple[int, ...]]):
        self.geometries = dict(geometries)
        self.cluster = np.asarray(cluster, dtype=float)
        slots = {}
        column = 6
        for digit in DIGITS:
            chain = DIGIT_CHAINS[digit]
            layout = LAYOUTS[digit]
            start = JOINTS.index(layout.names[0])
            free = np.array([r for r in range(len(layout.names))
                             if r not in locked.get(digit, ())], dtype=int)
            points = np.array([k for k, m in enumerate(chain.markers) if m is not None])
            slots[digit] = DigitSlots(
                digit, DigitStructure.of(layout), slice(start, start + len(layout.names)),
                free, column + np.arange(len(free)), points,
                np.array([landmark_index(chain.markers[k]) for k in points]))
            column += len(free)
        self.slots = slots
        self.size = column
        modelled = np.zeros(len(LANDMARKS), dtype=bool)
        modelled[list(CLUSTER_INDEX)] = True
        for s in slots.values():
            modelled[s.landmarks] = True
        #: Landmarks the model reconstructs (the BT cluster's BTx, BTy are not modelled).
        self.modelled = modelled

    def evaluate(self, theta: np.ndarray, E_R: np.ndarray, E_t: np.ndarray,
                 rows: np.ndarray = None) -> HandEvaluation:
        """
        Evaluate the model markers of T frames.

        Parameters
        ----------
        theta : ndarray, shape (T, 26)
            Raw D-H angles (rad), ``JOINTS`` order.
        E_R : ndarray, shape (T, 3, 3)
            Rotation of the per-frame {BH} correction.
        E_t : ndarray, shape (T, 3)
            Its translation (m).
        rows : ndarray of int, optional
            Which frames of the geometries' per-frame offsets ``d`` (if any) these T frames
            are.

        Returns
        -------
        HandEvaluation

        """
        n = theta.shape[0]
        local = np.full((n, len(LANDMARKS), 3), np.nan)
        local[:, list(CLUSTER_INDEX)] = self.cluster
        poses = {}
        for digit, s in self.slots.items():
            geometry = self.geometries[digit]
            if rows is not None and np.ndim(geometry.offsets) == 2:
                geometry = dataclasses.replace(geometry, offsets=geometry.offsets[rows])
            pose = geometry.forward(s.structure, theta[:, s.joint_slice])
            poses[digit] = pose
            local[:, s.landmarks] = pose.markers[:, s.points]
        markers = local @ E_R.swapaxes(-1, -2) + E_t[:, None]
        return HandEvaluation(markers, local, poses, E_R, E_t)

    def jacobian(self, ev: HandEvaluation) -> 'FrameJacobian':
        """
        Return d markers / d u of every frame, by block.

        Each digit's markers depend only on the {BH} correction and that digit's angles, so
        the Jacobian is stored as those blocks (``FrameJacobian``).
        """
        moved = np.where(self.modelled[None, :, None], ev.markers - ev.E_t[:, None], 0.0)
        J_E = np.zeros(moved.shape + (6,))
        J_E[..., 0:3] = cross_columns(moved)
        J_E[:, self.modelled, :, 3:6] = np.eye(3)
        J_q = {}
        for digit, s in self.slots.items():
            pose = ev.poses[digit]
            jt = marker_jacobian_theta(s.structure, pose, pose.markers)[:, s.points]
            J_q[digit] = ev.E_R[:, None] @ jt[..., s.free_rows]     # (T, K, 3, m)
        return FrameJacobian(J_E, J_q)

    def dense_jacobian(self, ev: HandEvaluation) -> np.ndarray:
        """Return d markers / d u as one dense array (T, 25, 3, U) (for tests)."""
        jac = self.jacobian(ev)
        J = np.zeros(jac.J_E.shape[:3] + (self.size,))
        J[..., :6] = jac.J_E
        for digit, s in self.slots.items():
            for i, lm in enumerate(s.landmarks):
                J[:, lm, :, s.unknown_columns] = jac.J_q[digit][:, i].transpose(2, 0, 1)
        return J

    @staticmethod
    def step(theta: np.ndarray, E_R: np.ndarray, E_t: np.ndarray, du: np.ndarray,
             slots: Dict[str, DigitSlots]):
        """Return (theta, E_R, E_t) after the update ``du`` (T, U)."""
        E_R = rotation_from_vector(du[:, 0:3]) @ E_R
        E_t = E_t + du[:, 3:6]
        theta = theta.copy()
        for s in slots.values():
            cols = np.arange(s.joint_slice.start, s.joint_slice.stop)[s.free_rows]
            theta[:, cols] += du[:, s.unknown_columns]
        return theta, E_R, E_t


class FrameJacobian(NamedTuple):
    """
    The per-frame Jacobian of the hand model, by block (T frames).

    Attributes
    ----------
    J_E : ndarray, shape (T, 25, 3, 6)
        d markers / d (w, t) of the {BH} correction (zero where not modelled).
    J_q : dict
        ``{digit: ndarray (T, K, 3, m)}``: d (the digit's K markers) / d (its m free angles).

    """

    J_E: np.ndarray
    J_q: Dict[str, np.ndarray]


class FrameNormal:
    """
    Per-frame normal equations of the hand model, and their solution by block elimination.

    The normal matrix of one frame is ``[[A_EE, A_Eq], [A_qE, D]]`` with D block-diagonal
    (one block per digit, as no marker depends on two digits' angles). A solve eliminates
    each digit's angles with its small block, then solves the 6 x 6 system of the {BH}
    correction: a few tiny batched solves instead of one dense (6 + 26)-square solve.

    Parameters
    ----------
    model : HandModel
        The model (its ``slots``).
    jac : FrameJacobian
        The Jacobian.
    r : ndarray, shape (T, 25, 3)
        Residuals (model - measured), zero where not observed.
    weights : ndarray, shape (T, 25)
        Weight of each marker (0 where not observed).

    """

    def __init__(self, model: HandModel, jac: FrameJacobian, r: np.ndarray,
                 weights: np.ndarray):
        self.slots = model.slots
        w = weights[..., None, None]
        JwE = jac.J_E * w                                            # (T, 25, 3, 6)
        T = r.shape[0]
        self.A_EE = np.einsum('tkie,tkif->tef', JwE, jac.J_E)
        self.g_E = np.einsum('tkie,tki->te', JwE, r)
        self.A_Eq, self.D, self.g_q, self.JwE, self.Jwq = {}, {}, {}, {}, {}
        for digit, s in model.slots.items():
            Jq = jac.J_q[digit]
            JwE_c = JwE[:, s.landmarks].reshape(T, -1, 6)
            Jq_f = Jq.reshape(T, -1, Jq.shape[-1])
            Jwq = Jq_f * weights[:, s.landmarks].repeat(3, axis=1)[..., None]
            self.A_Eq[digit] = JwE_c.swapaxes(1, 2) @ Jq_f             # (T, 6, m)
            self.D[digit] = Jwq.swapaxes(1, 2) @ Jq_f                  # (T, m, m)
            self.g_q[digit] = (Jwq.swapaxes(1, 2) @ r[:, s.landmarks].reshape(T, -1, 1))[
                ..., 0]
            self.JwE[digit] = JwE_c
            self.Jwq[digit] = Jwq
        self.T = T

    def damped(self, lam):
        """Return the damped blocks: ``lam`` times each diagonal added (Marquardt)."""
        def damp(M, lam_t):
            diag = np.einsum('tii->ti', M)
            return M + (lam_t[:, None] * diag + 1e-12)[..., None] * np.eye(M.shape[-1])
        lam = np.broadcast_to(np.asarray(lam, dtype=float), (self.T,))
        return damp(self.A_EE, lam), {d: damp(M, lam) for d, M in self.D.items()}

    def solve(self, rhs_E, rhs_q, lam=0.0):
        """
        Solve the per-frame systems for several right-hand sides.

        Parameters
        ----------
        rhs_E : ndarray, shape (T, 6, R)
            Right-hand sides of the {BH} correction's rows.
        rhs_q : dict
            ``{digit: ndarray (T, m, R)}``.
        lam : float or ndarray, shape (T,)
            Marquardt damping.

        Returns
        -------
        x_E : ndarray, shape (T, 6, R)
        x_q : dict
            ``{digit: ndarray (T, m, R)}``.

        """
        A_EE, D = self.damped(lam)
        reduced = A_EE.copy()
        rhs = rhs_E.copy()
        Z, W = {}, {}
        for digit in self.slots:
            # D^-1 [A_qE | rhs_q]: the digit's angles in terms of the correction.
            both = np.linalg.solve(D[digit], np.concatenate(
                [self.A_Eq[digit].swapaxes(1, 2), rhs_q[digit]], axis=2))
            W[digit], Z[digit] = both[..., :6], both[..., 6:]
            reduced -= self.A_Eq[digit] @ W[digit]
            rhs -= self.A_Eq[digit] @ Z[digit]
        x_E = np.linalg.solve(reduced, rhs)
        x_q = {d: Z[d] - W[d] @ x_E for d in self.slots}
        return x_E, x_q

    def step(self, lam=0.0):
        """Return the damped Gauss-Newton step of every frame, du (T, U)."""
        x_E, x_q = self.solve(-self.g_E[..., None], {d: -g[..., None]
                                                     for d, g in self.g_q.items()}, lam)
        return self.assemble(x_E[..., 0], {d: x[..., 0] for d, x in x_q.items()})

    def assemble(self, x_E, x_q):
        """Return the unknown vectors (T, U) of the blocks (T, 6) and {digit: (T, m)}."""
        size = 6 + sum(len(s.free_rows) for s in self.slots.values())
        out = np.empty((self.T, size))
        out[:, :6] = x_E
        for digit, s in self.slots.items():
            out[:, s.unknown_columns] = x_q[digit]
        return out
