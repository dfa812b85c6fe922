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


class CorRadii:
    """
    The radius constants of one CoR step, computed once for many ``cor_in_plane`` calls.

    Pass an instance as ``cor_in_plane``'s ``radius_marker`` (and no ``radius_bone``).

    Parameters
    ----------
    radius_marker, radius_bone : float or ndarray
        ``||h||`` and the bone length l (m), broadcastable to the rows (...) of the calls.

    Attributes
    ----------
    marker_sq : ndarray
        ``radius_marker ** 2`` (m^2).
    difference : ndarray
        ``radius_marker ** 2 - radius_bone ** 2`` (m^2).

    """

    __slots__ = ('marker_sq', 'difference')

    def __init__(self, radius_marker, radius_bone):
        radius_marker = np.asarray(radius_marker, dtype=float)
        radius_bone = np.asarray(radius_bone, dtype=float)
        self.marker_sq = radius_marker * radius_marker
        self.difference = self.marker_sq - radius_bone * radius_bone


def _volar_intersection(dist, sign, marker_sq, difference):
    """
    Intersect two circles in the frame of the line through their centres.

    The first circle, of radius r_a, is about 0, the second, of radius r_b, about a centre at
    distance ``dist`` (any shape) whose x coordinate has the sign of ``sign``.

    Parameters
    ----------
    dist, sign : ndarray, shape (...)
        Distance between the centres (m) and the second centre's x (its sign is used).
    marker_sq, difference : ndarray, broadcastable to (...)
        ``r_a^2`` and ``r_a^2 - r_b^2`` (m^2).

    Returns
    -------
    along, across : ndarray, shape (...)
        The volar intersection is ``along * u + across * perp(u)`` (m), with u the unit
        vector to the second centre and ``perp(u) = (-u_y, u_x)``. ``across`` carries the
        sign of u_x, which makes that point the one with the larger y (the two intersections
        differ in y by ``2 |across| u_x``).
    gap : ndarray, shape (...)
        How far the circles miss (m), 0 where they meet (and where a value is NaN); where
        they miss the point is the nearest tangency, ``across = 0``.

    """
    along = (difference / dist + dist) * 0.5    # (r_a^2 - r_b^2 + dist^2) / (2 dist)
    across_sq = marker_sq - along * along       # negative where the circles miss
    # fmax ignores NaN: a NaN row gets a zero gap (and NaN points).
    gap = np.sqrt(np.fmax(-across_sq, 0.0))
    across = np.copysign(np.sqrt(np.fmax(across_sq, 0.0)), sign)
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
    radii = CorRadii(radius_a, radius_b)
    with np.errstate(invalid='ignore', divide='ignore'):
        dist = np.hypot(bx, by)
        along, across, gap = _volar_intersection(dist, bx, radii.marker_sq, radii.difference)
        along = along / dist
        across = across / dist
        return np.stack([bx * along - by * across, by * along + bx * across], axis=-1), gap


def cor_in_plane(next_point, plane, origin, radius_marker, radius_bone=None):
    """
    Return one CoR per row: a circle intersection in a given plane.

    The CoR is the volar point at ``radius_marker`` from ``origin`` and ``radius_bone`` from
    ``next_point``, in the plane through ``origin`` spanned by the rows of ``plane``.

    Parameters
    ----------
    next_point, origin : ndarray, shape (..., 3)
        The next CoR (m; distally or proximally, by the pass order) and the marker (m).
    plane : ndarray, shape (..., 2, 3)
        Unit in-plane axes x and y (+y volar), orthonormal.
    radius_marker, radius_bone : float or ndarray broadcastable to (...)
        ``||h||`` and the bone length l (m). Or ``radius_marker`` a ``CorRadii`` of both and
        ``radius_bone`` None.

    Returns
    -------
    cor : ndarray, shape (..., 3)
        The CoR (m), in the frame of the inputs.
    gap : ndarray, shape (...)
        How far the circles miss (m; 0 where they meet).

    """
    radii = radius_marker if radius_bone is None else CorRadii(radius_marker, radius_bone)
    plane = np.asarray(plane, dtype=float)
    origin = np.asarray(origin, dtype=float)
    x_axis, y_axis = plane[..., 0, :], plane[..., 1, :]
    d = np.asarray(next_point, dtype=float) - origin
    # The next point in plane coordinates (bx, by), relative to the marker.
    bx = (x_axis * d).sum(axis=-1)
    by = (y_axis * d).sum(axis=-1)
    dist = np.sqrt(bx * bx + by * by)
    along, across, gap = _volar_intersection(dist, bx, radii.marker_sq, radii.difference)
    along = along / dist
    across = across / dist
    wx = bx * along - by * across               # (wx, wy) = along u + across perp(u)
    wy = by * along + bx * across
    cor = origin + wx[..., None] * x_axis + wy[..., None] * y_axis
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
                    cors[:, k + 1], planes[:, k],
                    flexion_frames[:, k, :3, 3], offsets[k], bone_lengths[k])
    return cors, gap
