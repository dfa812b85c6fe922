# Copyright 2026 hand_kinematics contributors
# SPDX-License-Identifier: Apache-2.0
"""Markers -> {BH} -> surface angles Q -> CoRs x -> skeletal angles q -> validation X-hat.

One object, ``HandPipeline``, maps marker frames to everything the package publishes. The
same code serves one frame and many (batch-first arrays). Units: metres and radians.

The validation path (paper Figure 3) is not circular: X-hat is computed from q and the
calibrated constant-parameter model only (constant base frames and bone lengths, the fitted
``d_k(q_k)``, the constant marker offset vectors h identified in S1), never from the inverse
pass's intermediate values.
"""

from dataclasses import dataclass

import numpy as np

from hand_kinematics.kinematics.dh import chain_forward, chain_inverse, LAYOUTS
from hand_kinematics.kinematics.frames import bh_from_markers, SIDE_REFLECTION
from hand_kinematics.kinematics.joint_centres import cors_from_markers
from hand_kinematics.model.names import (
    CORS, DIGIT_CHAINS, DIGITS, JOINTS, LANDMARKS, landmark_index)

#: A BH cluster edge longer than this (m) means the data are not in metres.
MAX_PLAUSIBLE_CLUSTER_EDGE = 0.5


@dataclass
class DigitIndex:
    """Precomputed index bookkeeping of one digit (names to array positions)."""

    digit: str
    joint_slice: slice
    marker_idx: tuple       # landmark index of each chain point, -1 where none
    cor_slots: tuple        # chain point -> CoR index in CORS, -1 where none
    has_cor: tuple
    needed: tuple           # landmark indices the digit needs every frame


def _digit_index(digit):
    chain = DIGIT_CHAINS[digit]
    start = JOINTS.index(chain.joint_names[0])
    marker_idx = tuple(-1 if m is None else landmark_index(m) for m in chain.markers)
    cor_slots = tuple(-1 if c is None else CORS.index(c) for c in chain.cor_names)
    return DigitIndex(digit, slice(start, start + len(chain.joint_names)), marker_idx,
                      cor_slots, tuple(c >= 0 for c in cor_slots),
                      tuple(i for i in marker_idx if i >= 0))


DIGIT_INDEX = {d: _digit_index(d) for d in DIGITS}

#: Landmarks the model reconstructs (X-hat): every chain marker (BT0 included).
RECONSTRUCTED = tuple(LANDMARKS[i] for d in DIGITS for i in DIGIT_INDEX[d].marker_idx
                      if i >= 0)


def check_marker_units(markers):
    """Raise ``ValueError`` if marker data look like millimetres given as metres.

    Parameters
    ----------
    markers : ndarray, shape (N, 25, 3)
    """
    m = np.asarray(markers, dtype=float)
    edge = np.linalg.norm(m[:, landmark_index('BHx')] - m[:, landmark_index('BH0')], axis=-1)
    edge = edge[np.isfinite(edge)]
    if len(edge) and np.median(edge) > MAX_PLAUSIBLE_CLUSTER_EDGE:
        raise ValueError(
            f'markers: the BH cluster edge BH0-BHx is {np.median(edge):.1f} "m"; the data '
            'look like millimetres given as metres (scale them by 0.001)')


def to_bh(markers, bh2w, side):
    """Return markers in right-hand-normalised {BH} coordinates, shape (N, 25, 3)."""
    R = bh2w[:, :3, :3]
    local = np.einsum('nji,nkj->nki', R, markers - bh2w[:, None, :3, 3])
    return local @ SIDE_REFLECTION[side]


def from_bh(points, bh2w, side):
    """Map right-hand-normalised {BH} points (N, K, 3) back to {W}."""
    real = points @ SIDE_REFLECTION[side]
    return np.einsum('nij,nkj->nki', bh2w[:, :3, :3], real) + bh2w[:, None, :3, 3]


def segment_rotations(digit, base_rotation, joint_frames):
    """Rotation of the segment each chain point's marker rides, shape (N, n, 3, 3).

    A finger marker sits on the head of the bone proximal to its joint (point k rides the
    segment of joint k - 1, and the MCP marker of index/middle rides the metacarpal, i.e. the
    base frame); the thumb's BT0 rides the thumb metacarpal (distal to the CMC joint).
    """
    n = joint_frames.shape[1]
    out = np.empty(joint_frames.shape[:2] + (3, 3))
    for k in range(n):
        if k == 0:
            out[:, 0] = joint_frames[:, 0, :3, :3] if digit == 'thumb' else np.eye(3)
        else:
            out[:, k] = joint_frames[:, k - 1, :3, :3]
    return base_rotation @ out


def _poly(coeffs, x):
    out = np.zeros_like(x)
    for c in coeffs:
        out = out * x + c
    return out


def surface_pass(X_bh, digit, dc, offsets):
    """Surface inverse and CoRs of one digit.

    Parameters
    ----------
    X_bh : ndarray, shape (N, 25, 3)
        Markers in right-hand-normalised {BH}.
    digit : str
    dc : DigitCalibration or similar
        Needs ``surface_base``, ``surface_theta_offset``, ``bone_lengths``.
    offsets : sequence of float, shape (n,)
        ``||h||`` per chain point (NaN where no marker).

    Returns
    -------
    dict with ``Q`` (N, ndof), ``L``, ``D`` (N, n), ``cors`` (N, n + 1, 3) in {BH},
    ``gap`` (N, n), ``points`` (N, n + 1, 3) surface points in {BH}.
    """
    idx = DIGIT_INDEX[digit]
    n_frames = X_bh.shape[0]
    points = np.empty((n_frames, len(idx.marker_idx), 3))
    for k, i in enumerate(idx.marker_idx):
        points[:, k] = X_bh[:, i] if i >= 0 else dc.surface_base[:3, 3]
    R = dc.surface_base[:3, :3]
    origin = points[:, :1]
    local = (points - origin) @ R
    Q, L, D, flex_frames, _ = chain_inverse(local, LAYOUTS[digit], dc.surface_theta_offset)
    cors_local, gap = cors_from_markers(local, flex_frames, idx.has_cor, offsets,
                                        dc.bone_lengths)
    return {'Q': Q, 'L': L, 'D': D, 'gap': gap, 'points': points,
            'cors': cors_local @ R.T + origin}


def skeletal_pass(cors_bh, digit, dc, locked=()):
    """Skeletal inverse of one digit; CoR chain in {BH} -> q, measured d, joint frames."""
    R = dc.skeletal_base[:3, :3]
    if digit in ('ring', 'little'):
        origin = dc.skeletal_base[:3, 3]
    else:
        origin = cors_bh[:, :1]
    local = (cors_bh - origin) @ R
    q, lengths, d, flex_frames, joint_frames = chain_inverse(
        local, LAYOUTS[digit], dc.skeletal_theta_offset, locked)
    return {'q': q, 'l': lengths, 'd': d, 'joint_frames': joint_frames,
            'flexion_axes': R @ flex_frames[..., :3, 2:3]}


def refine_cors(surface, skeletal, digit, dc, offsets):
    """Recompute a digit's CoRs in flexion planes normal to the skeletal flexion axes.

    The first pass finds each CoR in the *surface* flexion plane of its joint, whose normal
    is tilted against the bone's flexion axis wherever the marker line is not parallel to
    the bone (the ring/little CMC-MCP link most: the MCP marker sits ||h|| dorsal of a short
    lever). With the flexion axes of the skeletal pass, the plane through the marker normal to
    the axis contains the true CoR and the next CoR distally, so the same circle intersection
    is exact there. One refinement is usually enough (the error is second order).

    Returns
    -------
    cors : ndarray, shape (N, n + 1, 3)
        Refined skeletal chain points in {BH}.
    gap : ndarray, shape (N, n)
    """
    idx = DIGIT_INDEX[digit]
    points = surface['points']
    axes = skeletal['flexion_axes'][..., 0]  # (N, n, 3)
    n_frames, n = axes.shape[:2]
    frames = np.zeros((n_frames, n, 4, 4))
    prev = surface['cors'][:, :-1]
    nxt = surface['cors'][:, 1:]
    for k in range(n):
        z = axes[:, k]
        x = nxt[:, k] - prev[:, k]
        x = x - np.sum(x * z, axis=-1, keepdims=True) * z
        x /= np.linalg.norm(x, axis=-1, keepdims=True)
        frames[:, k, :3, 0] = x
        frames[:, k, :3, 1] = np.cross(z, x)
        frames[:, k, :3, 2] = z
        frames[:, k, :3, 3] = points[:, k]
        frames[:, k, 3, 3] = 1.0
    return cors_from_markers(points, frames, idx.has_cor, offsets, dc.bone_lengths)


def forward_model(q, digit, dc):
    """Validation path of one digit: q -> x-hat -> X-hat with the calibrated model only.

    Returns
    -------
    cors_hat : ndarray, shape (N, n + 1, 3)
        Model chain points in {BH}.
    markers_hat : ndarray, shape (N, n + 1, 3)
        Model markers in {BH} (the tip marker is the skeletal end point; NaN where a point
        has no marker).
    joint_frames : ndarray, shape (N, n, 4, 4)
        Model joint frames in {BH}.
    """
    layout = LAYOUTS[digit]
    n = len(layout.dofs)
    d = np.zeros((q.shape[0], n))
    row = 0
    for k, dof in enumerate(layout.dofs):
        if dof == 1:
            d[:, k] = _poly(dc.d_poly[k], q[:, row])
        row += dof
    pts, frames = chain_forward(q, dc.bone_lengths, d, layout, dc.skeletal_theta_offset)
    R = dc.skeletal_base[:3, :3]
    o = dc.skeletal_base[:3, 3]
    seg = segment_rotations(digit, R, frames)
    cors_hat = pts @ R.T + o
    h = np.einsum('nkij,kj->nki', seg, np.nan_to_num(dc.marker_offsets))
    h[:, np.isnan(dc.marker_offsets).all(axis=1)] = np.nan
    markers_hat = cors_hat.copy()
    markers_hat[:, :-1] += h
    world_frames = frames.copy()
    world_frames[..., :3, :3] = R @ frames[..., :3, :3]
    world_frames[..., :3, 3] = frames[..., :3, 3] @ R.T + o
    return cors_hat, markers_hat, world_frames


def model_forward(calibration, q):
    """Skeletal forward kinematics of the calibrated model in the real {BH}.

    Parameters
    ----------
    calibration : Calibration
    q : ndarray, shape (N, 26) or (26,)
        Joint angles (rad), ``JOINTS`` order.

    Returns
    -------
    cors : ndarray, shape (N, 15, 3)
        Model CoRs (m) in {BH}, ``CORS`` order.
    tips : ndarray, shape (N, 5, 3)
        Model fingertips (m) in {BH}, ``DIGITS`` order.
    cor2bh : ndarray, shape (N, 15, 4, 4)
        Model joint frame at each CoR in {BH} (x along the distal bone, z the flexion axis).
    markers : ndarray, shape (N, 25, 3)
        Model markers X-hat (m) in {BH}; NaN for the cluster markers, which are not modelled.
    """
    q = np.atleast_2d(np.asarray(q, dtype=float))
    if q.shape[1:] != (len(JOINTS),):
        raise ValueError(f'q: expected shape (N, {len(JOINTS)}), got {q.shape}')
    n = q.shape[0]
    refl = SIDE_REFLECTION[calibration.side]
    cors = np.full((n, len(CORS), 3), np.nan)
    tips = np.full((n, len(DIGITS), 3), np.nan)
    frames = np.full((n, len(CORS), 4, 4), np.nan)
    markers = np.full((n, len(LANDMARKS), 3), np.nan)
    for j, digit in enumerate(DIGITS):
        idx = DIGIT_INDEX[digit]
        pts, hat, jf = forward_model(q[:, idx.joint_slice], digit, calibration.digits[digit])
        tips[:, j] = pts[:, -1] @ refl
        for p, slot in enumerate(idx.cor_slots):
            if slot >= 0:
                cors[:, slot] = pts[:, p] @ refl
                frames[:, slot] = jf[:, p]
                frames[:, slot, :3, :3] = refl @ jf[:, p, :3, :3] @ refl
                frames[:, slot, :3, 3] = pts[:, p] @ refl
        for p, i in enumerate(idx.marker_idx):
            if i >= 0:
                markers[:, i] = hat[:, p] @ refl
    return cors, tips, frames, markers


@dataclass
class HandResult:
    """Everything one pass of ``HandPipeline.process`` yields (N frames).

    Attributes
    ----------
    q, Q : ndarray, shape (N, 26)
        Skeletal and surface joint angles (rad), ``JOINTS`` order; NaN for invalid digits.
    cors : ndarray, shape (N, 15, 3)
        CoRs (m) in {W}, ``CORS`` order.
    cor2bh : ndarray, shape (N, 15, 4, 4)
        Skeletal joint frame at each CoR in the real {BH} (x along the distal bone, z the
        flexion axis; proper rotations for both sides).
    markers_hat : ndarray, shape (N, 25, 3)
        Reconstructed markers X-hat (m) in {W}; NaN for markers not reconstructed.
    errors : ndarray, shape (N, 25)
        ``||X - X-hat||`` (m); NaN where not reconstructed or invalid.
    bh2w : ndarray, shape (N, 4, 4)
        {BH} in {W}; NaN where the BH cluster is degenerate or missing.
    bh_valid : ndarray of bool, shape (N,)
    digit_valid : ndarray of bool, shape (N, 5)
        ``DIGITS`` order: all of that digit's markers present and the BH cluster valid.
    gap : ndarray, shape (N, 5)
        Largest circle-intersection gap (m) per digit (0 when the geometry is consistent).
    skeletal_d : ndarray, shape (N, 26)
        Measured skeletal out-of-plane offset of each one-DoF row (m; 0 elsewhere).
    """

    q: np.ndarray
    Q: np.ndarray
    cors: np.ndarray
    cor2bh: np.ndarray
    markers_hat: np.ndarray
    errors: np.ndarray
    bh2w: np.ndarray
    bh_valid: np.ndarray
    digit_valid: np.ndarray
    gap: np.ndarray
    skeletal_d: np.ndarray


class HandPipeline:
    """Map marker frames to joint angles, CoRs and the validation error with a calibration.

    Parameters
    ----------
    calibration : Calibration
        An identified subject model (``identification.identify``).
    refinements : int
        Passes of ``refine_cors`` after the paper's surface-plane pass (0 = the paper alone).
    """

    def __init__(self, calibration, refinements=1):
        self.calibration = calibration
        self.refinements = int(refinements)
        self._offsets = {}
        for digit in DIGITS:
            names = DIGIT_CHAINS[digit].cor_names
            self._offsets[digit] = np.array(
                [np.nan if c is None else calibration.offsets[c] for c in names])
        self._locked = {d: calibration.locked_rows(d) for d in DIGITS}

    def process(self, markers):
        """Process marker frames.

        Parameters
        ----------
        markers : ndarray, shape (N, 25, 3) or (25, 3)
            Markers (m) in {W}, ``LANDMARKS`` order; NaN marks a missing marker.

        Returns
        -------
        HandResult
            With a leading frame axis (N = 1 for a single frame).

        Raises
        ------
        ValueError
            If the array has the wrong shape or the data look like millimetres.
        """
        m = np.asarray(markers, dtype=float)
        if m.ndim == 2:
            m = m[None]
        if m.ndim != 3 or m.shape[1:] != (len(LANDMARKS), 3):
            raise ValueError(f'markers: expected shape (N, {len(LANDMARKS)}, 3), '
                             f'got {np.shape(markers)}')
        check_marker_units(m)
        cal = self.calibration
        side = cal.side
        n_frames = m.shape[0]
        bh2w, bh_valid = bh_from_markers(m)
        X = to_bh(m, bh2w, side)
        q = np.full((n_frames, len(JOINTS)), np.nan)
        Q = np.full_like(q, np.nan)
        skel_d = np.zeros_like(q)
        cors_bh = np.full((n_frames, len(CORS), 3), np.nan)
        cor_frames = np.full((n_frames, len(CORS), 4, 4), np.nan)
        hat_bh = np.full((n_frames, len(LANDMARKS), 3), np.nan)
        digit_valid = np.zeros((n_frames, len(DIGITS)), dtype=bool)
        gap = np.full((n_frames, len(DIGITS)), np.nan)
        refl = SIDE_REFLECTION[side]
        for j, digit in enumerate(DIGITS):
            idx = DIGIT_INDEX[digit]
            dc = cal.digits[digit]
            ok = bh_valid & np.isfinite(m[:, list(idx.needed)]).all(axis=(1, 2))
            digit_valid[:, j] = ok
            if not ok.any():
                continue
            sel = slice(None) if ok.all() else ok
            s = surface_pass(X[sel], digit, dc, self._offsets[digit])
            k = skeletal_pass(s['cors'], digit, dc, self._locked[digit])
            for _ in range(self.refinements):
                s['cors'], s['gap'] = refine_cors(s, k, digit, dc, self._offsets[digit])
                k = skeletal_pass(s['cors'], digit, dc, self._locked[digit])
            x_hat, X_hat, frames_hat = forward_model(k['q'], digit, dc)
            q[sel, idx.joint_slice] = k['q']
            Q[sel, idx.joint_slice] = s['Q']
            gap[sel, j] = s['gap'].max(axis=1)
            row = 0
            for b, dof in enumerate(LAYOUTS[digit].dofs):
                row += dof
                if dof == 1:
                    skel_d[sel, idx.joint_slice.start + row - 1] = k['d'][:, b]
            R = dc.skeletal_base[:3, :3]
            for p, slot in enumerate(idx.cor_slots):
                if slot < 0:
                    continue
                cors_bh[sel, slot] = s['cors'][:, p]
                F = k['joint_frames'][:, p]
                cor_frames[sel, slot, :3, :3] = refl @ R @ F[:, :3, :3] @ refl
                cor_frames[sel, slot, :3, 3] = s['cors'][:, p] @ refl
                cor_frames[sel, slot, 3] = (0.0, 0.0, 0.0, 1.0)
            for p, i in enumerate(idx.marker_idx):
                if i >= 0:
                    hat_bh[sel, i] = X_hat[:, p]
        errors = np.linalg.norm(hat_bh - X, axis=-1)
        return HandResult(q=q, Q=Q, cors=from_bh(cors_bh, bh2w, side), cor2bh=cor_frames,
                          markers_hat=from_bh(hat_bh, bh2w, side), errors=errors, bh2w=bh2w,
                          bh_valid=bh_valid, digit_valid=digit_valid, gap=gap,
                          skeletal_d=skel_d)
