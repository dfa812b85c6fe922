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
Markers -> {BH} -> surface angles Q -> CoRs x -> skeletal angles q -> validation X-hat.

One object, ``HandPipeline``, maps marker frames to everything the package publishes. The
same code serves one frame and many (batch-first arrays). Units: metres and radians.

The validation path (paper Figure 3) is not circular: X-hat is computed from q and the
calibrated constant-parameter model only (constant base frames and bone lengths, the fitted
``d_k(q_k)``, the constant marker offset vectors h identified in S1), never from the inverse
pass's intermediate values.
"""

import dataclasses
from dataclasses import dataclass
from typing import NamedTuple

from hand_kinematics.calibration import COR_ORDERS
from hand_kinematics.compiled import choose_kernel
from hand_kinematics.kinematics import kernel as _kernel
from hand_kinematics.kinematics.dh import chain_forward, chain_inverse, LAYOUTS
from hand_kinematics.kinematics.digit_model import digit_forward, DigitStructure
from hand_kinematics.kinematics.frames import (
    bh_from_markers, bh_from_palm, norm3, SIDE_REFLECTION)
from hand_kinematics.kinematics.joint_centres import (
    cor_in_plane, CorRadii, cors_from_markers)
from hand_kinematics.kinematics.stacked import StackedChains
from hand_kinematics.model.names import (
    CORS, DIGIT_CHAINS, DIGITS, JOINTS, landmark_index, LANDMARKS)
from hand_kinematics.refinement import Refiner
import numpy as np

#: A BH cluster edge longer than this (m) means the data are not in metres.
MAX_PLAUSIBLE_CLUSTER_EDGE = 0.5
#: Default ``HandPipeline.plausibility_limit`` (m): far beyond any marker noise and beyond
#: the closed form's worst misfit on a real hand (a circle meeting on the wrong branch in a
#: flexed finger under noise: up to about 45 mm, measured), far below markers of another
#: body mapped onto hand labels (hundreds of mm, measured on vendor C3D files).
PLAUSIBILITY_LIMIT = 0.05
_BH0, _BHX = landmark_index('BH0'), landmark_index('BHx')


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

#: (5, R) landmark indices each digit needs (``DigitIndex.needed``, ``DIGITS`` order), a
#: shorter row padded with its own first index (a max over a row is unchanged).
_NEEDED_ROWS = np.array([DIGIT_INDEX[d].needed + DIGIT_INDEX[d].needed[:1] * (
    max(len(DIGIT_INDEX[e].needed) for e in DIGITS) - len(DIGIT_INDEX[d].needed))
    for d in DIGITS])

#: Landmarks the model reconstructs (X-hat): every chain marker (BT0 included).
RECONSTRUCTED = tuple(LANDMARKS[i] for d in DIGITS for i in DIGIT_INDEX[d].marker_idx
                      if i >= 0)


def check_marker_units(markers):
    """
    Raise ``ValueError`` if marker data look like millimetres given as metres.

    Parameters
    ----------
    markers : ndarray, shape (N, 25, 3)
        Markers in {W}.

    """
    m = np.asarray(markers, dtype=float)
    edge = m[:, _BHX] - m[:, _BH0]
    edge = (edge * edge).sum(axis=-1)
    # The median only matters when some edge is implausible (NaN compares False; np.median
    # is slow on one frame).
    if not (edge > MAX_PLAUSIBLE_CLUSTER_EDGE ** 2).any():
        return
    edge = np.sqrt(edge[np.isfinite(edge)])
    if edge.size and np.median(edge) > MAX_PLAUSIBLE_CLUSTER_EDGE:
        raise ValueError(
            f'markers: the BH cluster edge BH0-BHx is {np.median(edge):.1f} "m"; the data '
            'look like millimetres given as metres (scale them by 0.001), or the markers '
            'labelled BH0/BHx are not the hand cluster (check the label map)')


def to_bh(markers, bh2w, side):
    """Return markers in right-hand-normalised {BH} coordinates, shape (N, 25, 3)."""
    local = (markers - bh2w[:, None, :3, 3]) @ bh2w[:, :3, :3]
    return local if side == 'right' else local @ SIDE_REFLECTION[side]


def from_bh(points, bh2w, side):
    """Map right-hand-normalised {BH} points (N, K, 3) back to {W}."""
    real = points if side == 'right' else points @ SIDE_REFLECTION[side]
    return real @ bh2w[:, :3, :3].swapaxes(-1, -2) + bh2w[:, None, :3, 3]


def segment_rotations(digit, base_rotation, joint_frames):
    """
    Rotation of the segment each chain point's marker rides, shape (N, n, 3, 3).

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
    """Horner evaluation; ``coeffs`` (K, ...) broadcast against ``x`` (highest power first)."""
    out = np.zeros_like(x)
    for c in coeffs:
        out = out * x + c
    return out


def surface_pass(X_bh, digit, dc, offsets):
    """
    Surface inverse and CoRs of one digit.

    Parameters
    ----------
    X_bh : ndarray, shape (N, 25, 3)
        Markers in right-hand-normalised {BH}.
    digit : str
        Digit name.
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


def forward_model(q, digit, dc):
    """
    Run the validation path of one digit: q -> x-hat -> X-hat with the calibrated model only.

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
    if getattr(dc, 'tilted', False):
        # Tilted joint axes (identified from motion): the full model, digit_model.
        pose = digit_forward(DigitStructure.of(layout), q + dc.skeletal_theta_offset,
                             dc.skeletal_base, dc.bone_lengths, d, dc.marker_offsets,
                             dc.axis_tilts, dc.tilt_reference())
        frames = np.zeros(pose.joint_R.shape[:2] + (4, 4))
        frames[..., :3, :3] = pose.joint_R
        frames[..., :3, 3] = pose.points[:, :-1]
        frames[..., 3, 3] = 1.0
        return pose.points, pose.markers, frames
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


def model_forward(calibration, q, constant_offsets=False):
    """
    Skeletal forward kinematics of the calibrated model in the real {BH}.

    Parameters
    ----------
    calibration : Calibration
        The identified model.
    q : ndarray, shape (N, 26) or (26,)
        Joint angles (rad), ``JOINTS`` order.
    constant_offsets : bool
        Evaluate a fitted ``d_k(q_k)`` at q = 0, as the generated URDF does (which has no
        joint for the variable part): then these frames are the URDF's forward kinematics.

    Returns
    -------
    cors : ndarray, shape (N, 15, 3)
        Model CoRs (m) in {BH}, ``CORS`` order.
    tips : ndarray, shape (N, 5, 3)
        Model fingertips (m) in {BH}, ``DIGITS`` order.
    cor2bh : ndarray, shape (N, 15, 4, 4)
        Model joint frame at each CoR in {BH} (x along the distal bone, z the flexion axis).
    markers : ndarray, shape (N, 25, 3)
        Markers in {W}.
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
        dc = calibration.digits[digit]
        if constant_offsets:
            dc = dataclasses.replace(dc, d_poly=[[float(c[-1])] for c in dc.d_poly])
        pts, hat, jf = forward_model(q[:, idx.joint_slice], digit, dc)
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
    """
    Everything one pass of ``HandPipeline.process`` yields (N frames).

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
    cor_gap : ndarray, shape (N, 15)
        Circle-intersection gap (m) of each CoR's last pass, ``CORS`` order: how far the
        marker circle and the bone circle miss each other where they do not meet (the CoR is
        then their nearest tangency); 0 where they meet, NaN for invalid digits.
    fitted : bool
        True when the per-frame refinement ran: q, CoRs, {BH} and X-hat were fitted to the
        markers, so ``errors`` is a fitted residual, not the independent validation.
    implausible : ndarray of bool, shape (N, 5)
        Digits whose markers were all present but do not fit the hand: a marker error (or,
        for the closed form, a circle gap) beyond ``HandPipeline``'s ``plausibility_limit``.
        They are invalid (``digit_valid`` False, NaN angles and CoRs); ``errors`` keeps the
        evidence.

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
    cor_gap: np.ndarray = None
    fitted: bool = False
    implausible: np.ndarray = None

    @classmethod
    def empty(cls, n: int) -> 'HandResult':
        """
        Return uninitialised arrays for ``n`` frames: ``out`` for ``HandPipeline.process``.

        Parameters
        ----------
        n : int
            Frames (>= 1).

        Returns
        -------
        HandResult
            C-contiguous arrays of the documented shapes and dtypes; ``fitted`` False.

        """
        if int(n) != n or n < 1:
            raise ValueError(f'n must be a positive integer, got {n!r}')
        return cls(**{name: np.empty((int(n),) + shape, dtype=dtype)
                      for name, shape, dtype in _RESULT_ARRAYS})

    def frames(self, start: int, stop: int) -> 'HandResult':
        """
        Return frames ``start`` ... ``stop`` - 1: views of these arrays, not copies.

        Writing into the views writes into this result, so a view is an ``out`` for
        ``HandPipeline.process`` on those frames (each view is C-contiguous when its array
        is). ``fitted`` is copied: set it on this result if a process call changes it.
        """
        return dataclasses.replace(self, **{
            f.name: getattr(self, f.name)[start:stop] for f in dataclasses.fields(self)
            if isinstance(getattr(self, f.name), np.ndarray)})


#: ``HandResult``'s arrays: name, shape after the frame axis, dtype (as documented above).
_RESULT_ARRAYS = (
    ('q', (len(JOINTS),), np.float64), ('Q', (len(JOINTS),), np.float64),
    ('cors', (len(CORS), 3), np.float64), ('cor2bh', (len(CORS), 4, 4), np.float64),
    ('markers_hat', (len(LANDMARKS), 3), np.float64), ('errors', (len(LANDMARKS),), np.float64),
    ('bh2w', (4, 4), np.float64), ('bh_valid', (), np.bool_),
    ('digit_valid', (len(DIGITS),), np.bool_), ('gap', (len(DIGITS),), np.float64),
    ('skeletal_d', (len(JOINTS),), np.float64), ('cor_gap', (len(CORS),), np.float64),
    ('implausible', (len(DIGITS),), np.bool_))


def _write_into(out, part, start=0):
    """Copy the HandResult ``part`` into frames ``start`` ... of the HandResult ``out``."""
    stop = start + len(part.q)
    for name, _, _ in _RESULT_ARRAYS:
        getattr(out, name)[start:stop] = getattr(part, name)
    out.fitted = part.fitted


def _check_out(out, n):
    """Raise ValueError unless ``out`` is a HandResult of writeable arrays for ``n`` frames."""
    if not isinstance(out, HandResult):
        raise ValueError(f'out must be a HandResult (HandResult.empty(n)), got '
                         f'{type(out).__name__}')
    for name, shape, dtype in _RESULT_ARRAYS:
        array = getattr(out, name)
        want = (n,) + shape
        if not (isinstance(array, np.ndarray) and array.shape == want
                and array.dtype == dtype and array.flags.c_contiguous
                and array.flags.writeable):
            got = (f'{array.dtype} {array.shape}, C-contiguous '
                   f'{array.flags.c_contiguous}, writeable {array.flags.writeable}'
                   if isinstance(array, np.ndarray) else type(array).__name__)
            raise ValueError(f'out.{name}: expected a writeable C-contiguous '
                             f'{np.dtype(dtype)} array of shape {want}, got {got}')


class CorStep(NamedTuple):
    """One CoR step of the all-digit pass, over the digits ``rows``."""

    group: int                  # padded group whose chain point becomes a CoR
    rows: np.ndarray            # (R,) int: the digits (chains) it runs on
    radii: CorRadii             # ||h|| of the group's marker and the bone to the neighbour


class SurfacePass(NamedTuple):
    """The surface inverse and CoRs of all digits (``_StackedHand.surface``)."""

    points: np.ndarray          # (N, C, G + 1, 3) surface chain points in {BH} (m)
    cors: np.ndarray            # (N, C, G + 1, 3) skeletal chain (CoRs) in {BH} (m)
    a: np.ndarray               # (N, C, G) raw surface angles (rad)
    b: np.ndarray               # (N, C, G)
    gap: np.ndarray             # (K, N, C) circle gap of each CoR step (m)


class CorPass(NamedTuple):
    """A CoR chain and its circle gaps (``_StackedHand.refine`` / ``proximal``)."""

    cors: np.ndarray            # (N, C, G + 1, 3) in {BH} (m)
    gap: np.ndarray             # (K, N, C) (m), one row per step


class ClosedForm(NamedTuple):
    """The closed form of N frames in right-hand-normalised {BH} (``HandPipeline._solve``)."""

    q: np.ndarray               # (N, 26) skeletal angles (rad)
    Q: np.ndarray               # (N, 26) surface angles (rad)
    skeletal_d: np.ndarray      # (N, 26) measured d of one-DoF rows (m), 0 elsewhere
    cors: np.ndarray            # (N, 15, 3) CoRs (m)
    cor_frames: np.ndarray      # (N, 15, 4, 4) joint frames in the real {BH}
    markers_hat: np.ndarray     # (N, 25, 3) model markers X-hat (m), NaN where none
    digit_valid: np.ndarray     # (N, 5) bool
    gap: np.ndarray             # (N, 5) largest circle gap per digit (m)
    cor_gap: np.ndarray         # (N, 15) circle gap of each CoR's last pass (m)


class _StackedHand:
    """
    Constants of the all-digit pass: the five chains padded to one (5, G) group layout.

    Chains are padded at the start (``StackedChains``), so padded point P of digit c is
    chain point ``P - pads[c]``; pad points repeat the base point. With the pads in front,
    point 0 is a chain's marker-less base or a pad, points 1 ... G - 1 carry the markers with
    CoRs, and point G is the tip, for every digit. The compiled kernel takes its constants
    from here (``kernel.kernel_constants``).
    """

    def __init__(self, cal):
        self.chains = chains = StackedChains([LAYOUTS[d] for d in DIGITS])
        n_c, n_g = chains.n_chains, chains.n_groups
        pads = chains.pads
        self.digit_rows = np.arange(n_c)
        dcs = [cal.digits[d] for d in DIGITS]
        # Surface points: landmark gathered per padded point (pads repeat the base point);
        # marker-less bases (ring/little CMC) take the calibrated surface base origin.
        self.point_landmark = np.zeros((n_c, n_g + 1), dtype=int)
        self.has_cor = np.zeros((n_c, n_g), dtype=bool)
        marker_less = []
        for c, digit in enumerate(DIGITS):
            idx = DIGIT_INDEX[digit]
            chain_pts = [idx.marker_idx[0]] * pads[c] + list(idx.marker_idx)
            self.point_landmark[c] = [max(i, 0) for i in chain_pts]
            self.has_cor[c, pads[c]:] = idx.has_cor
            if idx.marker_idx[0] < 0:
                marker_less.append(c)
        self.marker_less = np.array(marker_less, dtype=int)
        self.surface_origin = np.array([dcs[c].surface_base[:3, 3] for c in marker_less])
        # The CoR recursion needs the same CoR pattern in every chain (true for the hand).
        cor_groups = self.has_cor.all(axis=0)
        if not (cor_groups | ~self.has_cor.any(axis=0)).all():
            raise RuntimeError('CoR pattern differs between digits after padding')
        self.cor_groups = np.flatnonzero(cor_groups)[::-1]          # distal to proximal
        self.cor_groups_up = [int(g) for g in self.cor_groups[::-1]]
        self.R_surface = np.array([dc.surface_base[:3, :3] for dc in dcs])
        self.R_skeletal = np.array([dc.skeletal_base[:3, :3] for dc in dcs])
        self.o_skeletal = np.array([dc.skeletal_base[:3, 3] for dc in dcs])
        # Skeletal chains start at their first CoR, ring/little at the identified CMC.
        self.skeletal_from_cor = np.array([d not in ('ring', 'little') for d in DIGITS])
        self.found_first = np.flatnonzero(~self.skeletal_from_cor)
        self.base_point = pads
        self.surface_rules = chains.angle_rules([dc.surface_theta_offset for dc in dcs])
        self.skeletal_rules = chains.angle_rules([dc.skeletal_theta_offset for dc in dcs],
                                                 [cal.locked_rows(d) for d in DIGITS])
        self.skeletal_off_a, self.skeletal_off_b = chains.group_values(
            [dc.skeletal_theta_offset for dc in dcs])
        offsets = np.full((n_c, n_g), np.nan)
        bones = np.zeros((n_c, n_g))
        degree = max(len(p) for dc in dcs for p in dc.d_poly)
        self.d_poly = np.zeros((degree, n_c, n_g))                 # leading zeros pad
        for c, digit in enumerate(DIGITS):
            names = DIGIT_CHAINS[digit].cor_names
            sl = slice(pads[c], n_g)
            offsets[c, sl] = [np.nan if x is None else cal.offsets[x] for x in names]
            bones[c, sl] = dcs[c].bone_lengths
            for k, dof in enumerate(LAYOUTS[digit].dofs):
                if dof == 1:
                    coeffs = dcs[c].d_poly[k]
                    self.d_poly[degree - len(coeffs):, c, pads[c] + k] = coeffs
        self.bones = bones
        # The CoR steps distal to proximal (neighbour: the next point distally, bone l_g),
        # and proximal to distal (neighbour: the CoR just found, bone l_(g-1); the first step
        # runs on the digits whose first CoR is found, the others have it fixed).
        every = self.digit_rows
        self.cor_steps = [CorStep(int(g), every, CorRadii(offsets[:, g], bones[:, g]))
                          for g in self.cor_groups]
        self.proximal_steps = []
        for g in self.cor_groups_up:
            rows = self.found_first if g == self.cor_groups_up[0] else every
            self.proximal_steps.append(
                CorStep(g, rows, CorRadii(offsets[rows, g], bones[rows, g - 1])))
        # Marker offset vectors h of points 1 ... G - 1, and the group whose joint frame
        # each rides (segment_rotations): point P rides joint P - 1, the thumb's base point
        # (BT0) rides its own first joint; a pad's joint frame is the identity. NaN rows (no
        # marker) make the model marker NaN by themselves.
        self.h_local = np.full((n_c, n_g - 1, 3), np.nan)
        self.seg_group = np.zeros((n_c, n_g - 1), dtype=int)
        for c, digit in enumerate(DIGITS):
            for P in range(1, n_g):
                k = P - pads[c]
                if k >= 0:
                    self.h_local[c, P - 1] = dcs[c].marker_offsets[k]
                self.seg_group[c, P - 1] = pads[c] if (digit == 'thumb' and k == 0) else P - 1
        # Output scatter: joints, CoRs and reconstructed landmarks.
        slots = chains.row_slots()
        self.joint_slot = np.concatenate(slots)
        size = n_c * n_g
        flex_slot = [np.where(s >= size, s - size, s) for s in slots]
        self.joint_d_slot = np.concatenate(flex_slot)               # d of the row's group
        self.joint_digit = np.concatenate([[c] * len(s) for c, s in enumerate(slots)])
        joint_skel_off = np.concatenate([dc.skeletal_theta_offset for dc in dcs])
        joint_surf_off = np.concatenate([dc.surface_theta_offset for dc in dcs])
        self.joint_one_dof = np.concatenate(
            [[chains.one_dof[c, g] and not f for g, f in
              zip(chains.row_group[c], chains.row_is_first[c])] for c in range(n_c)])
        cor_src, cor_digit = [], []
        for c, digit in enumerate(DIGITS):
            for p, slot in enumerate(DIGIT_INDEX[digit].cor_slots):
                if slot >= 0:
                    assert slot == len(cor_src)
                    cor_src.append(c * (n_g + 1) + pads[c] + p)
                    cor_digit.append(c)
        self.cor_point = np.array(cor_src)                           # into (5 * (G + 1))
        # Gap rows (K steps x 5 digits) of each CoR, for both pass orders.
        self.gap_slot = {}
        for order, groups in (('distal', [int(g) for g in self.cor_groups]),
                              ('proximal', self.cor_groups_up)):
            slot = []
            for p_index in cor_src:
                c, point = divmod(p_index, n_g + 1)
                slot.append(groups.index(point) * n_c + c)
            self.gap_slot[order] = np.array(slot)
        self.cor_group = np.array([i - i // (n_g + 1) for i in cor_src])   # into (5 * G)
        self.cor_digit = np.array(cor_digit)
        #: CoR frame rotations in the real {BH}: refl . R_skeletal . R_joint (. refl).
        self.refl = SIDE_REFLECTION[cal.side]
        self.cor_rotation = self.refl @ self.R_skeletal[self.cor_digit]
        lm_dst, lm_src, lm_digit = [], [], []
        for c, digit in enumerate(DIGITS):
            for p, i in enumerate(DIGIT_INDEX[digit].marker_idx):
                if i >= 0:
                    lm_dst.append(i)
                    lm_src.append(c * n_g + pads[c] + p - 1)        # into (5 * G) hats
                    lm_digit.append(c)
        self.lm_dst, self.lm_src = np.array(lm_dst), np.array(lm_src)
        self.needed = np.array([DIGIT_INDEX[d].needed for d in DIGITS])
        # q and Q in one gather from concatenate([a, b, Q_a, Q_b]) (N, 4 C G): q first.
        self.qQ_slot = np.concatenate([self.joint_slot, self.joint_slot + 2 * size])
        self.qQ_offset = np.concatenate([joint_skel_off, joint_surf_off])
        self.qQ_digit = np.concatenate([self.joint_digit, self.joint_digit])
        # Reconstructed-landmark mask (25,) per digit, for masking invalid digits.
        self.lm_of_digit = np.zeros((n_c, len(LANDMARKS)), dtype=bool)
        self.lm_of_digit[lm_digit, self.lm_dst] = True

    def surface(self, X):
        """
        Run the surface inverse and the paper's CoR pass of all digits.

        Parameters
        ----------
        X : ndarray, shape (N, 25, 3)
            Markers (m) in right-hand-normalised {BH}.

        Returns
        -------
        SurfacePass
            The CoRs are found distal to proximal, each in its joint's surface flexion
            plane (Appendix 3).

        """
        pts = X[:, self.point_landmark]
        pts[:, self.marker_less, 0] = self.surface_origin
        origin = pts[:, :, :1]                      # base point (repeated in the pads)
        local = (pts - origin) @ self.R_surface     # in each surface base frame
        inv = self.chains.inverse(local, self.surface_rules)
        cors, gap = self._distal_cors(local, _plane_rows(inv.flex_R))
        cors = cors @ self.R_surface.swapaxes(-1, -2) + origin
        return SurfacePass(pts, cors, inv.a, inv.b, gap)

    def _distal_cors(self, points, planes):
        """
        Run the CoR recursion distal to proximal (``cor_steps``).

        Each CoR is the volar intersection of the circle of radius ||h|| about its marker
        (the chain point) with the circle of radius l about the next point distally, in the
        plane of its group (rows x, y of ``planes``, (N, C, G, 2, 3)); ``points``
        (N, C, G + 1, 3) and the planes in one frame. Returns a ``CorPass``.
        """
        cors = points.copy()
        gap = np.empty((len(self.cor_steps),) + points.shape[:2])
        for k, step in enumerate(self.cor_steps):
            g = step.group
            cors[:, :, g], gap[k] = cor_in_plane(cors[:, :, g + 1], planes[:, :, g],
                                                 points[:, :, g], step.radii)
        return CorPass(cors, gap)

    def skeletal(self, cors):
        """
        Run the skeletal inverse of all digits.

        Parameters
        ----------
        cors : ndarray, shape (N, C, G + 1, 3)
            Skeletal chain points (m) in {BH}.

        Returns
        -------
        ChainInverse
            In each digit's skeletal base frame, whose origin is the first CoR, or for ring
            and little the identified CMC point.

        """
        origin = cors[:, self.digit_rows, self.base_point, None]     # (N, C, 1, 3), a copy
        origin[:, self.found_first, 0] = self.o_skeletal[self.found_first]
        local = (cors - origin) @ self.R_skeletal
        return self.chains.inverse(local, self.skeletal_rules)

    def _skeletal_planes(self, frames):
        """Return rows x, y (N, C, G, 2, 3) in {BH} of skeletal frames (N, C, G, 3, 3)."""
        return _plane_rows(self.R_skeletal[:, None] @ frames)

    def refine(self, pts, cors, skel):
        """
        Recompute the CoRs distal to proximal, in planes normal to the skeletal flexion axes.

        The first pass finds each CoR in the *surface* flexion plane of its joint, whose
        normal is tilted against the bone's flexion axis wherever the marker line is not
        parallel to the bone (the ring/little CMC-MCP link most: the MCP marker sits ||h||
        dorsal of a short lever). The plane through the marker normal to the skeletal axis
        holds the true CoR and the next CoR distally, so the same intersection is exact there.

        Parameters
        ----------
        pts, cors : ndarray, shape (N, C, G + 1, 3)
            Surface chain points and the current CoR chain (m) in {BH}.
        skel : ChainInverse
            The skeletal inverse of ``cors``.

        Returns
        -------
        CorPass

        """
        return self._distal_cors(pts, self._skeletal_planes(skel.flex_R))

    def proximal(self, pts, cors, skel):
        """
        Recompute the CoRs proximal to distal (the better-conditioned order).

        The first CoR is the constant identified joint for index, middle (CMC2/3 are
        static, so the MCP joint is fixed in {BH}) and thumb (the trapeziometacarpal joint is
        fixed in {BH}); for ring and little it is found from the identified CMC point. Each
        next CoR is the intersection of the circle of radius ||h|| about its marker with the
        circle of radius l (the bone it ends) about the CoR just found, in the plane of that
        bone's skeletal joint frame (x along the bone, +y volar). The marker sits normal to
        that bone, so the circles cross at close to a right angle at any flexion, where the
        distal-to-proximal order meets them at up to 90 deg + the distal joint's flexion and
        amplifies noise.

        Parameters
        ----------
        pts, cors : ndarray, shape (N, C, G + 1, 3)
            Surface chain points and the current CoR chain (m) in {BH}.
        skel : ChainInverse
            The skeletal inverse of ``cors``.

        Returns
        -------
        CorPass

        """
        planes = self._skeletal_planes(skel.joint_R)
        out = cors.copy()
        gap = np.zeros((len(self.proximal_steps),) + cors.shape[:2])
        fixed = self.skeletal_from_cor
        out[:, fixed, self.cor_groups_up[0]] = self.o_skeletal[fixed]
        for k, step in enumerate(self.proximal_steps):
            g, rows = step.group, step.rows
            out[:, rows, g], gap[k][:, rows] = cor_in_plane(
                out[:, rows, g - 1], planes[:, rows, g - 1], pts[:, rows, g], step.radii)
        return CorPass(out, gap)

    def forward(self, raw_a, raw_b):
        """
        Run the validation path of all digits: raw skeletal angles -> X-hat in {BH}.

        Parameters
        ----------
        raw_a, raw_b : ndarray, shape (N, 5, G)
            Raw D-H angles (rad) of the skeletal table, i.e. q plus the theta offsets
            (``skeletal_off_a``, ``skeletal_off_b``).

        Returns
        -------
        hats : ndarray, shape (N, 5, G, 3)
            Model markers of points 1 ... G in {BH}: chain point + its h vector, the tip
            itself, NaN where a point has no marker.

        """
        d = _poly(self.d_poly, raw_b - self.skeletal_off_b)       # d_k(q_k) (m)
        pts, joint_R = self.chains.forward(raw_a, raw_b, self.bones, d)
        # Markers: each point plus its h in the frame of the segment it rides (NaN where it
        # has no marker); the tip marker is the end point itself.
        ride = joint_R[:, self.digit_rows[:, None], self.seg_group]  # (N, C, G - 1, 3, 3)
        local = pts[:, :, 1:].copy()
        local[:, :, :-1] += (ride @ self.h_local[..., None])[..., 0]
        return local @ self.R_skeletal.swapaxes(-1, -2) + self.o_skeletal[:, None]


def _plane_rows(frames):
    """Return the x and y axes of frames (..., 3, 3) as rows, shape (..., 2, 3)."""
    return frames.swapaxes(-1, -2)[..., :2, :]


def _with_closed_errors(errors, closed_errors, left_out):
    """
    Return the refined ``errors`` (N, 25) with the closed form's for the ``left_out`` digits.

    The digits (N, 5) the refinement left out keep their closed-form errors, the evidence
    that they do not fit; ``errors`` is changed in place.
    """
    for c, digit in enumerate(DIGITS):
        rows = left_out[:, c]
        if rows.any():
            cols = list(DIGIT_INDEX[digit].needed)
            errors[np.ix_(rows, cols)] = closed_errors[np.ix_(rows, cols)]
    return errors


def _left_out(implausible, q, cors_bh, cor_frames, hat_bh, skel_d):
    """
    Return copies of the per-digit outputs without the ``implausible`` digits (N, 5).

    Their joint angles, CoRs, joint frames and model markers become NaN and their skeletal
    offsets 0, as for a digit whose markers are missing.
    """
    q, cors_bh, cor_frames, hat_bh, skel_d = (
        a.copy() for a in (q, cors_bh, cor_frames, hat_bh, skel_d))
    for c, digit in enumerate(DIGITS):
        rows = implausible[:, c]
        if rows.any():
            idx = DIGIT_INDEX[digit]
            joints = np.arange(idx.joint_slice.start, idx.joint_slice.stop)
            q[np.ix_(rows, joints)] = np.nan
            skel_d[rows, idx.joint_slice] = 0.0
            slots = [s for s in idx.cor_slots if s >= 0]
            cors_bh[np.ix_(rows, slots)] = np.nan
            cor_frames[np.ix_(rows, slots)] = np.nan
            hat_bh[np.ix_(rows, list(idx.needed))] = np.nan
    return q, cors_bh, cor_frames, hat_bh, skel_d


class HandPipeline:
    """
    Map marker frames to joint angles, CoRs and the validation error with a calibration.

    All five digits are solved in one vectorised pass (``_StackedHand``); one frame and many
    frames run the same code.

    Parameters
    ----------
    calibration : Calibration
        An identified subject model (``identification.identify``).
    refinements : int
        CoR passes after the paper's surface-plane pass (0 = the paper's pass alone).
    cor_order : {'proximal', 'distal'}, optional
        Order of those passes: ``'proximal'`` (proximal to distal, better conditioned under
        noise) or ``'distal'`` (the paper's order, in skeletal planes); default the
        calibration's ``cor_order``. See docs/method.md.
    refine_steps : int
        Gauss-Newton steps per frame on the marker residual after the closed form
        (``hand_kinematics.refinement``); 0 (the default) returns the closed form and its
        independent validation. With refinement the joint angles, CoRs, {BH} and X-hat are
        the fitted ones, and ``errors`` is a fitted residual (``HandResult.fitted``).
    plausibility_limit : float or None
        A digit whose largest marker error ``||X - X-hat||`` (or, without refinement, whose
        largest circle gap) exceeds this (m) in a frame does not fit the hand there and is
        made invalid (``HandResult.implausible``): markers of another body, a wrong label
        map. Default ``PLAUSIBILITY_LIMIT``; None keeps every digit (no gate).
    kernel : {'auto', 'numba', 'numpy'}
        Which implementation runs the closed form and the refinement: the compiled kernels
        (``kinematics.kernel``, ``kinematics.refine_kernel``; equal to the reference to 1e-9,
        much faster) or the numpy reference. With ``refine_steps`` the kernel's closed form
        (gated) starts the refinement kernel; the tilted-axes model is the refinement's
        (``refinement.Refiner``). ``'auto'`` (default) takes the kernels when
        ``compiled.kernel_available()``; ``'numba'`` insists on them (ValueError where they
        cannot run). They are compiled, or loaded from numba's cache, here at construction
        (``warm_up``), not on the first frame. The one that runs is ``self.kernel``.

    """

    #: Frames per chunk of a long batch (results do not depend on it).
    CHUNK = 1024

    def __init__(self, calibration, refinements=1, cor_order=None, refine_steps=0,
                 plausibility_limit=PLAUSIBILITY_LIMIT, kernel='auto'):
        use_kernel = choose_kernel(kernel, unavailable=ValueError) == 'numba'
        cor_order = calibration.cor_order if cor_order is None else cor_order
        if plausibility_limit is not None:
            try:
                plausibility_limit = float(plausibility_limit)
            except (TypeError, ValueError):
                plausibility_limit = float('nan')
            if not np.isfinite(plausibility_limit) or plausibility_limit <= 0:
                raise ValueError('plausibility_limit must be a positive length (m) or None, '
                                 f'got {plausibility_limit!r}')
        self.plausibility_limit = plausibility_limit
        if int(refine_steps) != refine_steps or not 0 <= refine_steps <= 50:
            raise ValueError(f'refine_steps must be an integer in [0, 50], got {refine_steps!r}')
        self.refine_steps = int(refine_steps)
        # The refinement (and the tilted validation path) has its own compiled kernel
        # (kinematics.refine_kernel); 'numpy' asks for the reference there too.
        refiner_kernel = 'numpy' if kernel == 'numpy' else 'auto'
        self._refiner = (Refiner(calibration, kernel=refiner_kernel) if self.refine_steps
                         else None)
        # Tilted joint axes (identified from motion) are not in the stacked D-H chains: the
        # validation path then evaluates the full model (kinematics.hand_model).
        self._tilted = ((self._refiner or Refiner(calibration, kernel=refiner_kernel))
                        if calibration.tilted else None)
        if cor_order not in COR_ORDERS:
            raise ValueError(f'cor_order must be one of {COR_ORDERS}, got {cor_order!r}')
        if int(refinements) != refinements or refinements < 0:
            raise ValueError(f'refinements must be a non-negative integer, got {refinements!r}')
        self.calibration = calibration
        self.refinements = int(refinements)
        self.cor_order = cor_order
        self._hand = _StackedHand(calibration)
        self._palm_template = np.asarray(calibration.palm_template, dtype=float)
        self._constants = None
        #: The implementation that runs: ``'numba'`` (the kernel) or ``'numpy'``.
        self.kernel = 'numba' if use_kernel else 'numpy'
        if use_kernel:
            # Every per-calibration constant once (packed: cheap to pass), then compile or
            # load the kernel now.
            self._constants = _kernel.pack(_kernel.kernel_constants(
                self._hand, calibration, self.refinements, self.cor_order,
                self.plausibility_limit, MAX_PLAUSIBLE_CLUSTER_EDGE))
            self.warm_up()

    def warm_up(self):
        """
        Compile the kernel's entry points, or load them from numba's cache (no-op for numpy).

        Construction calls it; a first frame then runs at full speed. Both the single-frame
        (serial) and the batch (parallel) entry points are prepared.
        """
        if self._constants is None:
            return
        frame = np.full((len(LANDMARKS), 3), np.nan)
        self.process(frame)
        self.process(np.broadcast_to(frame, (_kernel.PARALLEL_FRAMES, len(LANDMARKS), 3)))

    def process(self, markers, out=None):
        """
        Process marker frames.

        Parameters
        ----------
        markers : ndarray, shape (N, 25, 3) or (25, 3)
            Markers (m) in {W}, ``LANDMARKS`` order; NaN marks a missing marker.
        out : HandResult, optional
            Arrays to write the results into instead of new ones (``HandResult.empty(N)``,
            or an earlier result of N frames): a long recording processed chunk by chunk
            then reuses the same memory. Results are the same either way. Its contents are
            undefined after a call that raises for millimetre data (the unit check runs
            after the kernel); a wrong ``out`` raises before anything is written.

        Returns
        -------
        HandResult
            With a leading frame axis (N = 1 for a single frame); ``out`` itself if given.

        Raises
        ------
        ValueError
            If the array has the wrong shape, the data look like millimetres, or ``out`` is
            not a HandResult of writeable C-contiguous arrays for N frames.

        """
        # Contiguous float64: what the kernel takes (a view where the input already is).
        m = np.ascontiguousarray(markers, dtype=float)
        if m.ndim == 2:
            m = m[None]
        if m.ndim != 3 or m.shape[1:] != (len(LANDMARKS), 3):
            raise ValueError(f'markers: expected shape (N, {len(LANDMARKS)}, 3), '
                             f'got {np.shape(markers)}')
        if out is None:
            return self._compute(m)
        _check_out(out, len(m))
        if self._constants is not None and self._tilted is None and self._refiner is None:
            # The kernel writes into out's arrays directly.
            arrays = [getattr(out, name) for name in _kernel.RESULT_NAMES[:-1]]
            if _kernel.solve_into(m, self._constants, arrays):
                check_marker_units(m)      # raises if the data look like millimetres
            out.fitted = False
            return out
        _write_into(out, self._compute(m))
        return out

    def _compute(self, m):
        """Process contiguous marker frames (N, 25, 3) into new arrays; see ``process``."""
        if self._constants is not None:
            closed = self._process_kernel(m)
            return closed if self._refiner is None else self._refined(m, closed)
        check_marker_units(m)
        if len(m) <= self.CHUNK:
            return self._process(m)
        # Long batches run in chunks: the arrays of one chunk stay in the CPU cache, and each
        # chunk's results are copied out at once, so that its memory is reused (still hot)
        # by the next chunk instead of all chunks' results being held until the end.
        result = HandResult.empty(len(m))
        for start in range(0, len(m), self.CHUNK):
            _write_into(result, self._process(m[start:start + self.CHUNK]), start)
        return result

    def _process_kernel(self, m):
        """Process contiguous marker frames (N, 25, 3) with the compiled kernel."""
        k = self._constants
        if self._tilted is None:
            out = _kernel.solve(m, k)
        else:
            # Tilted joint axes: the kernel's closed form, the numpy model's markers, the
            # kernel's validation and outputs.
            state = _kernel.solve_closed_form(m, k)
            n = len(m)
            raw = np.concatenate((state.skel_a.reshape(n, -1), state.skel_b.reshape(n, -1)),
                                 axis=1)[:, self._hand.joint_slot]
            with np.errstate(invalid='ignore', divide='ignore'):
                hats = self._tilted.model_markers(raw)
            out = _kernel.finish(state, hats, k)
        if out[-1]:
            check_marker_units(m)      # raises if the data look like millimetres
        return HandResult(*out[:12], False, out[12])

    def _process(self, m):
        """Process validated marker frames (N, 25, 3); see ``process``."""
        side = self.calibration.side
        if self.calibration.bh_fit == 'palm':
            bh2w, bh_valid = bh_from_palm(m, self._palm_template)
        else:
            bh2w, bh_valid = bh_from_markers(m)
        with np.errstate(invalid='ignore', divide='ignore'):
            X = to_bh(m, bh2w, side)
            closed = self._solve(m, X, bh_valid)
        q, cors_bh, cor_frames = closed.q, closed.cors, closed.cor_frames
        hat_bh, skel_d, digit_valid = closed.markers_hat, closed.skeletal_d, closed.digit_valid
        # Digits that do not fit the hand even roughly (the closed form's error or gap) are
        # left out of the refinement, whose {BH} correction they would drag along.
        errors = norm3(hat_bh - X)
        implausible = self._implausible(errors, closed.gap, digit_valid, closed_form=True)
        if self._refiner is not None:
            closed_errors = errors
            with np.errstate(invalid='ignore', divide='ignore'):
                q, cors_bh, cor_frames, hat_bh, skel_d, bh2w, X = self._refiner.refine(
                    X, q, digit_valid & ~implausible, bh2w, self.refine_steps)
            errors = _with_closed_errors(norm3(hat_bh - X), closed_errors, implausible)
            implausible |= self._implausible(errors, closed.gap, digit_valid & ~implausible)
        if implausible.any():
            digit_valid = digit_valid & ~implausible
            q, cors_bh, cor_frames, hat_bh, skel_d = _left_out(
                implausible, q, cors_bh, cor_frames, hat_bh, skel_d)
        return HandResult(fitted=self._refiner is not None,
                          q=q, Q=closed.Q, cors=from_bh(cors_bh, bh2w, side),
                          cor2bh=cor_frames, markers_hat=from_bh(hat_bh, bh2w, side),
                          errors=errors, bh2w=bh2w, bh_valid=bh_valid, digit_valid=digit_valid,
                          gap=closed.gap, skeletal_d=skel_d, cor_gap=closed.cor_gap,
                          implausible=implausible)

    def _refined(self, m, closed):
        """
        Refine the kernel's closed form (a gated ``HandResult``) of frames ``m`` (N, 25, 3).

        The same steps as the numpy path of ``_process``: the digits the closed form's gate
        left out stay out and keep its errors; the refined errors are gated again.
        """
        side = self.calibration.side
        valid = closed.digit_valid                  # already without the implausible digits
        with np.errstate(invalid='ignore', divide='ignore'):
            X = to_bh(m, closed.bh2w, side)
            q, cors_bh, cor_frames, hat_bh, skel_d, bh2w, X = self._refiner.refine(
                X, closed.q, valid, closed.bh2w, self.refine_steps)
        implausible = closed.implausible.copy()
        errors = _with_closed_errors(norm3(hat_bh - X), closed.errors, implausible)
        implausible |= self._implausible(errors, closed.gap, valid)
        if implausible.any():
            valid = valid & ~implausible
            q, cors_bh, cor_frames, hat_bh, skel_d = _left_out(
                implausible, q, cors_bh, cor_frames, hat_bh, skel_d)
        return HandResult(fitted=True, q=q, Q=closed.Q, cors=from_bh(cors_bh, bh2w, side),
                          cor2bh=cor_frames, markers_hat=from_bh(hat_bh, bh2w, side),
                          errors=errors, bh2w=bh2w, bh_valid=closed.bh_valid,
                          digit_valid=valid, gap=closed.gap, skeletal_d=skel_d,
                          cor_gap=closed.cor_gap, implausible=implausible)

    def _implausible(self, errors, gap, digit_valid, closed_form=False):
        """
        Return the digits (N, 5) whose markers do not fit the hand (see the class).

        ``errors`` of the closed form are judged with its circle gaps; refined (fitted)
        errors alone.
        """
        out = np.zeros(digit_valid.shape, dtype=bool)
        if self.plausibility_limit is None:
            return out
        with np.errstate(invalid='ignore'):
            # The largest error of each digit's markers, a missing (NaN) one counting 0.
            worst = np.nan_to_num(errors)[:, _NEEDED_ROWS].max(axis=2)
            if closed_form:
                worst = np.fmax(worst, np.nan_to_num(gap))
        return digit_valid & (worst > self.plausibility_limit)

    def _solve(self, m, X, bh_valid):
        """
        Run the closed form of all digits of all frames at once (paper Figure 3).

        Surface inverse and CoRs, the skeletal inverse after each CoR pass
        (``refinements``), the validation path from q, and the outputs gathered from the
        padded groups. Invalid digits are computed, then masked (NaN).

        Parameters
        ----------
        m : ndarray, shape (N, 25, 3)
            Markers (m) in {W}, for their presence.
        X : ndarray, shape (N, 25, 3)
            The same markers in right-hand-normalised {BH}.
        bh_valid : ndarray of bool, shape (N,)
            Whether {BH} is defined in each frame.

        Returns
        -------
        ClosedForm

        """
        hand = self._hand
        n_frames = m.shape[0]
        digit_valid = np.isfinite(m[:, hand.needed]).all(axis=(2, 3))
        digit_valid &= bh_valid[:, None]
        surface = hand.surface(X)
        cors, gap = surface.cors, surface.gap
        cor_pass = hand.proximal if self.cor_order == 'proximal' else hand.refine
        skel = hand.skeletal(cors)
        for _ in range(self.refinements):
            cors, gap = cor_pass(surface.points, cors, skel)
            skel = hand.skeletal(cors)
        # Joint-space outputs, gathered from the padded groups to the 26 JOINTS columns (q
        # and Q in one gather).
        qQ = np.concatenate((skel.a, skel.b, surface.a, surface.b), axis=1).reshape(n_frames, -1)
        qQ = qQ[:, hand.qQ_slot]
        # The validation path: X-hat from q and the calibrated model only.
        if self._tilted is None:
            hats = hand.forward(skel.a, skel.b)
            hat_bh = np.full((n_frames, len(LANDMARKS), 3), np.nan)
            hat_bh[:, hand.lm_dst] = hats.reshape(n_frames, -1, 3)[:, hand.lm_src]
        else:
            tilted_hat = self._tilted.model_markers(qQ[:, :len(JOINTS)])
            hat_bh = np.full((n_frames, len(LANDMARKS), 3), np.nan)
            hat_bh[:, hand.lm_dst] = tilted_hat[:, hand.lm_dst]
        qQ -= hand.qQ_offset
        skel_d = np.where(hand.joint_one_dof,
                          skel.d.reshape(n_frames, -1)[:, hand.joint_d_slot], 0.0)
        # CoRs and their joint frames in the real {BH}: refl . R_skeletal . R_joint . refl.
        cors15 = cors.reshape(n_frames, -1, 3)[:, hand.cor_point]
        rot = skel.joint_R.reshape(n_frames, -1, 3, 3)[:, hand.cor_group]
        cor_frames = np.zeros((n_frames, len(CORS), 4, 4))
        cor_frames[..., :3, :3] = hand.cor_rotation @ rot @ hand.refl
        cor_frames[..., :3, 3] = cors15 @ hand.refl
        cor_frames[..., 3, 3] = 1.0
        order = self.cor_order if self.refinements else 'distal'
        cor_gap = gap.swapaxes(0, 1).reshape(n_frames, -1)[:, hand.gap_slot[order]]
        gap = gap.max(axis=0)
        invalid = ~digit_valid
        qQ[invalid[:, hand.qQ_digit]] = np.nan
        skel_d[invalid[:, hand.joint_digit]] = 0.0
        cor_bad = invalid[:, hand.cor_digit]
        cor_frames[cor_bad] = np.nan
        cors15[cor_bad] = np.nan
        hat_bh[(invalid[:, :, None] & hand.lm_of_digit).any(axis=1)] = np.nan
        gap[invalid] = np.nan
        cor_gap[cor_bad] = np.nan
        n_joints = len(JOINTS)
        return ClosedForm(q=qQ[:, :n_joints], Q=qQ[:, n_joints:], skeletal_d=skel_d,
                          cors=cors15, cor_frames=cor_frames, markers_hat=hat_bh,
                          digit_valid=digit_valid, gap=gap, cor_gap=cor_gap)
