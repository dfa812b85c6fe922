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
The calibrated skeletal model of one digit with its derivatives, written for reading.

Units: metres and radians. Coordinates are right-hand-normalised {BH} (``pipeline.to_bh``).

This is the model the validation path evaluates (``pipeline.forward_model``): D-H rows of
Table A2 from the digit's constant skeletal base frame, constant bone lengths ``l`` and
out-of-plane offsets ``d``, and one constant marker offset vector ``h`` per joint marker in
the frame of the segment the marker rides. It is written as one explicit loop over the D-H
rows so that every derivative is visible:

- a row ``Rz(theta) Tz(d) Tx(a) Rx(alpha)`` turns everything distal of it about the z axis
  of the frame before it (``axis``), through that frame's origin (``pivot``): the derivative
  of a distal point X is ``axis x (X - pivot)``;
- a bone length moves every distal point along the x axis of its joint frame; an offset
  ``d`` along that frame's z axis (the flexion axis);
- ``h`` of marker k moves marker k only, along the axes of its segment frame;
- the base origin moves every point; a small rotation ``w`` of the base about {BH}'s axes
  (left perturbation) moves X by ``w x (X - origin)``.

Subject identification (``hand_kinematics.subject``) and the per-frame refinement
(``hand_kinematics.refinement``) use these derivatives; a test holds this module equal to
``pipeline.forward_model``.
"""

from dataclasses import dataclass
from typing import NamedTuple

from hand_kinematics.kinematics.dh import ChainLayout
import numpy as np


@dataclass(frozen=True)
class DigitStructure:
    """
    Which D-H rows, groups and points of one digit depend on which.

    Attributes
    ----------
    layout : ChainLayout
        The digit's row structure.
    row_group : ndarray of int, shape (ndof,)
        Joint group (bone) of each row.
    flex_rows : ndarray of int, shape (n,)
        The row of each group that carries the bone (its last row).
    seg_group : ndarray of int, shape (n + 1,)
        For each chain point, the joint group whose frame the point's marker rides (-1: the
        base frame). A point moves with every row of the groups up to this one.
    one_dof : ndarray of bool, shape (n,)
        Groups of one DoF (they carry an out-of-plane offset ``d``).
    twists : ndarray, shape (ndof, 3, 3)
        ``Rx(alpha)`` of each row.

    """

    layout: ChainLayout
    row_group: np.ndarray
    flex_rows: np.ndarray
    seg_group: np.ndarray
    one_dof: np.ndarray
    twists: np.ndarray

    @classmethod
    def of(cls, layout: ChainLayout) -> 'DigitStructure':
        """Return the structure of ``layout`` (markers ride as in ``segment_rotations``)."""
        row_group = np.repeat(np.arange(len(layout.dofs)), layout.dofs)
        flex_rows = np.cumsum(layout.dofs) - 1
        n = len(layout.dofs)
        seg_group = np.arange(-1, n)
        if layout.digit == 'thumb':
            seg_group[0] = 0        # BT0 rides the thumb metacarpal (distal of the CMC)
        twists = np.array([_rx(a) for a in layout.alphas])
        return cls(layout, row_group, flex_rows, seg_group, np.asarray(layout.dofs) == 1,
                   twists)

    def moves(self, point: int) -> np.ndarray:
        """Return the rows (bool, shape (ndof,)) that move chain point ``point``."""
        return self.row_group <= self.seg_group[point]


class DigitPose(NamedTuple):
    """
    One evaluation of ``digit_forward`` (N frames, n bones, ndof rows).

    Attributes
    ----------
    points : ndarray, shape (N, n + 1, 3)
        Chain points (CoRs, the ring/little CMC, the tip) in {BH} (m).
    markers : ndarray, shape (N, n + 1, 3)
        Model markers: point + its h vector; the tip is the end point; NaN where a point
        carries no marker (h row NaN).
    joint_R : ndarray, shape (N, n, 3, 3)
        Joint frame of each group in {BH}: x along the distal bone, z the flexion axis.
    axes : ndarray, shape (N, ndof, 3)
        Rotation axis of each row in {BH}: z of the frame before the row's Rz, tilted by the
        row's axis tilt.
    pivots : ndarray, shape (N, ndof, 3)
        A point on that axis (the group's chain point) in {BH} (m).
    segment_R : ndarray, shape (N, n + 1, 3, 3)
        Frame of the segment each point's marker rides, in {BH}.
    zero_R : ndarray, shape (N, ndof, 3, 3)
        Each row's frame at its reference angle (where its tilt is defined), in {BH}.
    turns : ndarray, shape (N, ndof, 3, 3)
        Each row's rotation away from its reference angle, in {BH} (about ``axes``).

    """

    points: np.ndarray
    markers: np.ndarray
    joint_R: np.ndarray
    axes: np.ndarray
    pivots: np.ndarray
    segment_R: np.ndarray
    zero_R: np.ndarray
    turns: np.ndarray


def _rz(theta):
    c, s = np.cos(theta), np.sin(theta)
    out = np.zeros(theta.shape + (3, 3))
    out[..., 0, 0], out[..., 0, 1] = c, -s
    out[..., 1, 0], out[..., 1, 1] = s, c
    out[..., 2, 2] = 1.0
    return out


def _rx(alpha):
    c, s = np.cos(alpha), np.sin(alpha)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def skew(w: np.ndarray) -> np.ndarray:
    """Return the cross-product matrices ``[w]x`` (..., 3, 3) of vectors w (..., 3)."""
    w = np.asarray(w, dtype=float)
    K = np.zeros(w.shape[:-1] + (3, 3))
    K[..., 0, 1], K[..., 0, 2], K[..., 1, 2] = -w[..., 2], w[..., 1], -w[..., 0]
    K[..., 1, 0], K[..., 2, 0], K[..., 2, 1] = w[..., 2], -w[..., 1], w[..., 0]
    return K


def _so3_series(w):
    """Return ``[w]x`` and the angle-dependent coefficients of exp and its Jacobian."""
    w = np.asarray(w, dtype=float)
    angle = np.sqrt((w * w).sum(axis=-1))[..., None, None]
    small = angle < 1e-6
    safe = np.where(small, 1.0, angle)
    sin_a = np.where(small, 1.0, np.sin(safe) / safe)                    # sin t / t
    cos_a = np.where(small, 0.5, (1.0 - np.cos(safe)) / (safe * safe))   # (1 - cos t) / t^2
    rest = np.where(small, 1.0 / 6.0, (safe - np.sin(safe)) / safe ** 3)  # (t - sin t) / t^3
    return skew(w), sin_a, cos_a, rest


def rotation_from_vector(w: np.ndarray) -> np.ndarray:
    """
    Return the rotation matrices ``exp([w]x)`` of rotation vectors (Rodrigues' formula).

    Parameters
    ----------
    w : ndarray, shape (..., 3)
        Rotation vectors (rad).

    Returns
    -------
    ndarray, shape (..., 3, 3)

    """
    K, sin_a, cos_a, _ = _so3_series(w)
    return np.eye(3) + sin_a * K + cos_a * (K @ K)


def left_jacobian(w: np.ndarray) -> np.ndarray:
    """
    Return the left Jacobian of SO(3) at rotation vectors w (..., 3), shape (..., 3, 3).

    ``exp([w + dw]x) = exp([J dw]x) exp([w]x)`` to first order.
    """
    K, _, cos_a, rest = _so3_series(w)
    return np.eye(3) + cos_a * K + rest * (K @ K)


def tilt_matrices(tilts: np.ndarray) -> np.ndarray:
    """
    Return the rotations A (ndof, 3, 3) that tilt each row's axis: ``exp([t_x, t_y, 0]x)``.

    Parameters
    ----------
    tilts : ndarray, shape (ndof, 2)
        Tilt of each row's axis (rad) about the x and y axes of the row's reference frame.

    """
    t = np.zeros((len(tilts), 3))
    t[:, :2] = tilts
    return rotation_from_vector(t)


def digit_forward(structure: DigitStructure, theta: np.ndarray, base2bh: np.ndarray,
                  lengths: np.ndarray, offsets: np.ndarray, marker_offsets: np.ndarray,
                  tilts: np.ndarray = None, tilt_reference: np.ndarray = None,
                  tilt_rotations: np.ndarray = None) -> DigitPose:
    """
    Evaluate the skeletal model of one digit.

    A row with an axis tilt ``t`` turns, from its reference angle ``o`` (the reference
    posture's raw angle), about its z axis tilted by ``A = exp([t_x, t_y, 0]x)``: the row's
    rotation is ``Rz(o) A Rz(theta - o) A^T`` instead of ``Rz(theta)``. With no tilt that is
    the D-H row; the reference posture itself does not depend on the tilts. Real finger axes
    are oblique (not parallel to one another, not perpendicular to the bone): the tilts let
    the model follow them.

    Parameters
    ----------
    structure : DigitStructure
        The digit's structure.
    theta : ndarray, shape (N, ndof)
        Raw D-H angles (rad): q plus the skeletal theta offsets.
    base2bh : ndarray, shape (4, 4)
        Skeletal base frame in {BH} (m).
    lengths : ndarray, shape (n,)
        Bone length ``l`` of each group (m).
    offsets : ndarray, shape (n,) or (N, n)
        Out-of-plane offset ``d`` of each group (m; ignored for two-DoF groups), constant or
        per frame (a calibration's ``d_k(q_k)``).
    marker_offsets : ndarray, shape (n, 3)
        h vector of each chain point's marker in its segment frame (m); NaN rows where the
        point carries no marker.
    tilts : ndarray, shape (ndof, 2), optional
        Axis tilt of each row (rad); default none.
    tilt_reference : ndarray, shape (ndof,), optional
        Reference angle of each row (rad, raw D-H): where its tilt is defined. Needed with
        ``tilts``.
    tilt_rotations : ndarray, shape (ndof, 3, 3), optional
        ``tilt_matrices(tilts)``, if already computed (it depends on the tilts only).

    Returns
    -------
    DigitPose

    """
    layout = structure.layout
    theta = np.atleast_2d(np.asarray(theta, dtype=float))
    n_frames, n_rows = theta.shape
    n = len(layout.dofs)
    R = np.broadcast_to(np.asarray(base2bh[:3, :3], dtype=float), (n_frames, 3, 3))
    p = np.broadcast_to(np.asarray(base2bh[:3, 3], dtype=float), (n_frames, 3))
    points = np.empty((n_frames, n + 1, 3))
    joint_R = np.empty((n_frames, n, 3, 3))
    axes = np.empty((n_frames, n_rows, 3))
    pivots = np.empty((n_frames, n_rows, 3))
    points[:, 0] = p
    offsets = np.broadcast_to(np.asarray(offsets, dtype=float), (n_frames, n))
    zero_R = np.empty((n_frames, n_rows, 3, 3))
    turns = np.empty((n_frames, n_rows, 3, 3))
    tilted = tilts is not None and np.any(tilts)
    if tilted:
        A = (tilt_matrices(np.asarray(tilts, dtype=float)) if tilt_rotations is None
             else tilt_rotations)
        reference = np.asarray(tilt_reference, dtype=float)
        rz_ref = _rz(reference)
        rz_dev = _rz(theta - reference)
    else:
        rz = _rz(theta)
    row = 0
    for g, dof in enumerate(layout.dofs):
        for k in range(dof):
            pivots[:, row] = p
            if tilted:
                R0 = R @ rz_ref[row]
                RA = R0 @ A[row]
                R_new = RA @ rz_dev[:, row] @ A[row].T
                axes[:, row] = RA[:, :, 2]
            else:
                R0 = R
                R_new = R @ rz[:, row]
                axes[:, row] = R[:, :, 2]
            zero_R[:, row] = R0
            turns[:, row] = R_new @ R0.swapaxes(-1, -2)
            R = R_new
            if k + 1 < dof:
                R = R @ structure.twists[row]
            row += 1
        joint_R[:, g] = R
        step = lengths[g] * R[:, :, 0]
        if dof == 1:
            step = step + offsets[:, g, None] * R[:, :, 2]
        p = p + step
        points[:, g + 1] = p
        R = R @ structure.twists[row - 1]
    segment_R = np.empty((n_frames, n + 1, 3, 3))
    for point, g in enumerate(structure.seg_group):
        segment_R[:, point] = base2bh[:3, :3] if g < 0 else joint_R[:, g]
    h = np.zeros((n + 1, 3))
    h[:n] = marker_offsets
    markers = points + (segment_R @ h[:, :, None])[..., 0]
    return DigitPose(points, markers, joint_R, axes, pivots, segment_R, zero_R, turns)


def marker_jacobian_tilt(structure: DigitStructure, pose: DigitPose, x: np.ndarray,
                         tilts: np.ndarray = None) -> np.ndarray:
    """
    Return d x / d tilts for points ``x`` (N, n + 1, 3) that move like the markers.

    A tilt increment ``dt`` of a row turns its tilt rotation A into ``exp([J dt]x) A``
    (J the left Jacobian at the tilt), so that row's rotation Q becomes
    ``exp(dw) Q exp(-dw)`` with ``dw = zero_R J dt``, which moves a distal point X by
    ``((I - Q) dw) x (X - pivot)``.

    Parameters
    ----------
    structure : DigitStructure
        The digit's structure.
    pose : DigitPose
        From ``digit_forward``.
    x : ndarray, shape (N, n + 1, 3)
        Points rigid with each chain point's segment.
    tilts : ndarray, shape (ndof, 2), optional
        The tilts ``pose`` was evaluated at (default zero).

    Returns
    -------
    ndarray, shape (N, n + 1, 3, ndof, 2)
        Zero for rows that do not move a point.

    """
    n_rows = pose.axes.shape[1]
    eye = np.eye(3)
    t = np.zeros((n_rows, 3))
    if tilts is not None:
        t[:, :2] = tilts
    J = left_jacobian(t)[:, :, :2]                                    # (ndof, 3, 2)
    # (I - Q) zero_R J e_i for i = x, y: (N, ndof, 3, 2)
    dirs = (eye - pose.turns) @ pose.zero_R @ J
    lever = x[:, :, None, :] - pose.pivots[:, None]                    # (N, P, ndof, 3)
    out = np.empty(x.shape[:2] + (3, n_rows, 2))
    for i in range(2):
        out[..., i] = np.cross(dirs[:, None, :, :, i], lever).swapaxes(-1, -2)
    mask = np.array([structure.moves(k) for k in range(x.shape[1])])    # (P, ndof)
    out *= mask[None, :, None, :, None]
    return np.nan_to_num(out)


def marker_jacobian_theta(structure: DigitStructure, pose: DigitPose,
                          x: np.ndarray) -> np.ndarray:
    """
    Return d x / d theta for points ``x`` (N, n + 1, 3) that move like the markers.

    Parameters
    ----------
    structure : DigitStructure
        The digit's structure.
    pose : DigitPose
        From ``digit_forward``.
    x : ndarray, shape (N, n + 1, 3)
        Points rigid with each chain point's segment (``pose.markers`` or ``pose.points``).

    Returns
    -------
    ndarray, shape (N, n + 1, 3, ndof)
        Zero for rows that do not move a point.

    """
    lever = x[:, :, None, :] - pose.pivots[:, None]                 # (N, P, ndof, 3)
    jac = np.cross(pose.axes[:, None], lever)                       # (N, P, ndof, 3)
    mask = np.array([structure.moves(k) for k in range(x.shape[1])])   # (P, ndof)
    jac = jac * mask[None, :, :, None]
    return np.nan_to_num(jac.swapaxes(-1, -2))
