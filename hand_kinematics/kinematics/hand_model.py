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

from dataclasses import dataclass
from typing import Dict, NamedTuple, Tuple

from hand_kinematics.kinematics.dh import LAYOUTS
from hand_kinematics.kinematics.digit_model import (
    digit_forward, DigitPose, DigitStructure, marker_jacobian_theta)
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

    """

    base2bh: np.ndarray
    lengths: np.ndarray
    offsets: np.ndarray
    marker_offsets: np.ndarray

    def forward(self, structure: DigitStructure, theta: np.ndarray) -> DigitPose:
        """Return ``digit_forward`` of raw angles ``theta`` (N, ndof) with this geometry."""
        return digit_forward(structure, theta, self.base2bh, self.lengths, self.offsets,
                             self.marker_offsets)


def rotation_from_vector(w: np.ndarray) -> np.ndarray:
    """
    Return the rotation matrices of rotation vectors (Rodrigues' formula).

    Parameters
    ----------
    w : ndarray, shape (..., 3)
        Rotation vectors (rad).

    Returns
    -------
    ndarray, shape (..., 3, 3)

    """
    w = np.asarray(w, dtype=float)
    angle = np.sqrt((w * w).sum(axis=-1))[..., None, None]
    K = np.zeros(w.shape[:-1] + (3, 3))
    K[..., 0, 1], K[..., 0, 2], K[..., 1, 2] = -w[..., 2], w[..., 1], -w[..., 0]
    K[..., 1, 0], K[..., 2, 0], K[..., 2, 1] = w[..., 2], -w[..., 1], w[..., 0]
    small = angle < 1e-8
    safe = np.where(small, 1.0, angle)
    a = np.where(small, 1.0, np.sin(safe) / safe)
    b = np.where(small, 0.5, (1.0 - np.cos(safe)) / (safe * safe))
    return np.eye(3) + a * K + b * (K @ K)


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

    def evaluate(self, theta: np.ndarray, E_R: np.ndarray, E_t: np.ndarray) -> HandEvaluation:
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

        Returns
        -------
        HandEvaluation

        """
        n = theta.shape[0]
        local = np.full((n, len(LANDMARKS), 3), np.nan)
        local[:, list(CLUSTER_INDEX)] = self.cluster
        poses = {}
        for digit, s in self.slots.items():
            pose = self.geometries[digit].forward(s.structure, theta[:, s.joint_slice])
            poses[digit] = pose
            local[:, s.landmarks] = pose.markers[:, s.points]
        markers = local @ E_R.swapaxes(-1, -2) + E_t[:, None]
        return HandEvaluation(markers, local, poses, E_R, E_t)

    def jacobian(self, ev: HandEvaluation) -> np.ndarray:
        """Return d markers / d u of every frame, (T, 25, 3, U) (zero where not modelled)."""
        n = ev.markers.shape[0]
        J = np.zeros((n, len(LANDMARKS), 3, self.size))
        moved = np.where(self.modelled[None, :, None], ev.markers - ev.E_t[:, None], 0.0)
        J[..., 0:3] = cross_columns(moved)
        J[:, self.modelled, :, 3:6] = np.eye(3)
        for digit, s in self.slots.items():
            pose = ev.poses[digit]
            jt = marker_jacobian_theta(s.structure, pose, pose.markers)[:, s.points]
            jt = ev.E_R[:, None] @ jt[..., s.free_rows]             # (T, K, 3, m)
            for i, lm in enumerate(s.landmarks):
                J[:, lm, :, s.unknown_columns] = jt[:, i].transpose(2, 0, 1)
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
