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
Inter-level mapping: centres of rotation from markers (paper section 2.2.2, Appendix 3).

Units: metres. Each CoR ``x_i = X_i - h_i`` is found in a 2-D plane through its marker X_i
as the intersection of two circles: radius ``||h_i||`` about the marker and radius ``l`` (a
bone length) about a neighbouring point on the chain. The paper works distal to proximal
(the neighbour is the next CoR distally, the fingertip for the last joint); the pipeline can
also work proximal to distal (the neighbour is the previous CoR), which is better conditioned
(see docs/method.md). This is what the paper's law-of-cosines construction (angles alpha,
beta and the 2x2 solve for e_h) computes; the intersection is solved directly, which needs no
matrix inverse and no arccos of a value that noise can push past 1.

Of the two intersections, the *volar* one is kept: the one with the larger y in a plane
frame whose x runs along the segment the marker rides and whose +y points volar. The marker
sits ||h|| dorsal of the CoR, normal to that segment, so the true CoR has y = +||h|| there and
its mirror image about the line through the two circle centres can only have a smaller y,
whatever the flexion.
"""

import numpy as np

_ZERO = np.zeros(())
_HALF = np.full((), 0.5)

#: From this many rows on, ``cor_in_plane`` works per coordinate: the stacked 2x3 matrix
#: products it uses for fewer rows (fewest numpy calls) cost per matrix, which dominates
#: large batches.
_BATCH_ROWS = 256


def _volar_intersection(dist, sign, radius_a, radius_b):
    """
    Circle intersection in the frame of the centre line (the one implementation).

    The first circle is about 0, the second about a centre at distance ``dist`` (any shape)
    whose x coordinate has the sign of ``sign``. Returns ``along``, ``across`` and the gap
    (m): the volar intersection is ``(along * u + across * perp(u))`` with u the unit vector
    to the centre and ``perp(u) = (-u_y, u_x)``; ``across`` carries the sign of u_x, which
    makes that point the one with the larger y (the two intersections differ in y by
    ``2 |across| u_x``). The gap is how far the circles miss (the point is then the nearest
    tangency, ``across = 0``).
    """
    ra2 = radius_a * radius_a
    along = (ra2 - radius_b * radius_b) / dist
    along += dist
    along *= _HALF                      # (ra^2 - rb^2 + dist^2) / (2 dist)
    across = ra2 - along * along        # across^2, negative where the circles miss
    gap = -across
    # fmax ignores NaN, as the original where/clip pair did for the gap.
    np.fmax(gap, _ZERO, gap)
    np.sqrt(gap, gap)
    np.fmax(across, _ZERO, across)
    np.sqrt(across, across)
    np.copysign(across, sign, across)
    return along, across, gap


def circle_intersection_volar(centre_b, radius_a, radius_b):
    """
    Intersect a circle about the origin with a circle about ``centre_b``, volar side.

    Works in a plane whose x runs along the segment the marker (at the origin) rides and
    whose +y points volar: of the two intersections, the one with the larger y is returned.

    Parameters
    ----------
    centre_b : ndarray, shape (N, 2)
        Second circle's centre (m), in the plane's coordinates.
    radius_a, radius_b : float or ndarray, shape (N,)
        Radii (m) about the origin and about ``centre_b``.

    Returns
    -------
    point : ndarray, shape (N, 2)
        The intersection (m).
    gap : ndarray, shape (N,)
        How far (m) the circles are from touching where they do not intersect (0 where they
        do). The point returned there is the nearest point of tangency.

    """
    b = np.asarray(centre_b, dtype=float)
    bx, by = b[:, 0], b[:, 1]
    with np.errstate(invalid='ignore', divide='ignore'):
        dist = np.hypot(bx, by)
        along, across, gap = _volar_intersection(dist, bx, radius_a, radius_b)
        along /= dist
        across /= dist
        return np.stack([bx * along - by * across, by * along + bx * across], axis=-1), gap


def cor_in_plane(next_point, plane, origin, radius_marker, radius_bone):
    """
    Return one CoR per row: a circle intersection in a given plane.

    The CoR is the volar point at ``radius_marker`` from ``origin`` and ``radius_bone`` from
    ``next_point``, in the plane through ``origin`` spanned by the rows of ``plane``.

    Parameters
    ----------
    next_point, origin : ndarray, shape (..., 3)
        The next CoR distally (m) and the marker (m).
    plane : ndarray, shape (..., 2, 3)
        Unit in-plane axes x and y (+y volar), orthonormal.
    radius_marker, radius_bone : float or ndarray broadcastable to (...)
        ``||h||`` and the bone length l (m).

    Returns
    -------
    cor : ndarray, shape (..., 3)
    gap : ndarray, shape (...)

    """
    d = next_point - origin
    if np.ndim(d) == 1 and np.ndim(plane) == 2:
        # One point: the in-place steps below need arrays, not numpy scalars.
        cor, gap = cor_in_plane(next_point[None], plane[None], origin[None],
                                radius_marker, radius_bone)
        return cor[0], gap[0]
    if d.size < 3 * _BATCH_ROWS:
        # Plane coordinates (x, y) as one complex number z (a contiguous float-pair view):
        # the point is z * (along + i across) / |z|, back in 3-D as (x, y) @ plane.
        b = plane @ d[..., None]
        z = b[..., 0].view(np.complex128)[..., 0]
        dist = abs(z)
        along, across, gap = _volar_intersection(dist, z.real, radius_marker, radius_bone)
        w = np.empty_like(z)
        np.divide(along, dist, w.real)
        np.divide(across, dist, w.imag)
        w *= z
        cor = (w[..., None, None].view(np.float64) @ plane)[..., 0, :]
        cor += origin
        return cor, gap
    # Per coordinate: the same arithmetic on (...) arrays.
    d0, d1, d2 = d[..., 0], d[..., 1], d[..., 2]
    px, py = plane[..., 0, :], plane[..., 1, :]
    bx = px[..., 0] * d0
    bx += px[..., 1] * d1
    bx += px[..., 2] * d2
    by = py[..., 0] * d0
    by += py[..., 1] * d1
    by += py[..., 2] * d2
    dist = bx * bx
    dist += by * by
    np.sqrt(dist, dist)
    along, across, gap = _volar_intersection(dist, bx, radius_marker, radius_bone)
    along /= dist
    across /= dist
    wx = bx * along                     # (wx, wy) = (along u + across perp(u)), u = b / dist
    wx -= by * across
    wy = by * along
    wy += bx * across
    cor = np.empty(np.broadcast_shapes(wx.shape + (3,), np.shape(origin)))
    for k in range(3):
        c = cor[..., k]
        np.multiply(wx, px[..., k], c)
        c += wy * py[..., k]
        c += origin[..., k]
    return cor, gap


def cors_from_markers(points, flexion_frames, has_cor, offsets, bone_lengths):
    """
    Return the skeletal chain points (CoRs) of one digit from its surface chain.

    Parameters
    ----------
    points : ndarray, shape (N, n + 1, 3)
        Surface chain points P0 ... Pn (m) in the digit's surface base frame: markers, and
        for ring/little a marker-less P0 (the CMC joint). Pn is the fingertip.
    flexion_frames : ndarray, shape (N, n, 4, 4)
        Flexion frame at each surface point (from ``chain_inverse``): x-y is the joint's
        flexion plane, +y volar, origin at the marker.
    has_cor : sequence of bool, shape (n,)
        Whether point k carries a marker whose CoR is estimated.
    offsets : sequence of float, shape (n,)
        ``||h_k||`` (m); ignored where ``has_cor`` is False.
    bone_lengths : sequence of float, shape (n,)
        Bone length l_k from point k to point k + 1 (m).

    Returns
    -------
    cors : ndarray, shape (N, n + 1, 3)
        Skeletal chain points in the same frame: CoRs where ``has_cor``, the surface point
        elsewhere (marker-less base, fingertip).
    gap : ndarray, shape (N, n)
        Per joint, how far (m) the two circles miss each other (0 when they intersect; a
        large gap means wrong offsets, bone lengths or labels).

    """
    cors = np.array(points, dtype=float, copy=True)
    n = cors.shape[1] - 1
    gap = np.zeros((cors.shape[0], n))
    planes = np.swapaxes(flexion_frames[..., :3, :2], -1, -2)
    with np.errstate(invalid='ignore', divide='ignore'):
        for k in range(n - 1, -1, -1):
            if has_cor[k]:
                cors[:, k], gap[:, k] = cor_in_plane(
                    cors[:, k + 1], np.ascontiguousarray(planes[:, k]),
                    flexion_frames[:, k, :3, 3], offsets[k], bone_lengths[k])
    return cors, gap
