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
Marker-cluster frames: the hand base {BH} and the thumb base {BT}, batch-first.

Units: metres. Convention (docs/conventions.md): a cluster (P0, Px, Py) defines
``x = unit(Px - P0)``, ``z = unit(x cross (Py - P0))``, ``y = z cross x`` with origin P0: an
orthonormal right-handed frame even though the cluster is never exactly orthogonal.

A left hand is handled by one reflection, applied to coordinates in {BH}: with BHy placed
toward the thumb on both hands, {BH} of a left hand has its z axis volar; flipping z
(``SIDE_REFLECTION['left']``) turns the left hand into a right hand, so the kinematics code
exists once. Positions map back with the same reflection; a rotation R maps as ``M R M``,
which stays a proper rotation.
"""

from hand_kinematics.model.names import landmark_index
import numpy as np

#: Smallest cluster edge (m) and smallest sine of the angle between the cluster's two edges
#: for which a frame is accepted; below them the cluster is degenerate.
MIN_CLUSTER_EDGE = 0.005
MIN_CLUSTER_SINE = 0.2

SIDE_REFLECTION = {'right': np.diag([1.0, 1.0, 1.0]), 'left': np.diag([1.0, 1.0, -1.0])}

_BH = tuple(landmark_index(n) for n in ('BH0', 'BHx', 'BHy'))
_BT = tuple(landmark_index(n) for n in ('BT0', 'BTx', 'BTy'))


def cross3(a, b):
    """Return ``a x b`` for (..., 3) arrays (as ``np.cross``, written out)."""
    a = np.asarray(a, dtype=float)
    b = np.asarray(b, dtype=float)
    out = np.empty(np.broadcast_shapes(a.shape, b.shape))
    out[..., 0] = a[..., 1] * b[..., 2] - a[..., 2] * b[..., 1]
    out[..., 1] = a[..., 2] * b[..., 0] - a[..., 0] * b[..., 2]
    out[..., 2] = a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]
    return out


def norm3(v):
    """Return the Euclidean norm over the last axis (as ``np.linalg.norm(v, axis=-1)``)."""
    return np.sqrt((v * v).sum(axis=-1))


def frame_from_cluster(origin, x_point, y_point):
    """
    Return the frame of a three-marker cluster and whether it is well defined.

    Parameters
    ----------
    origin, x_point, y_point : ndarray, shape (N, 3)
        Cluster markers (m) in some parent frame P.

    Returns
    -------
    cluster2parent : ndarray, shape (N, 4, 4)
        The cluster frame in P; NaN where the cluster is degenerate or a marker is missing.
    valid : ndarray of bool, shape (N,)
        False where a marker is missing, an edge is shorter than ``MIN_CLUSTER_EDGE`` or the
        edges are closer to collinear than ``MIN_CLUSTER_SINE``.

    """
    origin = np.asarray(origin, dtype=float)
    ex = np.asarray(x_point, dtype=float) - origin
    ey = np.asarray(y_point, dtype=float) - origin
    nx = norm3(ex)
    ny = norm3(ey)
    with np.errstate(invalid='ignore', divide='ignore'):
        x = ex / nx[..., None]
        z = cross3(x, ey)
        nz = norm3(z)
        valid = ((nx > MIN_CLUSTER_EDGE) & (ny > MIN_CLUSTER_EDGE)
                 & (nz > MIN_CLUSTER_SINE * ny))
        z = z / nz[..., None]
        y = cross3(z, x)
    out = np.zeros(origin.shape[:-1] + (4, 4))
    out[..., :3, 0] = x
    out[..., :3, 1] = y
    out[..., :3, 2] = z
    out[..., :3, 3] = origin
    out[..., 3, 3] = 1.0
    out[~valid] = np.nan
    return out, valid


def bh_from_markers(markers):
    """
    Return the hand base {BH} in the marker frame {W}: ``BH2W`` (N, 4, 4) and validity.

    Parameters
    ----------
    markers : ndarray, shape (N, 25, 3)
        Markers (m) in {W}, canonical ``LANDMARKS`` order.

    """
    m = np.asarray(markers, dtype=float)
    return frame_from_cluster(m[:, _BH[0]], m[:, _BH[1]], m[:, _BH[2]])


#: Markers rigid with {BH} once identified: the BH cluster and the index and middle MCP
#: markers (on the metacarpal heads; CMC2/3 are static).
PALM_LANDMARKS = ('BH0', 'BHx', 'BHy', 'MCP2', 'MCP3')
_PALM = [landmark_index(n) for n in PALM_LANDMARKS]


def _horn_maps():
    """
    Return the linear maps H (9) -> Horn's N (16) and q q^T (16) -> [R 0; 0 q.q] (16).

    H is the cross-covariance ``sum (t - t_mean)(p - p_mean)^T`` (rows template, columns
    markers); the unit eigenvector q = (w, x, y, z) of the largest eigenvalue of the
    symmetric N is the rotation R(q) that maximises ``trace(R H)`` (Horn 1987).
    """
    h2n = np.zeros((3, 3, 4, 4))
    x, y, z = 0, 1, 2
    for i, j, terms in (
            (0, 0, ((x, x, 1), (y, y, 1), (z, z, 1))),
            (0, 1, ((y, z, 1), (z, y, -1))),
            (0, 2, ((z, x, 1), (x, z, -1))),
            (0, 3, ((x, y, 1), (y, x, -1))),
            (1, 1, ((x, x, 1), (y, y, -1), (z, z, -1))),
            (1, 2, ((x, y, 1), (y, x, 1))),
            (1, 3, ((z, x, 1), (x, z, 1))),
            (2, 2, ((x, x, -1), (y, y, 1), (z, z, -1))),
            (2, 3, ((y, z, 1), (z, y, 1))),
            (3, 3, ((x, x, -1), (y, y, -1), (z, z, 1)))):
        for a, b, sign in terms:
            h2n[a, b, i, j] += sign
            if i != j:
                h2n[a, b, j, i] += sign
    qq2t = np.zeros((4, 4, 4, 4))
    w, x, y, z = 0, 1, 2, 3
    for (i, j), terms in {
            (0, 0): ((w, w, 1), (x, x, 1), (y, y, -1), (z, z, -1)),
            (0, 1): ((x, y, 2), (w, z, -2)),
            (0, 2): ((x, z, 2), (w, y, 2)),
            (1, 0): ((x, y, 2), (w, z, 2)),
            (1, 1): ((w, w, 1), (x, x, -1), (y, y, 1), (z, z, -1)),
            (1, 2): ((y, z, 2), (w, x, -2)),
            (2, 0): ((x, z, 2), (w, y, -2)),
            (2, 1): ((y, z, 2), (w, x, 2)),
            (2, 2): ((w, w, 1), (x, x, -1), (y, y, -1), (z, z, 1)),
            (3, 3): ((w, w, 1), (x, x, 1), (y, y, 1), (z, z, 1))}.items():
        for a, b, sign in terms:
            qq2t[a, b, i, j] += sign
    return h2n.reshape(9, 16), qq2t.reshape(16, 16)


_H2N, _QQ2T = _horn_maps()


def bh_from_palm(markers, template):
    """
    Return {BH} tracked by a least-squares rigid fit of the palm markers to their S1 template.

    The three-marker construction of ``bh_from_markers`` turns marker noise on 30-35 mm
    cluster edges into a frame jitter that the whole hand inherits. The BH cluster and the
    index and middle MCP markers are rigid with the hand base (CMC2/3 are static), so once
    their positions in {BH} are identified (S1), the frame is better found as the rigid
    transform that best maps that template onto the markers. In S1 it is the cluster frame.
    A missing MCP marker drops out of the fit; the BH cluster itself must be present and not
    degenerate (the validity rules of ``bh_from_markers``).

    The rotation is the least-squares proper rotation R that maximises ``trace(R H)`` for
    the cross-covariance ``H = sum (t - t_mean)(p - p_mean)^T`` of template points t and
    markers p (Kabsch's ``V diag(1, 1, det(V U^T)) U^T`` of ``H = U S V^T``). It is computed
    as Horn's unit quaternion: the eigenvector of the largest eigenvalue of a symmetric 4x4
    matrix linear in H (Horn 1987), a proper rotation by construction. The translation maps
    the template mean onto the marker mean.

    Parameters
    ----------
    markers : ndarray, shape (N, 25, 3)
        Markers (m) in {W}, canonical order.
    template : ndarray, shape (5, 3)
        ``PALM_LANDMARKS`` in {BH} (m), from identification.

    Returns
    -------
    bh2w : ndarray, shape (N, 4, 4)
        NaN where not valid.
    valid : ndarray of bool, shape (N,)

    """
    m = np.asarray(markers, dtype=float)
    template = np.asarray(template, dtype=float)
    n = len(m)
    bh0 = m[:, _PALM[0]]
    # Palm markers relative to BH0 (small numbers: H below loses nothing to the {W} offset).
    rel = m[:, _PALM] - bh0[:, None]                            # (N, 5, 3)
    valid = _cluster_valid(rel[:, 1], rel[:, 2])
    # Weights: 1 for a present marker, 0 for a missing one (a frame missing a BH marker is
    # invalid; its count is kept at least 1 only so that the fit stays finite).
    w = np.isfinite(rel).all(axis=-1)
    p = np.where(w[..., None], rel, 0.0)
    count = np.maximum(w.sum(axis=1), 1)[:, None]               # (N, 1)
    t_mean = w @ template / count                               # (N, 3)
    p_mean = p.sum(axis=1) / count
    t_centred = (template - t_mean[:, None]) * w[..., None]     # (N, 5, 3), 0 if missing
    H = t_centred.swapaxes(1, 2) @ (p - p_mean[:, None])        # (N, 3, 3): rows t, cols p
    _, vectors = np.linalg.eigh((H.reshape(n, 9) @ _H2N).reshape(n, 4, 4))
    q = vectors[:, :, 3]                                        # largest eigenvalue's
    out = ((q[:, :, None] * q[:, None, :]).reshape(n, 16) @ _QQ2T).reshape(n, 4, 4)
    out[:, 3, 3] = 1.0
    R = out[:, :3, :3]
    out[:, :3, 3] = bh0 + p_mean - (R @ t_mean[..., None])[..., 0]
    out[~valid] = np.nan
    return out, valid


def _cluster_valid(ex, ey):
    """
    Return the validity rules of ``frame_from_cluster`` for cluster edges (N, 3) each.

    Both edges longer than ``MIN_CLUSTER_EDGE`` and ``sin^2 > MIN_CLUSTER_SINE**2`` of the
    angle between them, i.e. ``(ex . ey)^2 < (1 - MIN_CLUSTER_SINE**2) |ex|^2 |ey|^2``
    (NaN compares False: a missing marker is invalid).
    """
    nx2 = (ex * ex).sum(axis=-1)
    ny2 = (ey * ey).sum(axis=-1)
    dot = (ex * ey).sum(axis=-1)
    return ((nx2 > MIN_CLUSTER_EDGE ** 2) & (ny2 > MIN_CLUSTER_EDGE ** 2)
            & (dot * dot < (1.0 - MIN_CLUSTER_SINE ** 2) * nx2 * ny2))


def bt_from_markers(markers):
    """Return the thumb cluster frame ``BT2P`` (N, 4, 4) in the frame of ``markers``."""
    m = np.asarray(markers, dtype=float)
    return frame_from_cluster(m[:, _BT[0]], m[:, _BT[1]], m[:, _BT[2]])


def mean_rotation(rotations):
    """Return the chordal mean (3, 3) of rotation matrices (N, 3, 3), ignoring NaN rows."""
    R = np.asarray(rotations, dtype=float)
    R = R[np.isfinite(R).all(axis=(1, 2))]
    if len(R) == 0:
        raise ValueError('rotations: no finite rotation to average')
    u, _, vt = np.linalg.svd(R.sum(axis=0))
    fix = np.diag([1.0, 1.0, np.sign(np.linalg.det(u @ vt))])
    return u @ fix @ vt


def frame_from_axes(x_dir, z_hint):
    """
    Return a rotation (3, 3) with x along ``x_dir`` and z the part of ``z_hint`` normal to x.

    Raises
    ------
    ValueError
        If ``x_dir`` is zero or parallel to ``z_hint``.

    """
    x = np.asarray(x_dir, dtype=float)
    nx = np.linalg.norm(x)
    if not np.isfinite(nx) or nx < 1e-9:
        raise ValueError(f'x_dir must be a non-zero finite vector, got {x_dir!r}')
    x = x / nx
    z = np.asarray(z_hint, dtype=float)
    z = z - (z @ x) * x
    nz = np.linalg.norm(z)
    if nz < 1e-6:
        raise ValueError('z_hint is parallel to x_dir: cannot build a frame')
    z = z / nz
    return np.column_stack([x, np.cross(z, x), z])
