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


def _volar_intersection(centre, radius_a, radius_b):
    """
    Circle intersection on complex plane coordinates (the one implementation).

    ``centre`` (complex, any shape) is the second circle's centre; the first is about 0.
    Returns the volar intersection (complex: the one with the larger imaginary part, i.e.
    larger y) and the gap (m) where the circles miss (the point is then the nearest
    tangency). Written with complex numbers so that the rotation onto the centre's direction,
    ``u * (along +/- i across)``, is one product.
    """
    dist = np.abs(centre)
    along = (radius_a * radius_a - radius_b * radius_b + dist * dist) / (2.0 * dist)
    across2 = radius_a * radius_a - along * along
    # fmax ignores NaN, as the original where/clip pair did for the gap.
    gap = np.sqrt(np.fmax(-across2, 0.0))
    across = np.sqrt(np.fmax(across2, 0.0))
    u = centre / dist
    # u * (along + i across) and u * (along - i across) differ in y by 2 across Re(u): keep
    # the one with the larger y.
    return u * (along + 1j * np.copysign(across, u.real)), gap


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
    with np.errstate(invalid='ignore', divide='ignore'):
        w, gap = _volar_intersection(b[:, 0] + 1j * b[:, 1], radius_a, radius_b)
    return np.stack([w.real, w.imag], axis=-1), gap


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
    # Plane coordinates (x, y) as one complex number: a contiguous (..., 2) float view.
    b = (plane @ (next_point - origin)[..., None])[..., 0]
    w, gap = _volar_intersection(b.view(np.complex128)[..., 0], radius_marker, radius_bone)
    xy = w[..., None].view(np.float64)
    return origin + (xy[..., None, :] @ plane)[..., 0, :], gap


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
