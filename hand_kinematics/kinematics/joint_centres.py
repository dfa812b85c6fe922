# Copyright 2026 hand_kinematics contributors
# SPDX-License-Identifier: Apache-2.0
"""Inter-level mapping: centres of rotation from markers (paper section 2.2.2, Appendix 3).

Units: metres. Each CoR ``x_i = X_i - h_i`` is found in its joint's 2-D flexion plane,
distal to proximal: it is the point at distance ``||h_i||`` from its marker X_i and at
distance ``l`` (the bone length) from the next CoR distally (the fingertip for the last
joint), on the volar side. That is the intersection of two circles, which is what the paper's
law-of-cosines construction (angles alpha, beta and the 2x2 solve for e_h) computes; this
module solves the intersection directly, which needs no matrix inverse and no arccos of a
value that noise can push past 1.
"""

import numpy as np

from hand_kinematics.kinematics.dh import invert_transform, transform_points


def circle_intersection_volar(centre_b, radius_a, radius_b):
    """Intersect a circle about the origin with a circle about ``centre_b``, volar side.

    Works in a flexion plane whose +y axis points volar: of the two intersections, the one
    counter-clockwise of the direction origin -> ``centre_b`` is returned.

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
    dist = np.hypot(b[:, 0], b[:, 1])
    with np.errstate(invalid='ignore', divide='ignore'):
        u = b / dist[:, None]
        along = (radius_a ** 2 - radius_b ** 2 + dist ** 2) / (2.0 * dist)
        across2 = radius_a ** 2 - along ** 2
    gap = np.where(across2 < 0, np.sqrt(np.abs(across2)), 0.0)
    across = np.sqrt(np.clip(across2, 0.0, None))
    perp = np.stack([-u[:, 1], u[:, 0]], axis=-1)
    return along[:, None] * u + across[:, None] * perp, gap


def cors_from_markers(points, flexion_frames, has_cor, offsets, bone_lengths):
    """Return the skeletal chain points (CoRs) of one digit from its surface chain.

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
    for k in range(n - 1, -1, -1):
        if not has_cor[k]:
            continue
        F = flexion_frames[:, k]
        b = transform_points(invert_transform(F), cors[:, k + 1])
        p2, gap[:, k] = circle_intersection_volar(b[:, :2], offsets[k], bone_lengths[k])
        local = np.concatenate([p2, np.zeros((len(p2), 1))], axis=-1)
        cors[:, k] = transform_points(F, local)
    return cors, gap
