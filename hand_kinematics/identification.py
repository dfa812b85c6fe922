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
Identification of a subject's model: reference posture S1, then optional dynamic trials.

From a static reference trial (S1, hand flat and relaxed):

1. {BH} every frame (orthonormalised cluster frame); all markers are averaged in {BH}.
2. BH_R_BT from the BT cluster (Algorithm 1, with the orthonormalisation the paper skips);
   {BT} is frozen at its S1 pose because the cluster rides the thumb metacarpal.
3. Digit base frames, so that Q = 0 and q = 0 in S1: x along the digit's first segment, z its
   volar normal (fingers: {BH}'s volar normal; thumb: the BT cluster normal, signed to face
   the palm's ulnar-volar side), both orthonormalised.
4. The ring and little CMC joints (no marker): the finger is first solved from its MCP
   marker outwards; the CMC joint is placed one metacarpal length (anthropometric x HL)
   proximal of the MCP CoR, along the straight S1 finger (MCP CoR -> PIP CoR), i.e. the
   metacarpal is taken as collinear with the extended finger in S1. See docs/method.md.
5. Angle offsets (D-H theta offsets) so that S1 is zero; S1 surface offsets D; constant
   skeletal offsets d; the constant marker offset vectors h in their segments' frames.

From dynamic trials (optional): polynomial fits d_k(q_k) (degree configurable) for the
one-DoF joints, and the linear regression of q on Q per joint (slope, intercept, R^2; the
paper's Figures 9-10).
"""

import dataclasses
import datetime

from hand_kinematics import __version__
from hand_kinematics.calibration import (
    BH_FITS, Calibration, COR_ORDERS, DigitCalibration, PALM_ARC_MODELS, SIDES, THUMB_DOFS,
    validate_choice)
from hand_kinematics.kinematics.dh import chain_inverse, ChainLayout, LAYOUTS
from hand_kinematics.kinematics.frames import (
    bh_from_markers, frame_from_axes, frame_from_cluster, PALM_LANDMARKS, SIDE_REFLECTION)
from hand_kinematics.kinematics.joint_centres import cors_from_markers
from hand_kinematics.model.anthropometry import bone_lengths_from_hand_length
from hand_kinematics.model.names import (
    DIGIT_CHAINS, DIGITS, JOINTS, landmark_index, LANDMARKS)
from hand_kinematics.model.offsets import validate_offsets
from hand_kinematics.pipeline import (
    check_marker_units, DIGIT_INDEX, forward_model, HandPipeline, segment_rotations,
    skeletal_pass, surface_pass, to_bh)
from hand_kinematics.protocol import mirrored_fingers
import numpy as np

#: Volar normal of the palm in right-hand-normalised {BH} coordinates.
VOLAR = np.array([0.0, 0.0, -1.0])
#: Direction the thumb pad faces, roughly (ulnar and volar), to sign the BT normal.
THUMB_PAD_HINT = np.array([0.0, -1.0, -1.0]) / np.sqrt(2.0)
#: Fraction of reference frames in which every marker must be present.
MIN_PRESENT_FRACTION = 0.5


def _frame(R, origin):
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = origin
    return T


def _sub_layout(layout, first_group):
    """Layout of a chain that starts at joint group ``first_group`` (rows renamed alike)."""
    rows = sum(layout.dofs[:first_group])
    return ChainLayout(layout.digit, layout.dofs[first_group:], layout.names[rows:],
                       layout.alphas[rows:], (), ())


def _mean_reference(markers, side):
    """Average S1 markers in right-hand-normalised {BH}; also return the real-{BH} mean."""
    m = np.asarray(markers, dtype=float)
    if m.ndim != 3 or m.shape[1:] != (25, 3):
        raise ValueError(f'reference: expected markers of shape (N, 25, 3), got {m.shape}')
    if len(m) == 0:
        raise ValueError('reference: no frames')
    check_marker_units(m)
    bh2w, ok = bh_from_markers(m)
    if not ok.any():
        raise ValueError('reference: the BH cluster (BH0, BHx, BHy) is missing or degenerate '
                         'in every frame')
    X = to_bh(m[ok], bh2w[ok], side)
    present = np.isfinite(X).all(axis=2).mean(axis=0)
    missing = [LANDMARKS[i] for i in np.flatnonzero(present < MIN_PRESENT_FRACTION)]
    if missing:
        raise ValueError(f'reference: markers missing in most frames: {missing}')
    real = X @ SIDE_REFLECTION[side]
    return np.nanmean(X, axis=0), np.nanmean(real, axis=0), int(ok.sum())


def digit_plane_normal(points, hint):
    """
    Return the volar normal of a digit's flexion plane from its S1 markers.

    The markers of a digit (base marker, joint markers at their dorsal offsets, and the tip
    at the skeletal end point) span the digit's flexion plane even when the digit is
    straight. The returned unit vector lies in that plane, normal to the digit's long axis,
    on the side of ``hint``. Where the points are too close to collinear (spread across the
    axis under 1 mm), the part of ``hint`` normal to the axis is returned instead.

    Parameters
    ----------
    points : ndarray, shape (K, 3)
        The digit's marker positions (m), proximal to distal.
    hint : ndarray, shape (3,)
        Approximate volar direction.

    """
    axis = points[-1] - points[0]
    axis = axis / np.linalg.norm(axis)
    centred = points - points.mean(axis=0)
    across = centred - np.outer(centred @ axis, axis)
    _, sv, vt = np.linalg.svd(across)
    if sv[0] / np.sqrt(len(points)) < 1e-3:
        normal = hint - (hint @ axis) * axis
    else:
        normal = vt[0] - (vt[0] @ axis) * axis
    normal = normal / np.linalg.norm(normal)
    return normal if normal @ hint >= 0 else -normal


def _digit_reference(digit, Xm, lengths, offsets, thumb_normal):
    """Identify one digit's bases, offsets and h vectors from the mean S1 markers (25, 3)."""
    chain = DIGIT_CHAINS[digit]
    idx = DIGIT_INDEX[digit]
    layout = LAYOUTS[digit]
    n = len(chain.bones)
    ndof = len(layout.names)
    h_norm = np.array([np.nan if c is None else offsets[c] for c in chain.cor_names])
    l_bones = np.array([lengths[digit][b] for b in chain.bones])
    pts = [None if i < 0 else Xm[i] for i in idx.marker_idx]
    z_hint = digit_plane_normal(np.array([p for p in pts if p is not None]),
                                thumb_normal if digit == 'thumb' else VOLAR)
    if digit in ('ring', 'little'):
        # Solve the finger from its MCP marker outwards, then place the CMC joint.
        sub = _sub_layout(layout, 1)
        R0 = frame_from_axes(pts[2] - pts[1], z_hint)
        local = (np.array(pts[1:]) - pts[1]) @ R0
        _, _, _, flex, _ = chain_inverse(local[None], sub)
        cors, _ = cors_from_markers(local[None], flex, idx.has_cor[1:], h_norm[1:],
                                    l_bones[1:])
        c = cors[0] @ R0.T + pts[1]
        cmc = c[0] - l_bones[0] * (c[1] - c[0]) / np.linalg.norm(c[1] - c[0])
        pts[0] = cmc
    surface_R = frame_from_axes(pts[1] - pts[0], z_hint)
    # A provisional record: zero offsets, so the S1 raw angles become the offsets.
    prov = DigitCalibration(
        surface_base=_frame(surface_R, pts[0]), skeletal_base=np.eye(4),
        surface_theta_offset=np.zeros(ndof), skeletal_theta_offset=np.zeros(ndof),
        surface_offsets=np.zeros(n), d_poly=[[0.0]] * n,
        marker_offsets=np.full((n, 3), np.nan), bone_lengths=l_bones)
    Xb = Xm[None]
    s = surface_pass(Xb, digit, prov, h_norm)
    c = s['cors'][0]
    skeletal_R = frame_from_axes(c[1] - c[0], z_hint)
    prov.skeletal_base = _frame(skeletal_R, c[0])
    k = skeletal_pass(s['cors'], digit, prov)
    seg = segment_rotations(digit, skeletal_R, k['joint_frames'])[0]
    h_local = np.full((n, 3), np.nan)
    for p in range(n):
        if idx.has_cor[p]:
            h_local[p] = seg[p].T @ (s['points'][0, p] - c[p])
    d_poly = [[float(k['d'][0, b])] if layout.dofs[b] == 1 else [0.0] for b in range(n)]
    return DigitCalibration(
        surface_base=_frame(surface_R, pts[0]), skeletal_base=_frame(skeletal_R, c[0]),
        surface_theta_offset=s['Q'][0], skeletal_theta_offset=k['q'][0],
        surface_offsets=s['D'][0], d_poly=d_poly, marker_offsets=h_local,
        bone_lengths=l_bones)


def identify_reference(reference, hand_length, side='right', offsets=None, thumb_dof=6,
                       palm_arc='2dof', cor_order='proximal', bh_fit='palm'):
    """
    Identify a subject from a static reference trial S1.

    Parameters
    ----------
    reference : ndarray, shape (N, 25, 3)
        S1 markers (m) in {W}, ``LANDMARKS`` order; the hand must be still.
    hand_length : float
        Hand length HL (m).
    side : {'right', 'left'}
        The hand that wears the markers.
    offsets : dict, optional
        ``{cor_name: ||h|| (m)}``; default the packaged ``config/marker_offsets.yaml``.
    thumb_dof : {6, 5, 4}
        Thumb model: 6 (paper, passive IP pronation), 5 (no IP pronation), 4 (no MCP ab/ad).
    palm_arc : {'2dof', 'static'}
        Ring/little CMC joints modelled (paper) or held at the S1 posture.
    cor_order : {'proximal', 'distal'}
        Order of the CoR passes after the paper's first pass (``pipeline.HandPipeline``).
    bh_fit : {'palm', 'cluster'}
        How {BH} is found each frame (``kinematics.frames.bh_from_palm``).

    Returns
    -------
    Calibration

    Raises
    ------
    ValueError
        Naming the bad input: wrong shape, millimetre data, missing markers, a degenerate
        cluster, a side that does not match the markers, out-of-range parameters.

    """
    validate_choice(side, SIDES, 'side')
    validate_choice(thumb_dof, THUMB_DOFS, 'thumb_dof')
    validate_choice(palm_arc, PALM_ARC_MODELS, 'palm_arc')
    validate_choice(cor_order, COR_ORDERS, 'cor_order')
    validate_choice(bh_fit, BH_FITS, 'bh_fit')
    lengths = bone_lengths_from_hand_length(hand_length)
    if offsets is None:
        from hand_kinematics.model.offsets import default_offsets
        offsets = default_offsets()
    offsets = validate_offsets(dict(offsets))
    Xm, real, n_frames = _mean_reference(reference, side)
    thumb = [landmark_index(n) for n in ('MCP1', 'IP1', 'Tip1')]
    if Xm[thumb, 1].mean() <= 0:
        raise ValueError(
            f'reference: the thumb is on the -y side of {{BH}} for side={side!r}; BHy must '
            'point toward the thumb, and side must name the hand that wears the markers')
    if mirrored_fingers(Xm[None])[0] >= 3:
        raise ValueError(
            f'reference: the fingertip markers lie dorsal of the other finger markers for '
            f'side={side!r}; side must name the hand that wears the markers (or the BH '
            'cluster is placed upside down: BHy must point toward the thumb)')
    bt2bh, ok = frame_from_cluster(*(real[None, landmark_index(n)]
                                     for n in ('BT0', 'BTx', 'BTy')))
    if not ok[0]:
        raise ValueError('reference: the BT cluster (BT0, BTx, BTy) is degenerate')
    bt2bh = bt2bh[0]
    normal = SIDE_REFLECTION[side] @ bt2bh[:3, 2]
    thumb_normal = normal if normal @ THUMB_PAD_HINT >= 0 else -normal
    digits = {d: _digit_reference(d, Xm, lengths, offsets, thumb_normal) for d in DIGITS}
    info = {'tool': f'hand_kinematics {__version__}',
            'created': datetime.datetime.now(datetime.timezone.utc).isoformat(
                timespec='seconds'),
            'reference_frames': n_frames, 'dynamic_frames': 0}
    cal = Calibration(side=side, hand_length=float(hand_length), offsets=offsets,
                      thumb_dof=int(thumb_dof), palm_arc=palm_arc, bt2bh=bt2bh,
                      digits=digits, regression={}, info=info, cor_order=cor_order,
                      bh_fit=bh_fit,
                      palm_template=real[[landmark_index(n) for n in PALM_LANDMARKS]],
                      identification={'method': 'table'})
    return reanchor(cal, reference, Xm)


def reanchor(cal, reference, Xm):
    """
    Make the reference posture zero for the pass ``HandPipeline`` runs, and X-hat exact there.

    The digit records above come from the paper's first CoR pass; ``HandPipeline`` runs a
    second pass (``cor_order``), whose CoRs differ wherever the assumed lengths and offsets do
    not fit the subject. Processing the reference then gave non-zero angles (the thumb most)
    and a validation error on the reference itself. Here the reference is processed as any
    trial would be; the theta offsets absorb its mean angles, and the h vectors are taken
    from the model at q = 0, so that the model reproduces the mean reference markers.
    What still does not fit (circles that miss) is reported by ``subject.reference_check``.

    Parameters
    ----------
    cal : Calibration
        The record to correct (changed in place and returned).
    reference : ndarray, shape (N, 25, 3)
        The reference trial (m) in {W}.
    Xm : ndarray, shape (25, 3)
        Its mean markers in right-hand-normalised {BH}.

    """
    result = HandPipeline(cal).process(reference)
    with np.errstate(invalid='ignore'):
        q_mean = np.nanmean(result.q, axis=0)
        Q_mean = np.nanmean(result.Q, axis=0)
    for digit in DIGITS:
        dc = cal.digits[digit]
        idx = DIGIT_INDEX[digit]
        if not (np.isfinite(q_mean[idx.joint_slice]).all()
                and np.isfinite(Q_mean[idx.joint_slice]).all()):
            continue
        dc.skeletal_theta_offset = dc.skeletal_theta_offset + q_mean[idx.joint_slice]
        dc.surface_theta_offset = dc.surface_theta_offset + Q_mean[idx.joint_slice]
        zero = np.zeros((1, len(dc.skeletal_theta_offset)))
        cors_hat, _, frames = forward_model(zero, digit, dc)
        R = dc.skeletal_base[:3, :3]
        seg = segment_rotations(digit, R, R.T @ frames[..., :3, :3])[0]
        h = np.full_like(dc.marker_offsets, np.nan)
        for p, i in enumerate(idx.marker_idx[:-1]):
            if idx.has_cor[p] and i >= 0:
                h[p] = seg[p].T @ (Xm[i] - cors_hat[0, p])
        dc.marker_offsets = h
    return cal


#: A joint must move through at least this range (rad) in the dynamic trials for its q-Q
#: regression to be reported (a joint that did not move has no meaningful slope).
MIN_REGRESSION_RANGE = np.radians(2.0)


def _linear_fit(x, y):
    ok = np.isfinite(x) & np.isfinite(y)
    x, y = x[ok], y[ok]
    if len(x) < 3 or np.ptp(x) < MIN_REGRESSION_RANGE or np.ptp(y) < MIN_REGRESSION_RANGE:
        return None
    slope, intercept = np.polyfit(x, y, 1)
    resid = y - (slope * x + intercept)
    ss = ((y - y.mean()) ** 2).sum()
    r2 = 1.0 - (resid ** 2).sum() / ss if ss > 0 else 1.0
    return {'slope': float(slope), 'intercept': float(intercept), 'r2': float(r2),
            'n': int(len(x))}


def q_Q_regression(q, Q):
    """
    Return the linear regression of q on Q per joint (the paper's Figures 9-10).

    Parameters
    ----------
    q, Q : ndarray, shape (N, 26)
        Skeletal and surface joint angles (rad) of dynamic frames.

    Returns
    -------
    dict
        ``{joint: {'slope', 'intercept' (rad), 'r2', 'n'}}`` for the joints that moved at
        least ``MIN_REGRESSION_RANGE``.

    """
    regression = {}
    for j, name in enumerate(JOINTS):
        fit = _linear_fit(Q[:, j], q[:, j])
        if fit is not None:
            regression[name] = fit
    return regression


def identify_dynamic(calibration, trials, degree=2):
    """
    Refine a calibration with dynamic trials: d_k(q_k) fits and the q-Q regression.

    Parameters
    ----------
    calibration : Calibration
        From ``identify_reference``.
    trials : sequence of ndarray, shape (N_i, 25, 3)
        Dynamic trials (m) in {W}.
    degree : int
        Polynomial degree of d_k(q_k) (0 keeps a constant, fitted over all frames).

    Returns
    -------
    Calibration
        A new record (the input is not changed).

    """
    if int(degree) != degree or not 0 <= degree <= 6:
        raise ValueError(f'degree must be an integer in [0, 6], got {degree!r}')
    trials = [np.asarray(t, dtype=float) for t in trials]
    if not trials:
        return calibration
    res = [HandPipeline(calibration).process(t) for t in trials]
    q = np.concatenate([r.q for r in res])
    Q = np.concatenate([r.Q for r in res])
    d = np.concatenate([r.skeletal_d for r in res])
    digits = {}
    for digit in DIGITS:
        dc = calibration.digits[digit]
        layout = LAYOUTS[digit]
        start = JOINTS.index(layout.names[0])
        polys = list(dc.d_poly)
        row = 0
        for b, dof in enumerate(layout.dofs):
            row += dof
            if dof != 1:
                continue
            j = start + row - 1
            ok = np.isfinite(q[:, j])
            if ok.sum() > 3 * (degree + 1) and np.ptp(q[ok, j]) > 0.05:
                polys[b] = np.polyfit(q[ok, j], d[ok, j], degree).tolist()
        digits[digit] = dataclasses.replace(dc, d_poly=polys)
    regression = q_Q_regression(q, Q)
    info = dict(calibration.info)
    info['dynamic_frames'] = int(len(q))
    info['d_degree'] = int(degree)
    return dataclasses.replace(calibration, digits=digits, regression=regression, info=info)


def identify(reference, hand_length, side='right', offsets=None, dynamic=(), degree=2,
             thumb_dof=6, palm_arc='2dof', cor_order='proximal', bh_fit='palm'):
    """Identify a subject: ``identify_reference`` then, if given, ``identify_dynamic``."""
    cal = identify_reference(reference, hand_length, side, offsets, thumb_dof, palm_arc,
                             cor_order, bh_fit)
    return identify_dynamic(cal, dynamic, degree) if len(dynamic) else cal


def default_calibration(hand_length=None, side='right', offsets=None, thumb_dof=6,
                        palm_arc='2dof'):
    """
    Return a calibration of a default hand, for use before a subject is identified.

    The default hand is the package's simulated hand (``simulator.py``: anthropometric bone
    lengths x ``hand_length``, the marker protocol of docs/conventions.md) identified from its
    noise-free reference posture S1. It gives a plausible URDF and model; it is not a
    substitute for identifying the subject.
    """
    from hand_kinematics.model.anthropometry import DEFAULT_HAND_LENGTH
    from hand_kinematics.simulator import simulate
    hl = DEFAULT_HAND_LENGTH if hand_length is None else hand_length
    trial = simulate('S1', side=side, duration=0.1, rate=10.0, noise=0.0, hand_length=hl,
                     offsets=offsets, world_motion=False, world_pose=np.eye(4))
    cal = identify_reference(trial.markers, hl, side, trial.offsets, thumb_dof, palm_arc)
    cal.info['source'] = 'default hand (simulated S1, not a subject)'
    return cal


__all__ = ['default_calibration', 'identify', 'identify_dynamic', 'identify_reference']
