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

import threading

import numpy as np

_ZERO = np.zeros(())
_HALF = np.full((), 0.5)

#: From this many rows on, ``cor_in_plane`` works per coordinate: the stacked 2x3 matrix
#: products it uses for fewer rows (fewest numpy calls) cost per matrix, which dominates
#: large batches.
_BATCH_ROWS = 256

#: Scratch arrays of the small-batch path of ``cor_in_plane``, by argument shapes and thread
#: (one set per thread, so that threads do not share scratch memory).
_WORKSPACES = {}
_MAX_WORKSPACES = 64
_thread_id = threading.get_ident
_subtract, _add, _multiply, _divide = np.subtract, np.add, np.multiply, np.divide
_absolute, _sqrt, _fmax = np.absolute, np.sqrt, np.fmax
#: Stacked matrix-vector products (numpy >= 2.2; otherwise matmul on column/row views).
_MATVEC, _VECMAT = getattr(np, 'matvec', None), getattr(np, 'vecmat', None)


def _volar_intersection(dist, sign, marker_sq, difference):
    """
    Circle intersection in the frame of the centre line (the one implementation).

    The first circle, of radius r_a, is about 0, the second, of radius r_b, about a centre at
    distance ``dist`` (any shape) whose x coordinate has the sign of ``sign``;
    ``marker_sq = r_a^2`` and ``difference = r_a^2 - r_b^2``. Returns ``along``, ``across``
    and the gap (m): the volar intersection is ``(along * u + across * perp(u))`` with u the
    unit vector to the centre and ``perp(u) = (-u_y, u_x)``; ``across`` carries the sign of
    u_x, which makes that point the one with the larger y (the two intersections differ in y
    by ``2 |across| u_x``). The gap is how far the circles miss (the point is then the
    nearest tangency, ``across = 0``). The small-batch path of ``cor_in_plane`` does the same
    arithmetic, in the same order, on its scratch arrays.
    """
    along = difference / dist
    along += dist
    along *= _HALF                      # (ra^2 - rb^2 + dist^2) / (2 dist)
    across = marker_sq - along * along  # across^2, negative where the circles miss
    gap = -across
    # fmax ignores NaN, as the original where/clip pair did for the gap.
    np.fmax(gap, _ZERO, gap)
    np.sqrt(gap, gap)
    np.fmax(across, _ZERO, across)
    np.sqrt(across, across)
    np.copysign(across, sign, across)
    return along, across, gap


class CorRadii:
    """
    The radius constants of one CoR step, computed once for many ``cor_in_plane`` calls.

    Pass an instance as ``cor_in_plane``'s ``radius_marker`` (and no ``radius_bone``) to save
    the per-call squaring and broadcasting of the radii. The radii are taken as they are at
    construction: build a new instance when they change.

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

    __slots__ = ('marker_sq', 'difference', '_work')

    def __init__(self, radius_marker, radius_bone):
        radius_marker = np.asarray(radius_marker, dtype=float)
        radius_bone = np.asarray(radius_bone, dtype=float)
        self.marker_sq = radius_marker * radius_marker
        self.difference = self.marker_sq - radius_bone * radius_bone
        # The last call's argument shapes and thread, its scratch arrays and the constants
        # broadcast to its rows.
        self._work = (None, None)

    def __getstate__(self):
        """Return the constants only: the scratch views would not survive a copy."""
        return {'marker_sq': self.marker_sq, 'difference': self.difference}

    def __setstate__(self, state):
        """Restore the constants, with no scratch arrays (built again on first use)."""
        self.marker_sq = state['marker_sq']
        self.difference = state['difference']
        self._work = (None, None)

    def _work_for(self, key):
        """Return the scratch arrays and flattened constants for argument shapes ``key``."""
        work = _WORKSPACES.get(key)
        if work is None:
            work = _workspace(key)
        if work is not None and work is not _UNBATCHED:
            shape = work[0]
            if np.broadcast_shapes(shape, self.difference.shape, self.marker_sq.shape) != shape:
                work = None                 # radii with more rows: per coordinate
            else:
                work = work + (np.broadcast_to(self.difference, shape).flatten(),
                               np.broadcast_to(self.marker_sq, shape).flatten())
        self._work = (key, work)
        return work


_UNBATCHED = ()


def _workspace(key):
    """
    Build the scratch arrays of the small-batch path for argument shapes ``key[:3]``.

    Returns ``_UNBATCHED`` for one point and None for the per-coordinate path (many rows, no
    rows). All rows are flattened to one axis of n rows, where numpy's per-call cost is least;
    the complex views pair the values that the complex steps (square root, division) take as
    one number.
    """
    next_shape, origin_shape, plane_shape = key[:3]
    if len(plane_shape) == 2 and max(len(next_shape), len(origin_shape)) == 1:
        return _UNBATCHED
    d_shape = np.broadcast_shapes(next_shape, origin_shape)
    shape = np.broadcast_shapes(plane_shape[:-2], d_shape[:-1])
    n = int(np.prod(shape, dtype=int))
    if np.prod(d_shape, dtype=int) >= 3 * _BATCH_ROWS or n == 0:
        return None
    d = np.empty(d_shape)
    b = np.empty(shape + (2,))                  # plane coordinates (x, y) of d
    z = b.reshape(n, 2).view(np.complex128)[:, 0]
    dist_c = np.zeros(n, dtype=np.complex128)   # dist + 0i
    f = np.empty((n, 3))                        # e (then gap), sign (then across), along
    g = np.empty(n, dtype=np.complex128)
    w = g.view(np.float64).reshape(shape + (2,))[..., ::-1]     # (wx, wy) of conj(i w) = g
    product = np.empty(shape + (3,))
    if _MATVEC is None:
        project, d_arg, b_out = np.matmul, d[..., None], b[..., None]
        combine, w_arg, product_out = np.matmul, w[..., None, :], product[..., None, :]
    else:
        project, d_arg, b_out = _MATVEC, d, b
        combine, w_arg, product_out = _VECMAT, w, product
    work = (shape, d, project, d_arg, b_out, z, z.real, dist_c.real, dist_c, np.empty(n),
            f[:, 0], f[:, 1], f[:, 2], f[:, :2].view(np.complex128)[:, 0],
            f[:, 1:].view(np.complex128)[:, 0], f[:, 0].reshape(shape), g, combine, w_arg,
            product_out, product)
    for view, base in ((z, b), (work[13], f), (work[14], f), (work[15], f), (w, g)):
        assert np.shares_memory(view, base)
    if len(_WORKSPACES) >= _MAX_WORKSPACES:
        _WORKSPACES.clear()
    _WORKSPACES[key] = work
    return work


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
        along /= dist
        across /= dist
        return np.stack([bx * along - by * across, by * along + bx * across], axis=-1), gap


def cor_in_plane(next_point, plane, origin, radius_marker, radius_bone=None, out=None):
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
        ``||h||`` and the bone length l (m). Or ``radius_marker`` a ``CorRadii`` of both and
        ``radius_bone`` None (faster for repeated calls).
    out : tuple of (ndarray or None, ndarray or None), optional
        Arrays of shapes (..., 3) and (...) (any strides) to write ``cor`` and ``gap`` into;
        they are returned. They must not overlap ``next_point``, ``plane`` or ``origin``.

    Returns
    -------
    cor : ndarray, shape (..., 3)
    gap : ndarray, shape (...)

    """
    radii = radius_marker if radius_bone is None else CorRadii(radius_marker, radius_bone)
    try:
        key = (next_point.shape, origin.shape, plane.shape, _thread_id())
    except AttributeError:
        next_point, origin, plane = np.asarray(next_point), np.asarray(origin), np.asarray(plane)
        key = (next_point.shape, origin.shape, plane.shape, _thread_id())
    work_key, work = radii._work
    if work_key != key:
        work = radii._work_for(key)
    if not work:
        cor_out, gap_out = (None, None) if out is None else out
        if work is None:
            cor, gap = _cor_per_coordinate(next_point, plane, origin, radii)
        else:
            # One point: the in-place steps below need arrays, not numpy scalars.
            cor, gap = cor_in_plane(next_point[None], plane[None], origin[None], radii)
            cor, gap = cor[0], gap[0]
        return _write(cor, cor_out), _write(gap, gap_out)
    # Few rows: the same arithmetic as _volar_intersection, in the same order, on flattened
    # scratch arrays (fewest numpy calls, each on contiguous or 1-D operands). The plane
    # coordinates (x, y) of next_point - origin are one complex number z; the square root of
    # the complex e + (0 with the sign of x) i, with e = along^2 - r_a^2, is the gap where
    # e >= 0 and i times the signed ``across`` where e < 0. The CoR in plane coordinates is
    # w = z (along + i across) / |z|, got as conj(i w) = (across + i along) |z| / z.
    (shape, d, project, d_arg, b, z, bx, dist, dist_c, sq, e, sign, along, e_sign,
     across_along, gap_view, g, combine, w_arg, product_out, product, difference,
     marker_sq) = work
    _subtract(next_point, origin, d)
    project(plane, d_arg, b)
    _absolute(z, dist)
    _divide(difference, dist, along)
    _add(along, dist, along)
    _multiply(along, _HALF, along)
    _multiply(along, along, sq)
    _subtract(sq, marker_sq, e)
    _multiply(bx, _ZERO, sign)
    _sqrt(e_sign, e_sign)
    _divide(across_along, z, g)
    _multiply(g, dist_c, g)
    combine(w_arg, plane, product_out)
    # fmax ignores NaN (NaN rows get a zero gap, as in _volar_intersection); it also copies
    # the gap out of the scratch arrays.
    if out is None:
        return _add(product, origin), _fmax(e, _ZERO).reshape(shape)
    return _add(product, origin, out[0]), _fmax(gap_view, _ZERO, out[1])


def _write(value, out):
    """Return ``value``, copied into ``out`` unless that is None."""
    if out is None:
        return value
    out[...] = value
    return out


def _cor_per_coordinate(next_point, plane, origin, radii):
    """``cor_in_plane`` on (...) arrays per coordinate (many rows; any broadcasting)."""
    d = next_point - origin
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
    along, across, gap = _volar_intersection(dist, bx, radii.marker_sq, radii.difference)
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
