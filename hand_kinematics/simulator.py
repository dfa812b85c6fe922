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
Independent simulated human hand: the ground truth for tests and benchmarks.

This module is deliberately built WITHOUT the project's D-H code (``hand_kinematics.kinematics``
and ``hand_kinematics.model.dh_tables`` are never imported): every joint is an anatomical
rotation about a named axis of its bone's local frame (``scipy.spatial.transform.Rotation``),
every bone has a known constant length, and every marker is placed on a bone head at a dorsal
offset ``||h||`` from its centre of rotation (CoR). See ``shared/design/model.md``
("Test data: honest ground truth").

Frames and conventions
----------------------
Hand frame H (a RIGHT hand is built first): origin at the base (CMC) of the 3rd metacarpal,
x distal along the 3rd metacarpal, y radial (toward the thumb), z dorsal. Metres throughout.

Every bone (segment) has a local frame: x along the bone (distal), z its VOLAR normal (for the
thumb: toward the thumb pad), y = z x x. A 2-DoF joint sets the child frame
``R_child = R_parent @ Rz(first) @ Ry(-flex)`` (``first`` = ab/ad, or the passive thumb IP
"pron" DoF), a 1-DoF joint ``R_child = R_parent @ Ry(-flex)``. Flexion is therefore positive
toward volar; positive ab/ad is a right-handed rotation about the volar normal, which moves a
right-hand finger toward the ulnar (little) side. At all-zero angles every digit is straight and
collinear with its metacarpal (posture S1).

Markers: the marker of a joint sits at ``CoR + ||h|| * (-z of the bone whose head it is)``
(MCP marker on the metacarpal head, PIP marker on the proximal phalanx head, ...). Tip markers
are at the tip (no offset). BH0/BHx/BHy are a rigid cluster on the dorsum over the 3rd
metacarpal; BT0/BTx/BTy a rigid cluster on the thumb metacarpal base, with
``BT0 = thumb_cmc + ||h_thumb_cmc|| * (dorsal normal of the thumb metacarpal)``. Both clusters
are slightly non-orthogonal on purpose.

LEFT hand: the right hand is built in H and then reflected ``y -> -y`` (a physical mirror
image) before it is placed in the world, so world points are
``hand2world @ diag(1, -1, 1, 1) @ p_H``. ``hand2world`` is always a proper rigid transform
(of the un-mirrored H). Joint angles are the same numbers for both sides. Only positions are
reported, so no mirrored (det = -1) rotation ever leaves this module.

Tasks (Ma'touq et al. 2018, Figure 5)
-------------------------------------
``S1`` static flat relaxed reference (all angles zero); ``S2`` static thumb-little opposition
(paper clip); ``D1`` MCP ab/ad spread/close; ``D2`` grasp/release an 80 mm cylinder; ``D3``
grasp/release a 40 mm cylinder. Angles are smooth (raised-cosine ramps, C1). Each dynamic task
starts and ends at zero angles and at the base world pose, so tasks concatenate continuously
(:func:`simulate_sequence`). ``S2`` alone holds its posture for the whole trial; inside a
sequence it ramps in from zero and back out to zero (0.5 s each, or a quarter of the phase).

Randomness: one ``seed`` feeds a ``numpy.random.SeedSequence`` whose independent children
drive the base world pose, the bone-length mismatch, the world-motion phases and the marker
noise (so changing ``noise`` never changes the pose). Every generator is
``numpy.random.default_rng``.
"""

from dataclasses import dataclass, field

from hand_kinematics.model.anthropometry import (
    BONE_FRACTIONS, bone_lengths_from_hand_length, DEFAULT_HAND_LENGTH)
from hand_kinematics.model.names import CORS, DIGIT_CHAINS, DIGITS, JOINTS, LANDMARKS
from hand_kinematics.model.offsets import default_offsets, validate_offsets
import numpy as np
from scipy.spatial.transform import Rotation

__all__ = [
    'DEFAULT_DURATIONS', 'DEFAULT_HAND_LENGTH', 'DEFAULT_TRANSLATION', 'S2_POSTURE',
    'SimulatedTrial', 'TASKS', 'simulate', 'simulate_sequence',
]

TASKS = ('S1', 'S2', 'D1', 'D2', 'D3')
SIDES = ('right', 'left')
STATIC_TASKS = ('S1', 'S2')

#: Default trial duration per task (s).
DEFAULT_DURATIONS = {'S1': 2.0, 'S2': 2.0, 'D1': 6.0, 'D2': 8.0, 'D3': 8.0}

#: Translation of the default base world pose W_T_H (m).
DEFAULT_TRANSLATION = (0.3, -0.1, 1.0)

_DEG = np.pi / 180.0

# ---------------------------------------------------------------------------------------------
# Hand layout in H for the default hand length (scaled by hand_length / DEFAULT_HAND_LENGTH).
# Positions in m, angles in rad.
# ---------------------------------------------------------------------------------------------

#: Metacarpal base (CMC) position in H (m) at the default hand length.
_MC_BASE = {
    'index': np.array([0.000, 0.0105, 0.000]),
    'middle': np.array([0.000, 0.000, 0.000]),
    'ring': np.array([-0.004, -0.0110, 0.000]),
    'little': np.array([-0.008, -0.0210, 0.000]),
}
#: In-plane direction of each metacarpal at zero angles, + toward radial (rad).
_MC_YAW = {'index': 8.0 * _DEG, 'middle': 0.0, 'ring': -7.0 * _DEG, 'little': -14.0 * _DEG}
#: Volar tilt of each metacarpal at zero angles (resting transverse arch), + = head volar (rad).
_MC_PITCH = {'index': 0.0, 'middle': 0.0, 'ring': 2.0 * _DEG, 'little': 5.5 * _DEG}

#: Thumb CMC (trapeziometacarpal) CoR in H (m): radial, volar, proximal of the 2nd MC base.
_THUMB_CMC = np.array([-0.012, 0.026, -0.010])
#: Thumb metacarpal direction at zero angles: radial from x, then volar (rad).
_THUMB_YAW = 35.0 * _DEG
_THUMB_PITCH = 8.0 * _DEG
#: Rotation of the thumb frame about its long axis: its volar normal (pad) turns from the palm
#: normal toward ulnar by this angle (rad).
_THUMB_ROLL = 60.0 * _DEG

#: BH cluster in H (m): BH0 at 1/3 of the 3rd metacarpal, 12 mm dorsal; BHx 35 mm distal;
#: BHy 30 mm radial but 4 deg off orthogonal (tilted proximally) and 1 mm higher.
_BH_FRACTION = 1.0 / 3.0
_BH_HEIGHT = 0.012
_BHX = np.array([0.035, 0.0, 0.0])
_BHY = np.array([-0.030 * np.sin(4.0 * _DEG), 0.030 * np.cos(4.0 * _DEG), 0.001])
#: BT cluster in the thumb metacarpal frame (m, relative to BT0): BTx 25 mm distal; BTy 20 mm
#: along +y (toward the index side), 5 deg off orthogonal (tilted distally), 1 mm dorsal.
_BTX = np.array([0.025, 0.0, 0.0])
_BTY = np.array([0.020 * np.sin(5.0 * _DEG), 0.020 * np.cos(5.0 * _DEG), -0.001])

# ---------------------------------------------------------------------------------------------
# Task angle amplitudes (rad), by JOINTS name. Unlisted joints stay zero.
# ---------------------------------------------------------------------------------------------

#: S2: thumb-little opposition (paper clip). Thumb CMC/MCP angles tuned numerically so that
#: the thumb and little tips are ~12 mm apart at the default hand length.
S2_POSTURE = {
    'thumb_cmc_abd': -23.2 * _DEG, 'thumb_cmc_flex': 51.5 * _DEG,
    'thumb_mcp_abd': -18.1 * _DEG, 'thumb_mcp_flex': 24.0 * _DEG,
    'thumb_ip_pron': 12.0 * _DEG, 'thumb_ip_flex': 15.0 * _DEG,
    'ring_cmc_abd': -3.0 * _DEG, 'ring_cmc_flex': 10.0 * _DEG,
    'ring_mcp_flex': 20.0 * _DEG, 'ring_pip_flex': 25.0 * _DEG, 'ring_dip_flex': 10.0 * _DEG,
    'little_cmc_abd': -5.0 * _DEG, 'little_cmc_flex': 20.0 * _DEG,
    'little_mcp_abd': -5.0 * _DEG, 'little_mcp_flex': 45.0 * _DEG,
    'little_pip_flex': 35.0 * _DEG, 'little_dip_flex': 15.0 * _DEG,
}

#: D1: MCP ab/ad amplitudes of the spread/close oscillation (+ = ulnar), and thumb CMC.
_D1_SPREAD = {
    'index_mcp_abd': -14.0 * _DEG, 'middle_mcp_abd': -3.0 * _DEG,
    'ring_mcp_abd': 10.0 * _DEG, 'little_mcp_abd': 15.0 * _DEG,
    'thumb_cmc_abd': 8.0 * _DEG,
}
_D1_PERIOD = 2.0
#: D1: slight flexion held during the task (ramped in/out).
_D1_FLEX = {}
for _d in ('index', 'middle', 'ring', 'little'):
    _D1_FLEX.update({f'{_d}_mcp_flex': 10.0 * _DEG, f'{_d}_pip_flex': 8.0 * _DEG,
                     f'{_d}_dip_flex': 4.0 * _DEG})


def _grasp(mcp, pip, dip, arc_ring, arc_little, thumb):
    posture = {}
    converge = {'index': 2.0, 'middle': 0.0, 'ring': -2.0, 'little': -4.0}
    for d in ('index', 'middle', 'ring', 'little'):
        posture.update({f'{d}_mcp_abd': converge[d] * _DEG, f'{d}_mcp_flex': mcp * _DEG,
                        f'{d}_pip_flex': pip * _DEG, f'{d}_dip_flex': dip * _DEG})
    posture.update({'ring_cmc_flex': arc_ring * _DEG, 'little_cmc_flex': arc_little * _DEG})
    posture.update({f'thumb_{k}': v * _DEG for k, v in thumb.items()})
    return posture


#: D2 (80 mm cylinder) and D3 (40 mm cylinder) grasp postures; cycles of grasp/release.
_D2_GRASP = _grasp(35.0, 45.0, 25.0, 3.0, 6.0, {
    'cmc_abd': -8.0, 'cmc_flex': 25.0, 'mcp_flex': 15.0, 'ip_pron': 10.0, 'ip_flex': 15.0})
_D3_GRASP = _grasp(55.0, 75.0, 45.0, 5.0, 10.0, {
    'cmc_abd': -12.0, 'cmc_flex': 40.0, 'mcp_flex': 25.0, 'ip_pron': 15.0, 'ip_flex': 30.0})
_GRASP_PERIOD = 4.0

#: World motion of dynamic tasks: translation amplitude (m), rotation-vector amplitude per
#: axis (rad; the total angle stays within 20 deg), frequencies (Hz).
_MOTION_TRANSLATION = 0.05
_MOTION_ROTATION = 20.0 * _DEG / np.sqrt(3.0)
_MOTION_FREQ_T = np.array([0.11, 0.17, 0.13])
_MOTION_FREQ_R = np.array([0.09, 0.15, 0.12])

_MIRROR = np.diag([1.0, -1.0, 1.0])


@dataclass
class SimulatedTrial:
    """
    One simulated trial: noisy markers and the clean ground truth, all in the world frame.

    Attributes
    ----------
    task : str
        Task name (``'S1'`` ... ``'D3'``), or ``'+'``-joined names for a sequence.
    side : str
        ``'right'`` or ``'left'``.
    rate : float
        Sample rate (Hz).
    hand_length : float
        Hand length HL (m).
    time : numpy.ndarray, shape (N,)
        Sample times (s), starting at 0.
    markers : numpy.ndarray, shape (N, 25, 3)
        Marker positions (m), world frame, ``LANDMARKS`` order; noisy if ``noise > 0``.
    cors : numpy.ndarray, shape (N, 15, 3)
        True centres of rotation (m), world frame, ``CORS`` order (noise-free).
    tips : numpy.ndarray, shape (N, 5, 3)
        True fingertip end points (m), world frame, ``DIGITS`` order (noise-free).
    cmc : numpy.ndarray, shape (N, 2, 3)
        True ring and little CMC joint centres (m), world frame.
    q : numpy.ndarray, shape (N, 26)
        True joint angles (rad), ``JOINTS`` order; zero is posture S1.
    hand2world : numpy.ndarray, shape (N, 4, 4)
        W_T_H, a proper rigid transform (m). For the left hand it is the pose of the
        un-mirrored H: world = hand2world @ diag(1, -1, 1, 1) @ p_H.
    bone_lengths : dict
        ``{digit: {bone: m}}`` as simulated (after any mismatch), every bone of
        ``BONE_FRACTIONS`` (including the index and middle metacarpals).
    offsets : dict
        ``{cor_name: m}`` marker-to-CoR distances as simulated.
    phases : list of tuple
        ``(task, t_start, t_end)`` (s) of each phase; one entry for :func:`simulate`.

    """

    task: str
    side: str
    rate: float
    hand_length: float
    time: np.ndarray
    markers: np.ndarray
    cors: np.ndarray
    tips: np.ndarray
    cmc: np.ndarray
    q: np.ndarray
    hand2world: np.ndarray
    bone_lengths: dict
    offsets: dict
    phases: list = field(default_factory=list)

    def chain_points(self, digit):
        """
        Return the true chain points of one digit, proximal to distal.

        Parameters
        ----------
        digit : str
            One of ``DIGITS``.

        Returns
        -------
        points : numpy.ndarray, shape (N, n_bones + 1, 3)
            World positions (m): thumb CMC, MCP, IP, tip; index/middle MCP, PIP, DIP, tip;
            ring/little CMC, MCP, PIP, DIP, tip.

        """
        if digit not in DIGITS:
            raise ValueError(f'digit must be one of {DIGITS}, got {digit!r}')
        chain = DIGIT_CHAINS[digit]
        pts = []
        if digit in ('ring', 'little'):
            pts.append(self.cmc[:, ('ring', 'little').index(digit)])
        for name in chain.cor_names:
            if name is not None:
                pts.append(self.cors[:, CORS.index(name)])
        pts.append(self.tips[:, DIGITS.index(digit)])
        return np.stack(pts, axis=1)

    def bone_vectors(self):
        """
        Return the true bone vectors of every digit.

        Returns
        -------
        vectors : dict
            ``{digit: array (N, n_bones, 3)}`` world vectors (m) from each bone's proximal to
            its distal point, bones in ``DIGIT_CHAINS[digit].bones`` order (thumb: mc, pp, dp;
            index/middle: pp, mp, dp; ring/little: mc, pp, mp, dp).

        """
        return {d: np.diff(self.chain_points(d), axis=1) for d in DIGITS}


# ---------------------------------------------------------------------------------------------
# Time profiles
# ---------------------------------------------------------------------------------------------

def _ramp(x):
    """Raised-cosine step: 0 for x <= 0, 1 for x >= 1, C1 in between."""
    return 0.5 * (1.0 - np.cos(np.pi * np.clip(x, 0.0, 1.0)))


def _envelope(t, duration, ramp):
    """Return 0 -> 1 (raised cosine over ``ramp`` s) ... 1 -> 0 at ``duration``; shape of t."""
    ramp = min(ramp, 0.5 * duration)
    return _ramp(t / ramp) * _ramp((duration - t) / ramp)


def _n_cycles(duration, period):
    return max(1, int(round(duration / period)))


def _grasp_profile(t, duration):
    """Grasp/release cycles: close (35 %), hold (15 %), open (35 %), rest (15 %); 0 at ends."""
    n = _n_cycles(duration, _GRASP_PERIOD)
    tau = np.mod(t * n / duration, 1.0)
    tau = np.where(t >= duration, 0.0, tau)
    return _ramp(tau / 0.35) - _ramp((tau - 0.5) / 0.35)


def _task_angles(task, t, duration, in_sequence):
    """Return ``{joint: (n,) rad}`` of one task phase at phase-relative times t (s)."""
    angles = {}
    if task == 'S2':
        if in_sequence:
            s = _envelope(t, duration, min(0.5, 0.25 * duration))
        else:
            s = np.ones_like(t)
        angles = {k: v * s for k, v in S2_POSTURE.items()}
    elif task == 'D1':
        n = _n_cycles(duration, _D1_PERIOD)
        osc = np.sin(2.0 * np.pi * n * t / duration) * _envelope(t, duration, 0.5)
        hold = _envelope(t, duration, min(1.0, 0.25 * duration))
        angles = {k: v * osc for k, v in _D1_SPREAD.items()}
        angles.update({k: v * hold for k, v in _D1_FLEX.items()})
    elif task in ('D2', 'D3'):
        posture = _D2_GRASP if task == 'D2' else _D3_GRASP
        s = _grasp_profile(t, duration)
        angles = {k: v * s for k, v in posture.items()}
    return angles


def _world_motion(t, duration, phases):
    """Return (rotvec (n, 3) rad, translation (n, 3) m) of the smooth slow world motion."""
    env = _envelope(t, duration, min(1.0, 0.25 * duration))[:, None]
    phase_t, phase_r = phases
    trans = _MOTION_TRANSLATION * np.sin(2.0 * np.pi * _MOTION_FREQ_T * t[:, None] + phase_t)
    rot = _MOTION_ROTATION * np.sin(2.0 * np.pi * _MOTION_FREQ_R * t[:, None] + phase_r)
    return rot * env, trans * env


# ---------------------------------------------------------------------------------------------
# Geometry
# ---------------------------------------------------------------------------------------------

def _frame(yaw, pitch, roll=0.0):
    """
    Bone frame (3, 3) in H: x along Rz(yaw) Ry(pitch) x_H, z volar (-z_H) turned by roll.

    ``yaw`` > 0 turns x radially (+y_H), ``pitch`` > 0 tilts it volar, ``roll`` > 0 turns the
    volar normal toward ulnar about the bone's own x axis.
    """
    flat = np.diag([1.0, -1.0, -1.0])  # x = x_H, y = -y_H (ulnar), z = -z_H (volar)
    return (Rotation.from_euler('ZY', [yaw, pitch]).as_matrix() @ flat
            @ Rotation.from_euler('X', -roll).as_matrix())


def _joint(first, flex):
    """Joint rotations (n, 3, 3): Rz(first) @ Ry(-flex), or Ry(-flex) if first is None."""
    if first is None:
        return Rotation.from_euler('Y', -np.asarray(flex)[:, None]).as_matrix()
    return Rotation.from_euler('ZY', np.column_stack([first, -flex])).as_matrix()


def _chain(r_parent, p0, joints, lengths):
    """
    Forward-compose one digit chain.

    Parameters
    ----------
    r_parent : numpy.ndarray, shape (3, 3)
        Frame of the (fixed) parent bone, in H.
    p0 : numpy.ndarray, shape (3,)
        First joint centre (m), in H.
    joints : list of tuple
        ``(first or None, flex)`` per joint, each an (n,) array (rad).
    lengths : list of float
        Length (m) of the bone distal to each joint.

    Returns
    -------
    points : list of numpy.ndarray, each (n, 3)
        P0 ... Pn (m), in H.
    frames : list of numpy.ndarray, each (n, 3, 3)
        R0 (the parent, broadcast) ... Rn: frame of the bone ending at each point.

    """
    n = len(joints[0][1])
    frame = np.broadcast_to(r_parent, (n, 3, 3))
    point = np.broadcast_to(p0, (n, 3))
    points, frames = [point], [frame]
    for (first, flex), length in zip(joints, lengths):
        frame = frame @ _joint(first, flex)
        point = point + length * frame[:, :, 0]
        points.append(point)
        frames.append(frame)
    return points, frames


def _hand_in_h(q, lengths, offsets, scale):
    """
    Simulate the right hand in H.

    Parameters
    ----------
    q : dict
        ``{joint: (n,) rad}`` for every name of ``JOINTS``.
    lengths : dict
        ``{digit: {bone: m}}``.
    offsets : dict
        ``{cor: m}``.
    scale : float
        hand_length / DEFAULT_HAND_LENGTH (scales the layout positions).

    Returns
    -------
    markers : numpy.ndarray, shape (n, 25, 3)
    cors : numpy.ndarray, shape (n, 15, 3)
    tips : numpy.ndarray, shape (n, 5, 3)
    cmc : numpy.ndarray, shape (n, 2, 3)
        All positions in H (m), right hand, noise-free.

    """
    marks, cor_pts, tip_pts, cmc_pts = {}, {}, {}, {}
    n = len(q[JOINTS[0]])

    def dorsal(point, frame, h):
        return point - h * frame[:, :, 2]

    # Thumb: parent = the zero-angle thumb metacarpal frame, chain starts at its CMC CoR.
    r0 = _frame(_THUMB_YAW, _THUMB_PITCH, _THUMB_ROLL)
    lt = lengths['thumb']
    pts, frs = _chain(r0, scale * _THUMB_CMC, [
        (q['thumb_cmc_abd'], q['thumb_cmc_flex']),
        (q['thumb_mcp_abd'], q['thumb_mcp_flex']),
        (q['thumb_ip_pron'], q['thumb_ip_flex'])], [lt['mc'], lt['pp'], lt['dp']])
    cor_pts.update(thumb_cmc=pts[0], thumb_mcp=pts[1], thumb_ip=pts[2])
    tip_pts['thumb'] = pts[3]
    r_mc = frs[1]
    bt0 = dorsal(pts[0], r_mc, offsets['thumb_cmc'])
    marks['BT0'] = bt0
    marks['BTx'] = bt0 + r_mc @ _BTX
    marks['BTy'] = bt0 + r_mc @ _BTY
    marks['MCP1'] = dorsal(pts[1], frs[1], offsets['thumb_mcp'])
    marks['IP1'] = dorsal(pts[2], frs[2], offsets['thumb_ip'])
    marks['Tip1'] = pts[3]

    for k, digit in enumerate(('index', 'middle', 'ring', 'little'), start=2):
        ld = lengths[digit]
        r_mc0 = _frame(_MC_YAW[digit], _MC_PITCH[digit])
        base = scale * _MC_BASE[digit]
        if digit in ('index', 'middle'):
            # Rigid CMC: the chain starts at the MCP, on the fixed metacarpal.
            p_mcp = base + ld['mc'] * r_mc0[:, 0]
            pts, frs = _chain(r_mc0, p_mcp, [
                (q[f'{digit}_mcp_abd'], q[f'{digit}_mcp_flex']),
                (None, q[f'{digit}_pip_flex']),
                (None, q[f'{digit}_dip_flex'])], [ld['pp'], ld['mp'], ld['dp']])
        else:
            # Mobile CMC (palm arc): the chain starts at the metacarpal base.
            pts, frs = _chain(np.asarray(r_mc0), base, [
                (q[f'{digit}_cmc_abd'], q[f'{digit}_cmc_flex']),
                (q[f'{digit}_mcp_abd'], q[f'{digit}_mcp_flex']),
                (None, q[f'{digit}_pip_flex']),
                (None, q[f'{digit}_dip_flex'])], [ld['mc'], ld['pp'], ld['mp'], ld['dp']])
            cmc_pts[digit] = pts[0]
            pts, frs = pts[1:], frs[1:]
        for j, joint in enumerate(('mcp', 'pip', 'dip')):
            cor_pts[f'{digit}_{joint}'] = pts[j]
            marks[f'{joint.upper()}{k}'] = dorsal(pts[j], frs[j], offsets[f'{digit}_{joint}'])
        tip_pts[digit] = pts[3]
        marks[f'Tip{k}'] = pts[3]

    bh0 = np.array([_BH_FRACTION * lengths['middle']['mc'], 0.0, _BH_HEIGHT])
    for name, p in (('BH0', bh0), ('BHx', bh0 + _BHX), ('BHy', bh0 + _BHY)):
        marks[name] = np.broadcast_to(p, (n, 3))

    markers = np.stack([marks[m] for m in LANDMARKS], axis=1)
    cors = np.stack([cor_pts[c] for c in CORS], axis=1)
    tips = np.stack([tip_pts[d] for d in DIGITS], axis=1)
    cmc = np.stack([cmc_pts['ring'], cmc_pts['little']], axis=1)
    return markers, cors, tips, cmc


# ---------------------------------------------------------------------------------------------
# Argument checks
# ---------------------------------------------------------------------------------------------

def _check_task(task, name='task'):
    if not isinstance(task, str) or task not in TASKS:
        raise ValueError(f'{name} must be one of {TASKS}, got {task!r}')


def _check_positive(value, name, unit):
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ValueError(f'{name} must be a number ({unit}), got {value!r}') from None
    if not np.isfinite(v) or v <= 0.0:
        raise ValueError(f'{name} must be > 0 ({unit}), got {value!r}')
    return v


def _check_offsets(offsets):
    if offsets is None:
        return default_offsets()
    if not isinstance(offsets, dict):
        raise ValueError(f'offsets must be a dict {{cor_name: m}}, got {type(offsets).__name__}')
    unknown = sorted(set(offsets) - set(CORS))
    if unknown:
        raise ValueError(f'offsets: unknown CoR name(s) {unknown}; expected {list(CORS)}')
    merged = dict(default_offsets())
    merged.update(offsets)
    return validate_offsets(merged, source='offsets')


def _bone_lengths(hand_length, bone_mismatch, rng):
    nominal = bone_lengths_from_hand_length(hand_length)
    if isinstance(bone_mismatch, dict):
        out = {d: dict(b) for d, b in nominal.items()}
        for key, factor in bone_mismatch.items():
            if (not isinstance(key, tuple) or len(key) != 2 or key[0] not in BONE_FRACTIONS
                    or key[1] not in BONE_FRACTIONS[key[0]]):
                bones = {d: tuple(b) for d, b in BONE_FRACTIONS.items()}
                raise ValueError(f'bone_mismatch: unknown key {key!r}; expected (digit, bone) '
                                 f'with bones {bones}')
            f = float(factor)
            if not np.isfinite(f) or not 0.5 <= f <= 1.5:
                raise ValueError(f'bone_mismatch[{key!r}] = {factor!r} must be a length '
                                 'multiplier within [0.5, 1.5] (e.g. 1.05 for +5 %)')
            out[key[0]][key[1]] *= f
        return out
    try:
        m = float(bone_mismatch)
    except (TypeError, ValueError):
        raise ValueError('bone_mismatch must be a float >= 0 or a dict {(digit, bone): factor}, '
                         f'got {bone_mismatch!r}') from None
    if not np.isfinite(m) or not 0.0 <= m < 0.5:
        raise ValueError(f'bone_mismatch must be within [0, 0.5), got {bone_mismatch!r}')
    if m == 0.0:
        return nominal
    return {d: {b: length * (1.0 + rng.uniform(-m, m)) for b, length in bones.items()}
            for d, bones in nominal.items()}


def _check_world_pose(world_pose):
    try:
        pose = np.asarray(world_pose, dtype=float)
    except (TypeError, ValueError):
        raise ValueError('world_pose must be a 4x4 homogeneous transform') from None
    if pose.shape != (4, 4) or not np.all(np.isfinite(pose)):
        raise ValueError(f'world_pose must be a finite 4x4 array, got shape {pose.shape}')
    rot = pose[:3, :3]
    if (not np.allclose(pose[3], [0.0, 0.0, 0.0, 1.0]) or not np.allclose(
            rot.T @ rot, np.eye(3), atol=1e-6) or np.linalg.det(rot) <= 0.0):
        raise ValueError('world_pose must be a proper rigid transform (orthonormal rotation, '
                         'det +1, last row [0, 0, 0, 1])')
    return pose


# ---------------------------------------------------------------------------------------------
# Public API
# ---------------------------------------------------------------------------------------------

def _simulate_phases(tasks, durations, side, rate, noise, seed, hand_length, offsets,
                     bone_mismatch, world_motion, world_pose):
    if side not in SIDES:
        raise ValueError(f'side must be one of {SIDES}, got {side!r}')
    rate = _check_positive(rate, 'rate', 'Hz')
    try:
        noise = float(noise)
    except (TypeError, ValueError):
        raise ValueError(f'noise must be a number >= 0 (m), got {noise!r}') from None
    if not np.isfinite(noise) or noise < 0.0:
        raise ValueError(f'noise must be >= 0 (m), got {noise!r}')
    if noise > 0.05:
        raise ValueError(f'noise must be in metres (<= 0.05), got {noise!r}')
    try:
        hl = float(hand_length)
    except (TypeError, ValueError):
        raise ValueError(f'hand_length must be a number (m), got {hand_length!r}') from None
    offsets = _check_offsets(offsets)
    ss_pose, ss_length, ss_motion, ss_noise = np.random.SeedSequence(seed).spawn(4)
    lengths = _bone_lengths(hl, bone_mismatch, np.random.default_rng(ss_length))
    if world_pose is None:
        base = np.eye(4)
        base[:3, :3] = Rotation.random(random_state=np.random.default_rng(ss_pose)).as_matrix()
        base[:3, 3] = DEFAULT_TRANSLATION
    else:
        base = _check_world_pose(world_pose)
    motion_rng = np.random.default_rng(ss_motion)

    total = float(sum(durations))
    n = int(round(total * rate)) + 1
    time = np.arange(n) / rate
    q = np.zeros((n, len(JOINTS)))
    rotvec = np.zeros((n, 3))
    trans = np.zeros((n, 3))
    phases = []
    t0 = 0.0
    in_sequence = len(tasks) > 1
    for k, (task, dur) in enumerate(zip(tasks, durations)):
        t1 = t0 + dur
        last = k == len(tasks) - 1
        mask = (time >= t0 - 1e-9) & ((time <= t1 + 1e-9) if last else (time < t1 - 1e-9))
        tt = np.clip(time[mask] - t0, 0.0, dur)
        for name, values in _task_angles(task, tt, dur, in_sequence).items():
            q[mask, JOINTS.index(name)] = values
        phase = (2.0 * np.pi * motion_rng.random(3), 2.0 * np.pi * motion_rng.random(3))
        if world_motion and task not in STATIC_TASKS:
            rotvec[mask], trans[mask] = _world_motion(tt, dur, phase)
        phases.append((task, t0, t1))
        t0 = t1

    scale = hl / DEFAULT_HAND_LENGTH
    markers, cors, tips, cmc = _hand_in_h({j: q[:, i] for i, j in enumerate(JOINTS)},
                                          lengths, offsets, scale)
    hand2world = np.broadcast_to(np.eye(4), (n, 4, 4)).copy()
    hand2world[:, :3, :3] = Rotation.from_rotvec(rotvec).as_matrix() @ base[:3, :3]
    hand2world[:, :3, 3] = base[:3, 3] + trans

    rot = hand2world[:, :3, :3]
    if side == 'left':
        rot = rot @ _MIRROR  # reflect y_H before placing in the world (positions only)

    def to_world(points):
        return np.einsum('nij,nkj->nki', rot, points) + hand2world[:, None, :3, 3]

    markers, cors, tips, cmc = (to_world(a) for a in (markers, cors, tips, cmc))
    if noise > 0.0:
        markers = markers + np.random.default_rng(ss_noise).normal(0.0, noise, markers.shape)
    return SimulatedTrial(
        task='+'.join(tasks), side=side, rate=rate, hand_length=hl, time=time,
        markers=markers, cors=cors, tips=tips, cmc=cmc, q=q, hand2world=hand2world,
        bone_lengths=lengths, offsets=offsets, phases=phases)


def simulate(task, side='right', duration=None, rate=100.0, noise=0.0, seed=0,
             hand_length=DEFAULT_HAND_LENGTH, offsets=None, bone_mismatch=0.0,
             world_motion=True, world_pose=None):
    """
    Simulate one task of the paper's Figure 5.

    Parameters
    ----------
    task : str
        One of ``TASKS``.
    side : str
        ``'right'`` or ``'left'`` (a mirror image of the right hand).
    duration : float or None
        Trial duration (s); None -> ``DEFAULT_DURATIONS[task]``. The trial has
        ``round(duration * rate) + 1`` samples, from t = 0 to t = duration.
    rate : float
        Sample rate (Hz).
    noise : float
        Standard deviation (m) of i.i.d. Gaussian noise added to every marker coordinate
        (truth stays clean).
    seed : int
        Seed of every random draw (base pose, bone mismatch, motion phases, noise).
    hand_length : float
        Hand length HL (m); bone lengths are the anthropometric model x HL and the layout
        positions scale with HL / DEFAULT_HAND_LENGTH (the marker clusters do not).
    offsets : dict or None
        ``{cor_name: m}`` marker-to-CoR distances; missing names keep the packaged defaults.
    bone_mismatch : float or dict
        Float m >= 0: each bone length is multiplied by (1 + u), u ~ U[-m, m] drawn per bone
        (seeded, in ``DIGITS`` then bone order). Dict ``{(digit, bone): factor}``: those
        lengths are multiplied by ``factor`` exactly (others unchanged).
    world_motion : bool
        Add a smooth slow motion (within +-5 cm, +-20 deg) to the base pose in dynamic tasks.
    world_pose : numpy.ndarray, shape (4, 4), or None
        Base W_T_H; None -> a seeded random rotation and translation ``DEFAULT_TRANSLATION``.

    Returns
    -------
    SimulatedTrial

    Raises
    ------
    ValueError
        Naming the bad argument (task, side, duration, rate, noise, hand_length, offsets,
        bone_mismatch, world_pose).

    """
    _check_task(task)
    if duration is None:
        duration = DEFAULT_DURATIONS[task]
    duration = _check_positive(duration, 'duration', 's')
    return _simulate_phases((task,), (duration,), side, rate, noise, seed, hand_length,
                            offsets, bone_mismatch, world_motion, world_pose)


def simulate_sequence(tasks=('S1', 'D1', 'D2', 'D3'), durations=None, **kwargs):
    """
    Simulate several tasks as one continuous trial.

    Time keeps running across phases; angles and world motion are continuous because each
    dynamic phase starts and ends at zero angles and at the base pose, and an ``S2`` phase
    ramps in from and out to zero (0.5 s each, at most a quarter of the phase).

    Parameters
    ----------
    tasks : sequence of str
        Task names of ``TASKS``, in order.
    durations : sequence of float or None
        Duration (s) of each phase; None -> ``DEFAULT_DURATIONS``.
    **kwargs
        Any other argument of :func:`simulate` except ``task`` and ``duration``.

    Returns
    -------
    SimulatedTrial
        ``task`` is ``'+'.join(tasks)``; ``phases`` lists ``(task, t_start, t_end)`` (s).

    """
    if isinstance(tasks, str):
        raise ValueError(f'tasks must be a sequence of task names, got the string {tasks!r}')
    tasks = tuple(tasks)
    if not tasks:
        raise ValueError('tasks must name at least one task')
    for task in tasks:
        _check_task(task, 'tasks')
    if durations is None:
        durations = [DEFAULT_DURATIONS[t] for t in tasks]
    durations = list(durations)
    if len(durations) != len(tasks):
        raise ValueError(f'durations must have one value per task ({len(tasks)}), '
                         f'got {len(durations)}')
    durations = tuple(_check_positive(d, 'durations', 's') for d in durations)
    for bad in ('task', 'duration'):
        if bad in kwargs:
            raise ValueError(f'simulate_sequence takes tasks/durations, not {bad!r}')
    params = {'side': 'right', 'rate': 100.0, 'noise': 0.0, 'seed': 0,
              'hand_length': DEFAULT_HAND_LENGTH, 'offsets': None, 'bone_mismatch': 0.0,
              'world_motion': True, 'world_pose': None}
    unknown = sorted(set(kwargs) - set(params))
    if unknown:
        raise ValueError(f'simulate_sequence: unknown argument(s) {unknown}')
    params.update(kwargs)
    return _simulate_phases(tasks, durations, **params)
