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

import math

from hand_kinematics.model.names import landmark_index
import numpy as np
from scipy.linalg import lapack

#: Smallest cluster edge (m) and smallest sine of the angle between the cluster's two edges
#: for which a frame is accepted; below them the cluster is degenerate.
MIN_CLUSTER_EDGE = 0.005
MIN_CLUSTER_SINE = 0.2

SIDE_REFLECTION = {'right': np.diag([1.0, 1.0, 1.0]), 'left': np.diag([1.0, 1.0, -1.0])}

_BH = tuple(landmark_index(n) for n in ('BH0', 'BHx', 'BHy'))
_BT = tuple(landmark_index(n) for n in ('BT0', 'BTx', 'BTy'))


def cross3(a, b):
    """Return ``a x b`` for (..., 3) arrays (``np.cross`` without its per-call set-up cost)."""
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

_ONE = np.ones(())
#: The validity rules of ``frame_from_cluster`` on the Gram matrix of the two cluster edges:
#: squared edges above ``MIN_CLUSTER_EDGE**2``, and ``sin^2 > MIN_CLUSTER_SINE**2``, i.e.
#: ``(ex . ey)^2 < (1 - MIN_CLUSTER_SINE**2) |ex|^2 |ey|^2``.
_MIN_EDGE2 = np.full((), MIN_CLUSTER_EDGE ** 2)
_MAX_COS2 = np.full((), 1.0 - MIN_CLUSTER_SINE ** 2)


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

    The rotation is the least-squares proper rotation: Kabsch's ``V diag(1, 1, d) U^T`` of
    the cross-covariance ``H = U S V^T`` with the reflection fix ``d = det(V U^T)``. It is
    computed as Horn's unit quaternion (the eigenvector of the largest eigenvalue of a
    symmetric 4x4 matrix linear in H), which is that rotation, a proper one by construction,
    for one small symmetric eigensolve instead of an SVD and a determinant. A batch runs
    vectorised (``np.linalg.eigh``); a single frame takes a lean path of few numpy calls
    (``_bh_from_palm_one``: maps derived once per template, LAPACK's ``dsyev`` through
    ``scipy.linalg.lapack`` without numpy.linalg's wrapper). Both give the same frames to
    rounding and the same validity.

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
    if m.shape[0] == 1:
        return _bh_from_palm_one(m[0], _palm_constants(template))
    return _bh_from_palm_batch(m, template)


def _bh_from_palm_batch(m, template):
    """Return ``bh_from_palm`` of float markers (N, 25, 3), vectorised over the frames."""
    n = len(m)
    # Palm markers relative to BH0 (small numbers: H below loses nothing to the {W} offset).
    rel = np.take(m, _PALM, axis=1)
    rel -= m[:, _PALM[0]:_PALM[0] + 1]
    edges = rel[:, 1:3]                                 # BHx - BH0, BHy - BH0
    gram = edges @ edges.swapaxes(1, 2)
    nx2 = gram[:, 0, 0]
    ny2 = gram[:, 1, 1]
    dot = gram[:, 0, 1]
    valid = np.minimum(nx2, ny2) > _MIN_EDGE2          # False where a marker is missing
    limit = nx2 * ny2
    limit *= _MAX_COS2
    valid &= dot * dot < limit
    # Weighted sums in one product: rows [t; 1] of the template against columns [w p, w],
    # w = 1 for a present marker (a missing one is zero); BH0 always counts, so count >= 1.
    finite = np.isfinite(rel)
    w = finite[..., 0] & finite[..., 1] & finite[..., 2]
    p1 = np.zeros((n, 5, 4))
    np.copyto(p1[..., :3], rel, where=w[..., None])
    p1[..., 3] = w
    p1[:, 0, 3] = _ONE
    t1 = np.empty((4, 5))
    t1[:3] = template.T
    t1[3] = _ONE
    sums = t1 @ p1                # [[sum w t p^T, sum w t], [sum w p^T, count]]
    count = sums[:, 3:, 3:]
    t_sum = sums[:, :3, 3:]
    p_sum = sums[:, 3:, :3]
    # count * H = count * sum w t p^T - (sum w t)(sum w p)^T: same rotation as H.
    H = sums[:, :3, :3] * count
    H -= t_sum * p_sum
    _, vec = np.linalg.eigh((H.reshape(n, 9) @ _H2N).reshape(n, 4, 4))
    q = vec[:, :, 3]
    out = ((q[:, :, None] * q[:, None, :]).reshape(n, 16) @ _QQ2T).reshape(n, 4, 4)
    out[:, 3, 3] = _ONE
    # Translation p_mean - R t_mean, back from BH0-relative coordinates.
    t = p_sum - t_sum.swapaxes(1, 2) @ out[:, :3, :3].swapaxes(1, 2)
    t /= count
    t += m[:, _PALM[0]:_PALM[0] + 1]
    out[:, :3, 3] = t[:, 0]
    if np.count_nonzero(valid) < n:
        out[~valid] = np.nan
    return out, valid


#: Template-derived constants of the single-frame fit, by template bytes (see
#: ``_palm_constants``); a calibration has one template, so this stays tiny.
_PALM_CONSTANTS = {}
_PALM_CONSTANTS_MAX = 8
_NAN_FRAME = np.full((1, 4, 4), np.nan)
_MIN_EDGE2_F = float(_MIN_EDGE2)
_MAX_COS2_F = float(_MAX_COS2)
_VALID_ONE = np.ones(1, dtype=bool)
_INVALID_ONE = np.zeros(1, dtype=bool)


def _palm_constants(template):
    """
    Return the linear maps of the single-frame fit for each set of present MCP markers.

    The fit's input is x, the palm markers with BH0 absolute and the others relative to BH0
    (missing ones zeroed). With the weights w (1 for the BH cluster and each present MCP
    marker, else 0), count = sum w and the weighted template mean ``t_mean``, the
    cross-covariance is ``H = sum w (t - t_mean) (x - x_BH0)^T`` (the BH0 offset cancels:
    the centred weighted template sums to zero), and the translation is
    ``x_BH0 + sum w (x - x_BH0) / count - R t_mean``. So ``x.ravel() @ linear`` (15 -> 32)
    gives Horn's matrix N (16) and the translation's marker part (16, in the slots of the
    4x4 output), and ``q @ (q @ quadratic).reshape(4, 16)`` the rotation and ``-R t_mean``
    from the quaternion q (the 4x4 output but its (3, 3) element, which is 1).

    Parameters
    ----------
    template : ndarray of float, shape (5, 3)
        ``PALM_LANDMARKS`` in {BH} (m).

    Returns
    -------
    constants : dict
        ``(linear (15, 32), quadratic (4, 64))`` keyed on ``(MCP2 present, MCP3 present)``.

    """
    key = template.tobytes()
    constants = _PALM_CONSTANTS.get(key)
    if constants is not None:
        return constants
    h2n = _H2N.reshape(3, 3, 16)
    qq2r = _QQ2T.reshape(16, 4, 4)[:, :3, :3]
    axes = np.arange(3)
    constants = {}
    for mcp2 in (False, True):
        for mcp3 in (False, True):
            w = np.array([1.0, 1.0, 1.0, mcp2, mcp3])
            count = w.sum()
            t_mean = w @ template / count
            centred = (template - t_mean) * w[:, None]
            linear = np.zeros((5, 3, 2, 4, 4))
            linear[1:, :, 0] = np.einsum('ka,abj->kbj', centred[1:], h2n).reshape(4, 3, 4, 4)
            linear[0, axes, 1, axes, 3] = 1.0
            linear[1:, axes, 1, axes, 3] = (w[1:] / count)[:, None]
            quadratic = np.zeros((16, 4, 4))
            quadratic[:, :3, :3] = qq2r
            quadratic[:, :3, 3] = -qq2r @ t_mean
            constants[mcp2, mcp3] = (linear.reshape(15, 32), quadratic.reshape(4, 64))
    if len(_PALM_CONSTANTS) >= _PALM_CONSTANTS_MAX:
        _PALM_CONSTANTS.clear()
    _PALM_CONSTANTS[key] = constants
    return constants


def _bh_from_palm_one(m, constants):
    """Return ``bh_from_palm`` of one frame's float markers (25, 3) in few numpy calls."""
    x = m.take(_PALM, axis=0)
    rel = x[1:]
    rel -= x[0]                                     # BH0 absolute, the others relative to it
    _, (ax, ay, az), (bx, by, bz), mcp2, mcp3 = x.tolist()
    # The validity rules of the batch code (NaN compares False: a missing marker is invalid).
    nx2 = ax * ax + ay * ay + az * az
    ny2 = bx * bx + by * by + bz * bz
    dot = ax * bx + ay * by + az * bz
    if not (nx2 > _MIN_EDGE2_F and ny2 > _MIN_EDGE2_F and dot * dot < nx2 * ny2 * _MAX_COS2_F):
        return _NAN_FRAME.copy(), _INVALID_ONE.copy()
    has2 = math.isfinite(mcp2[0]) and math.isfinite(mcp2[1]) and math.isfinite(mcp2[2])
    has3 = math.isfinite(mcp3[0]) and math.isfinite(mcp3[1]) and math.isfinite(mcp3[2])
    if not (has2 and has3):
        x[3:][[not has2, not has3]] = 0.0          # zero coefficients, but 0 * NaN is NaN
    linear, quadratic = constants[has2, has3]
    v = x.reshape(15) @ linear
    _, vec, info = lapack.dsyev(v[:16].reshape(4, 4))
    if info:
        raise np.linalg.LinAlgError('Eigenvalues did not converge')
    q = vec[:, 3]
    out = q @ (q @ quadratic).reshape(4, 16)
    out += v[16:]
    out[15] = 1.0
    return out.reshape(1, 4, 4), _VALID_ONE.copy()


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
